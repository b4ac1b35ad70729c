"""Syntax of the MTL specification language: AST, lark parser, name resolution, printer."""

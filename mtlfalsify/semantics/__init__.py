"""Quantitative (robustness) and Boolean semantics of resolved MTL formulas."""

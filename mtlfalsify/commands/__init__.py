"""The ``mtlfalsify`` subcommands, one module each.

Each module exposes ``add_parser(subparsers) -> None``, which adds its argparse sub-parser and
sets ``func=run`` on it, and ``run(args) -> int``, which returns the exit code. User errors are
raised as :class:`~mtlfalsify.errors.MtlError`; :mod:`mtlfalsify.cli` renders them.
"""

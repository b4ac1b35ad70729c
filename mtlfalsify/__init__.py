"""mtlfalsify: MTL specifications, robustness monitoring and falsification."""

from mtlfalsify.errors import (
    MtlError,
    SpecError,
    SpecSemanticError,
    SpecSyntaxError,
    TraceError,
    UnknownNameError,
)
from mtlfalsify.trace import Trace

__version__ = "0.1.0"

__all__ = [
    "MtlError",
    "SpecError",
    "SpecSemanticError",
    "SpecSyntaxError",
    "Trace",
    "TraceError",
    "UnknownNameError",
    "__version__",
]

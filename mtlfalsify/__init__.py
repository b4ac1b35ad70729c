"""mtlfalsify: MTL specifications, robustness monitoring and falsification.

>>> import mtlfalsify
>>> spec = mtlfalsify.parse("G (x > 0)")
>>> spec.robustness(mtlfalsify.Trace([0.0, 1.0], {"x": [2.0, 0.5]}))
0.5
"""

from mtlfalsify.csv_io import read_trace, write_trace
from mtlfalsify.errors import (
    ConfigError,
    MissingDependencyError,
    MtlError,
    SpecError,
    SpecSemanticError,
    SpecSyntaxError,
    TraceError,
    UnknownNameError,
)
from mtlfalsify.spec import UNTIL_VARIANTS, Spec, load, load_all, parse
from mtlfalsify.trace import Trace

__version__ = "0.1.0"

__all__ = [
    "UNTIL_VARIANTS",
    "ConfigError",
    "MissingDependencyError",
    "MtlError",
    "Spec",
    "SpecError",
    "SpecSemanticError",
    "SpecSyntaxError",
    "Trace",
    "TraceError",
    "UnknownNameError",
    "__version__",
    "load",
    "load_all",
    "parse",
    "read_trace",
    "write_trace",
]

"""The decisions the machine makes, each one forceable from the environment.

A few code paths are chosen by the machine the package runs on, not by the user: whether
Python's C library computes ``exp``/``pow`` as numpy does on this CPU (numpy may dispatch to
its own SIMD kernels), whether numba is installed, and whether a C compiler builds the
per-sample update's C path. Both sides of each decision must be right, so each can be
forced, for tests and for users who want one side everywhere:

=====================  ===========================================================
``MTLFALSIFY_LIBM``    ``auto`` (measure, the default), ``libm`` (:func:`math.exp`,
                       :func:`math.pow`), ``numpy`` (numpy's functions on scalars):
                       what the online per-sample path calls for ``exp`` and ``^``
``MTLFALSIFY_NUMBA``   ``auto`` (numba where installed, the default), ``off`` (the
                       built-in systems' kernels run as plain Python)
``MTLFALSIFY_NATIVE``  ``auto`` (the C update where it builds, the default), ``on``
                       (required: an error where it cannot be built), ``off`` (the
                       Python update): :mod:`mtlfalsify.online.native_update`
=====================  ===========================================================

``libm`` on a machine where the two differ gives floats one ulp away from the offline
engine's on some arguments (the reason ``auto`` measures); ``numpy`` is exact everywhere and
slower per call. ``off`` is exact and slower (both ``off`` settings give the same verdicts).
"""

from __future__ import annotations

import os

from mtlfalsify.errors import ConfigError

LIBM_VARIABLE = "MTLFALSIFY_LIBM"
NUMBA_VARIABLE = "MTLFALSIFY_NUMBA"


def forced(variable: str, sides: tuple[str, ...]) -> str | None:
    """The side ``variable`` forces, or None where it is unset or ``auto``.

    Raises:
        ConfigError: The variable holds something other than ``auto`` or one of ``sides``.
    """
    value = os.environ.get(variable, "auto").strip().lower()
    if value in ("", "auto"):
        return None
    if value not in sides:
        choices = ", ".join(("auto", *sides))
        raise ConfigError(f"environment variable {variable}={value!r}: expected one of {choices}")
    return value


def numba_enabled() -> bool:
    """Whether numba is installed and not switched off by ``MTLFALSIFY_NUMBA=off``."""
    if forced(NUMBA_VARIABLE, ("off",)) == "off":
        return False
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _stand_in_njit(*args, **kwargs):
    """Numba's ``njit`` where numba is not used: the function itself, run as Python."""
    if len(args) == 1 and callable(args[0]) and not kwargs:
        return args[0]
    return lambda function: function


if numba_enabled():
    from numba import njit, prange
else:
    njit, prange = _stand_in_njit, range

__all__ = ["LIBM_VARIABLE", "NUMBA_VARIABLE", "forced", "njit", "numba_enabled", "prange"]

"""Built-in systems, looked up by name, and ``module:Class`` references to any other system.

An exception raised by the code of a ``module:Class`` system of the user's own (while its
module is imported, its class instantiated, or later, in its ``simulate``) is the user's
error, not a bug of mtlfalsify: :class:`UserCode` tells the two apart by the traceback and
turns the first into a :class:`UserCodeError` that names the user's function, the exception
and its place in the user's file.

>>> from mtlfalsify.systems import load_system
>>> type(load_system("chasing-cars")).__name__
'ChasingCars'
"""

from __future__ import annotations

import functools
import importlib
import importlib.machinery
import importlib.util
import inspect
import os
import sys
import sysconfig
import traceback
from collections.abc import Callable
from types import ModuleType
from typing import Any

from mtlfalsify.errors import ConfigError, MtlError, UnknownNameError

#: Built-in systems by name, as ``module:Class`` references: nothing is imported (numba, for
#: the chasing-cars kernel) until a system is loaded, so the CLI starts fast.
SYSTEMS: dict[str, str] = {
    "chasing-cars": "mtlfalsify.systems.chasing_cars:ChasingCars",
    "at": "mtlfalsify.systems.automatic_transmission:AutomaticTransmission",
    "afc": "mtlfalsify.systems.afc:AbstractFuelControl",
    "f16": "mtlfalsify.systems.f16:F16",
}

#: Built-in systems that also simulate on torch tensors, by the same names: the same
#: ``simulate`` (bit for bit) plus ``simulate_torch``, for the ``gradient`` falsifier. They need
#: the ``torch`` extra, so :func:`load_system` picks them only when asked (``differentiable``).
DIFFERENTIABLE_SYSTEMS: dict[str, str] = {
    "chasing-cars": "mtlfalsify.systems.chasing_cars_adjoint:DifferentiableChasingCars",
}

#: Top-level packages of this project: a ``module:Class`` reference into them is not the
#: user's code, so an exception in it stays an internal error (a bug to report).
OUR_PACKAGES = frozenset({"mtlfalsify", "frarl"})

__all__ = [
    "DIFFERENTIABLE_SYSTEMS",
    "OUR_PACKAGES",
    "SYSTEMS",
    "AutomaticTransmission",
    "ChasingCars",
    "UserCode",
    "UserCodeError",
    "load_system",
    "missing_arguments",
]


def __getattr__(name: str) -> object:
    """Import :class:`ChasingCars` and :class:`AutomaticTransmission` on first access."""
    if name == "ChasingCars":
        from mtlfalsify.systems.chasing_cars import ChasingCars

        return ChasingCars
    if name == "AutomaticTransmission":
        from mtlfalsify.systems.automatic_transmission import AutomaticTransmission

        return AutomaticTransmission
    raise AttributeError(f"module 'mtlfalsify.systems' has no attribute '{name}'")


def load_system(reference: str, *, differentiable: bool = False) -> object:
    """Instantiate a system from a built-in name or a ``package.module:Class`` reference.

    The class (or zero-argument factory) is called without arguments. A module that is not
    importable from ``sys.path`` is looked for in the current directory too (as ``python -m``
    would), so ``--system mymodel:MySystem`` works without ``PYTHONPATH=.``.

    Args:
        reference: A name of :data:`SYSTEMS` or ``package.module:Class``.
        differentiable: Load a built-in name's :data:`DIFFERENTIABLE_SYSTEMS` variant where it
            has one (a ``module:Class`` reference is loaded as it is).

    Raises:
        UnknownNameError: For an unknown built-in name (with a suggestion).
        UserCodeError: If the user's module (outside :data:`OUR_PACKAGES`) raises while it is
            imported (a SyntaxError included) or its class while it is instantiated.
        ConfigError: If the module cannot be imported or has no such attribute, the class
            needs arguments, or a differentiable variant needs torch and torch is not installed.
    """
    user = UserCode.of(reference)
    if ":" not in reference:
        if reference not in SYSTEMS:
            raise UnknownNameError("system", reference, SYSTEMS)
        variants = DIFFERENTIABLE_SYSTEMS if differentiable else {}
        reference = variants.get(reference, SYSTEMS[reference])
    module_name, _, attribute = reference.partition(":")
    try:
        module = _import_from_path_or_cwd(module_name)
    except ImportError as exc:
        if reference in DIFFERENTIABLE_SYSTEMS.values() and exc.name == "torch":
            raise ConfigError(
                f"the differentiable {attribute} needs torch: pip install 'mtlfalsify[torch]'"
            ) from None
        message = f"cannot import system module '{module_name}': {exc}"
        if user is None:
            raise ConfigError(message) from None
        raise user.error(exc, headline=message) from exc
    except MtlError:  # already says what is wrong, and where
        raise
    except (Exception, SystemExit) as exc:  # the user's module ran and failed
        if user is None:
            raise
        raise user.error(exc, f"importing module '{module_name}'") from exc
    try:
        factory = getattr(module, attribute)
    except AttributeError:
        raise ConfigError(f"module '{module_name}' has no attribute '{attribute}'") from None
    if not callable(factory):
        raise ConfigError(f"'{reference}' is not a class or factory")
    needs_arguments = missing_arguments(factory)
    if needs_arguments:
        raise ConfigError(f"cannot create '{reference}' without arguments: {needs_arguments}")
    try:
        return factory()
    except MtlError:
        raise
    except TypeError as exc:
        if needs_arguments is None:  # no signature to tell a missing argument from a bug by
            raise ConfigError(f"cannot create '{reference}' without arguments: {exc}") from None
        if user is None:
            raise
        raise user.error(exc, f"creating the system ({attribute}())") from exc
    except (Exception, SystemExit) as exc:
        if user is None:
            raise
        raise user.error(exc, f"creating the system ({attribute}())") from exc


def missing_arguments(function: Callable[..., Any], /, **keywords: Any) -> str | None:
    """Why ``function(**keywords)`` is a wrong call; ``""`` if it is right, None if unknown.

    The signature is checked before the call, so that a TypeError raised *inside* the user's
    constructor or method is reported as its error, not as a wrong call.

    >>> missing_arguments(lambda instance=2: None, instance=1)
    ''
    >>> missing_arguments(lambda: None, instance=1)
    "got an unexpected keyword argument 'instance'"
    """
    try:
        signature = inspect.signature(function)
    except (TypeError, ValueError):  # some builtins and C types have no signature
        return None
    try:
        signature.bind(**keywords)
    except TypeError as exc:
        return str(exc)
    return ""


class UserCodeError(ConfigError):
    """An exception raised by the user's own system code, located in the user's file.

    The message names the reference and the user's function, the exception (type and message)
    and, on a second line, ``file:line`` of the last frame of the traceback in the user's code
    with its source line. It pickles (a run in a worker process raises it in the parent).

    Attributes:
        message: The whole message.
        path: The user's file, or None when no frame of the traceback is the user's.
        line: The line in ``path``, or None.
    """

    def __init__(self, message: str, *, path: str | None = None, line: int | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.path = path
        self.line = line


class UserCode:
    """The code of a ``module:Class`` system of the user's, to tell its exceptions from ours.

    The user's files are those of the reference's top-level package (its folders), or the
    module's file for a top-level module, and the other modules beside it (helpers it imports
    from its folder) unless they are ours (:data:`OUR_PACKAGES`) or installed (the standard
    library, site-packages, the environment's prefix). An exception is the user's when its
    traceback passes through one of them: one raised by mtlfalsify's own code (or by a library
    it called) with no frame of the user's on the way stays an internal error.

    Args:
        reference: The ``module:Class`` reference.
    """

    def __init__(self, reference: str) -> None:
        self.reference = reference
        self.module = reference.partition(":")[0]
        self._found: tuple[str, ...] = ()

    @classmethod
    def of(cls, reference: str) -> UserCode | None:
        """The user's code behind ``reference``; None for a built-in name or our own module."""
        if ":" not in reference:
            return None
        top = reference.partition(":")[0].partition(".")[0]
        return None if top in OUR_PACKAGES else cls(reference)

    def is_user_file(self, filename: str) -> bool:
        """Whether ``filename`` (of a traceback frame) holds the user's code."""
        if filename.startswith("<"):  # <frozen importlib._bootstrap>, <string>
            return False
        path = os.path.realpath(filename)
        roots = self.roots()
        if any(_is_within(path, root) for root in roots):
            return True
        beside = {os.path.dirname(root) for root in roots}
        return any(_is_within(path, folder) for folder in beside) and not any(
            _is_within(path, other) for other in _not_user_roots()
        )

    def roots(self) -> tuple[str, ...]:
        """The top-level package's folders, or the module's file (empty if it is not found).

        Taken from the imported module, else found as the import would find it (``sys.path``,
        then the current directory, as :func:`load_system` does) without running its code:
        after a failed import the module is not in ``sys.modules``.
        """
        if self._found:
            return self._found
        top = self.module.partition(".")[0]
        module = sys.modules.get(top)
        if module is not None:
            file = getattr(module, "__file__", None)
            places = list(getattr(module, "__path__", None) or ([file] if file else []))
        else:
            spec = _find_spec(top)
            places = []
            if spec is not None:
                places = list(spec.submodule_search_locations or [])
                if not places and spec.has_location and spec.origin:
                    places = [spec.origin]
        self._found = tuple(os.path.realpath(place) for place in places)
        return self._found

    def error(
        self,
        exc: BaseException,
        doing: str | None = None,
        *,
        headline: str | None = None,
        anywhere: bool = True,
    ) -> UserCodeError | None:
        """The :class:`UserCodeError` for ``exc``, raised while the user's code ran.

        Args:
            exc: The exception, with its traceback.
            doing: What was running, e.g. ``"importing module 'plant'"``; None: the first
                function of the user's in the traceback (the one mtlfalsify called).
            headline: The first line in place of ``--system REF: DOING raised TYPE: MESSAGE``.
            anywhere: If false, return None unless the traceback passes through the user's
                code (for exceptions raised while mtlfalsify's own code runs too).

        Returns:
            The error, or None (only with ``anywhere=False``): not the user's.
        """
        frames = [
            frame
            for frame in traceback.extract_tb(exc.__traceback__)
            if self.is_user_file(frame.filename)
        ]
        if not frames and not anywhere:
            return None
        if doing is None:
            doing = f"{frames[0].name}()" if frames else "the system"
        path: str | None = None
        line: int | None = None
        function: str | None = None
        source = ""
        if isinstance(exc, SyntaxError) and exc.filename:  # the parser's place, not a frame's
            path, line, source = exc.filename, exc.lineno, (exc.text or "").strip()
            detail = f"SyntaxError: {exc.msg}"
        else:
            if frames:
                last = frames[-1]
                path, line, function, source = last.filename, last.lineno, last.name, last.line
            detail = _describe(exc)
        message = headline or f"--system {self.reference}: {doing} raised {detail}"
        if path is not None:
            message += f"\n  {path}:{line}:" + (f" in {function}:" if function else "")
            message += f" {source}" if source else ""
        return UserCodeError(message, path=path, line=line)

    def call(self, doing: str, function: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """``function(*args, **kwargs)``, the user's function: its exceptions as UserCodeError.

        Raises:
            UserCodeError: Whatever ``function`` raised (but an MtlError, raised as it is).
        """
        try:
            return function(*args, **kwargs)
        except MtlError:
            raise
        except (Exception, SystemExit) as exc:
            raise self.error(exc, doing) from exc

    def __repr__(self) -> str:
        """``UserCode('module:Class')``."""
        return f"UserCode({self.reference!r})"


@functools.cache
def _not_user_roots() -> tuple[str, ...]:
    """Folders whose files are never the user's: our packages, the stdlib, installed packages."""
    ours = os.path.dirname(os.path.dirname(os.path.realpath(__file__)))  # mtlfalsify/
    roots = {ours, os.path.join(os.path.dirname(ours), "frarl")}
    paths = sysconfig.get_paths()
    roots.update(
        paths[key] for key in ("stdlib", "platstdlib", "purelib", "platlib") if key in paths
    )
    roots.update((sys.prefix, sys.base_prefix, sys.exec_prefix))
    resolved = {os.path.realpath(root) for root in roots}
    return tuple(root for root in resolved if root != os.sep)  # a prefix of / would hide all


def _find_spec(name: str) -> importlib.machinery.ModuleSpec | None:
    """The spec of top-level module ``name`` on ``sys.path`` or in the current directory."""
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        spec = None
    return spec or importlib.machinery.PathFinder.find_spec(name, [os.getcwd()])


def _describe(exc: BaseException) -> str:
    """``TYPE: message`` (``TYPE`` alone for an empty message; SystemExit with its code)."""
    if isinstance(exc, SystemExit):
        return f"SystemExit (sys.exit({exc.code!r}))"
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _is_within(path: str, root: str) -> bool:
    return path == root or path.startswith(root.rstrip(os.sep) + os.sep)


def _import_from_path_or_cwd(module_name: str) -> ModuleType:
    """``importlib.import_module``, retried with the current directory first on ``sys.path``."""
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        top = module_name.partition(".")[0]
        if exc.name not in (top, module_name) or os.getcwd() in sys.path:
            raise
    sys.path.insert(0, os.getcwd())
    try:
        return importlib.import_module(module_name)
    finally:
        sys.path.remove(os.getcwd())

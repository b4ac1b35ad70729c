"""The one way mtlfalsify and frarl write a file: atomically, never losing what was there.

Every file either package writes (traces, results, plots, models, checkpoints, reports) goes
through :func:`atomic_write`: the content is written to a temporary file in the destination's
folder, flushed and fsynced, then moved into place in one ``rename``. A reader therefore sees
the old file or the whole new one, never half of one; a full disk or a crash leaves no partial
file under the destination's name (the temporary file is removed). Files get the permissions a
plain ``open(path, "w")`` would give them (``0o666`` less the umask), not ``mkstemp``'s 0600.

An existing destination is never replaced unless ``overwrite=True``; without it the final move
is a hard link, which fails if the name appeared meanwhile, so a concurrent writer is not
clobbered either. Every :class:`OSError` becomes a :class:`WriteError` (an
:class:`~mtlfalsify.errors.MtlError`, exit code 2) that names the path and the reason.

>>> import pathlib, tempfile
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> with atomic_write(folder / "a.txt") as handle:
...     _ = handle.write("hello")
>>> (folder / "a.txt").read_text()
'hello'
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

from mtlfalsify.errors import WriteError

__all__ = ["WriteError", "atomic_write", "atomic_write_bytes", "atomic_write_text", "write_with"]


def _umask() -> int:
    """The process umask (read without changing it for longer than one call)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _describe(exc: OSError) -> str:
    return exc.strerror or str(exc)


def _place(temporary: Path, target: Path, overwrite: bool) -> None:
    """Move ``temporary`` to ``target``; without ``overwrite`` fail if ``target`` exists."""
    if overwrite:
        os.replace(temporary, target)
        return
    try:
        os.link(temporary, target)  # atomic and fails if the name exists, unlike os.replace
    except FileExistsError:
        raise WriteError("file exists; refusing to overwrite it", path=str(target)) from None
    except OSError:  # file systems without hard links: check, then rename
        if target.exists():
            raise WriteError("file exists; refusing to overwrite it", path=str(target)) from None
        os.replace(temporary, target)
    else:
        temporary.unlink()


@contextlib.contextmanager
def _staged(target: Path, suffix: str, overwrite: bool) -> Iterator[tuple[int, Path]]:
    """A temporary file beside ``target`` (descriptor, path), moved into place on success.

    The body writes through the descriptor or the path (and closes the descriptor if it
    uses the path); on leaving, the file gets umask permissions, is fsynced and placed as
    :func:`_place` says. Every OS failure becomes a :class:`WriteError`; the temporary file
    never outlives the block.
    """
    if target.exists() and not overwrite:
        raise WriteError("file exists; refusing to overwrite it", path=str(target))
    try:
        fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix, dir=target.parent)
    except OSError as exc:
        raise WriteError(f"cannot write here: {_describe(exc)}", path=str(target)) from None
    temporary = Path(name)
    try:
        try:
            yield fd, temporary
            os.chmod(temporary, 0o666 & ~_umask())
            with open(temporary, "rb") as handle:
                os.fsync(handle.fileno())
            _place(temporary, target, overwrite)
        except OSError as exc:
            raise WriteError(f"cannot write: {_describe(exc)}", path=str(target)) from None
    finally:
        temporary.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_write(
    path: str | os.PathLike[str],
    mode: str = "w",
    *,
    overwrite: bool = False,
    encoding: str | None = "utf-8",
    newline: str | None = "",
) -> Iterator[IO[Any]]:
    r"""Open a temporary file that replaces ``path`` when the ``with`` block succeeds.

    Args:
        path: The destination file; its folder must exist.
        mode: ``"w"`` (text) or ``"wb"`` (binary).
        overwrite: Replace an existing file (refused by default).
        encoding: Text encoding (ignored for binary mode).
        newline: Newline translation for text mode (``""``: write ``\n`` as given).

    Yields:
        The open temporary file.

    Raises:
        WriteError: The destination exists and ``overwrite`` is false, or the folder cannot
            be written (full disk, read-only, missing), with the path and the reason.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write mode must be 'w' or 'wb', not {mode!r}")
    binary = "b" in mode  # binary files take no encoding and no newline translation
    encoding, newline = (None, None) if binary else (encoding, newline)
    with (
        _staged(Path(path), ".tmp", overwrite) as (fd, _),
        os.fdopen(fd, mode, encoding=encoding, newline=newline) as handle,
    ):
        yield handle


def atomic_write_text(path: str | os.PathLike[str], text: str, *, overwrite: bool = False) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; see :func:`atomic_write`."""
    with atomic_write(path, overwrite=overwrite) as handle:
        handle.write(text)
    return Path(path)


def atomic_write_bytes(
    path: str | os.PathLike[str], data: bytes, *, overwrite: bool = False
) -> Path:
    """Write ``data`` to ``path`` atomically; see :func:`atomic_write`."""
    with atomic_write(path, "wb", overwrite=overwrite) as handle:
        handle.write(data)
    return Path(path)


def write_with(
    path: str | os.PathLike[str],
    writer: Callable[[Path], object],
    *,
    overwrite: bool = False,
) -> Path:
    """Let ``writer(temporary_path)`` write a file (e.g. ``savefig``, ``model.save``) atomically.

    For libraries that insist on writing by path themselves: ``writer`` gets a temporary path
    in the destination folder with the destination's suffix; when it returns, the file is
    fsynced and moved into place as in :func:`atomic_write`.

    Raises:
        WriteError: As :func:`atomic_write`.
    """
    target = Path(path)
    with _staged(target, f".tmp{target.suffix}", overwrite) as (fd, temporary):
        os.close(fd)
        writer(temporary)
    return target

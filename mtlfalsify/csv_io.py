r"""Read traces from CSV files and write them back (counterexamples, examples).

A trace file is comma-separated UTF-8 text with a header line naming the columns; one column is
the time (``time``, else ``t``, else the name given as ``time_column``) and every other column
is a signal. Every cell must be a finite number and the times must increase strictly.

The reader is pandas' C parser with ``dtype=float64``: a 10^6-row, six-column file loads in
about 0.4 s on the 2-core development machine. Only when that fast path fails (a non-numeric
cell, a hole, NaN/inf) does a second, string-typed pass locate the first bad cell, so the
error names its 1-based file line (the header is line 1) and its column::

    data/run.csv: line 17: column 'v_ego': error: non-numeric value 'fast'

>>> import tempfile, pathlib, numpy as np
>>> path = pathlib.Path(tempfile.mkdtemp()) / "tr.csv"
>>> _ = path.write_text("time,x\n0,1.5\n0.1,-2\n")
>>> read_trace(path)["x"].tolist()
[1.5, -2.0]
"""

from __future__ import annotations

import csv
import os
import re
import tempfile
from pathlib import Path
from typing import NoReturn

import numpy as np
import pandas as pd

from mtlfalsify.errors import TraceError, did_you_mean
from mtlfalsify.trace import Trace

#: Time column names tried, in order, when none is given.
DEFAULT_TIME_COLUMNS = ("time", "t")

# pandas reports a row with too many fields as "Expected 2 fields in line 3, saw 3".
_TOO_MANY_FIELDS = re.compile(r"Expected (\d+) fields in line (\d+), saw (\d+)")
# The header is file line 1, so data row i (0-based) is file line i + 2.
_FIRST_DATA_LINE = 2


def read_trace(path: str | os.PathLike[str], *, time_column: str | None = None) -> Trace:
    """Read a CSV trace: a header line, a time column, and one numeric column per signal.

    Args:
        path: The CSV file.
        time_column: Name of the time column; by default ``time``, or else ``t``.

    Returns:
        An unbatched :class:`~mtlfalsify.trace.Trace` whose signals are all non-time columns,
        in file order, with ``trace.path`` set to ``str(path)``.

    Raises:
        TraceError: Located at the file, line and column: the file is missing, unreadable or
            empty; the header is missing, has an unnamed or duplicate column, or lacks the time
            column (the message lists the columns and suggests the closest); a cell is missing,
            non-numeric, NaN or infinite; a row has too many fields; the timestamps do not
            increase strictly.
    """
    where = str(path)
    names = _read_header(where)
    time_name = _pick_time_column(names, time_column, where)
    values = _read_numeric(where, names).to_numpy(dtype=np.float64)  # (rows, columns)
    values = values[: _data_length(~np.isnan(values))]
    if values.size == 0:
        raise TraceError("no data rows after the header", path=where)
    if not np.isfinite(values).all():
        _raise_first_bad_cell(where, names)
    columns = dict(zip(names, values.T, strict=True))
    times = columns.pop(time_name)
    _check_increasing(times, time_name, where)
    return Trace(times, columns, path=where)


def write_trace(trace: Trace, path: str | os.PathLike[str], *, force: bool = False) -> Path:
    """Write an unbatched trace as CSV (``time`` first, then the signals) that reads back exactly.

    Floats are written in their shortest round-trip form, so ``read_trace(write_trace(tr, p))``
    reproduces every value bit for bit. The file is written to a temporary file in the target
    folder and moved into place with :func:`os.replace`, so a reader never sees half a file.

    Args:
        trace: The trace to write; a batched trace must be narrowed first with ``select(i)``.
        path: Destination file.
        force: Overwrite an existing file (refused by default).

    Returns:
        The destination path.

    Raises:
        TraceError: The trace is batched, has a signal named ``time``, the file exists and
            ``force`` is false, or the folder cannot be written.
    """
    target = Path(path)
    if trace.is_batched:
        raise TraceError(
            "cannot write a batched trace as CSV; write one trace with trace.select(i)",
            path=str(target),
        )
    if "time" in trace.names:
        raise TraceError("a signal named 'time' would clash with the time column", path=str(path))
    if target.exists() and not force:
        raise TraceError("file exists; refusing to overwrite it without --force", path=str(path))
    frame = pd.DataFrame({"time": trace.times, **{name: trace[name] for name in trace.names}})
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise TraceError(f"cannot write here: {exc.strerror}", path=str(path)) from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
            frame.to_csv(handle, index=False, lineterminator="\n")
        os.replace(tmp_name, target)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise
    return target


# ----------------------------------------------------------------------------- the header


def _read_header(where: str) -> list[str]:
    """Return the stripped column names of the first line, validated."""
    try:
        with open(where, encoding="utf-8-sig", newline="") as handle:
            first = handle.readline()
            if not first.strip():
                rest = handle.read(1)
                reason = "file is empty" if not first and not rest else "the first line is blank"
                raise TraceError(f"{reason}; expected a header line such as 'time,x'", path=where)
    except FileNotFoundError:
        raise TraceError("no such file", path=where) from None
    except IsADirectoryError:
        raise TraceError("is a directory, not a CSV file", path=where) from None
    except UnicodeDecodeError:
        raise TraceError("not UTF-8 text; is this a CSV file?", path=where) from None
    except OSError as exc:
        raise TraceError(f"cannot read the file: {exc.strerror}", path=where) from None
    names = [name.strip() for name in next(csv.reader([first]))]
    other = [sep for sep in ";\t|" if len(names) == 1 and sep in names[0]]
    if other:
        raise TraceError(
            f"the header has no comma but {other[0]!r}; the columns must be separated by commas",
            path=where,
            row=1,
        )
    if all(_is_number(name) for name in names):
        raise TraceError(
            "the first line holds numbers, not column names; a header line such as "
            "'time,x' is required",
            path=where,
            row=1,
        )
    for position, name in enumerate(names, start=1):
        if not name:
            raise TraceError(f"column {position} of the header has no name", path=where, row=1)
    duplicates = sorted({name for name in names if names.count(name) > 1})
    if duplicates:
        listed = ", ".join(f"'{name}'" for name in duplicates)
        raise TraceError(f"duplicate column names in the header: {listed}", path=where, row=1)
    return names


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _pick_time_column(names: list[str], requested: str | None, where: str) -> str:
    """Return the time column: ``requested`` if given, else the first of ``time``, ``t``."""
    columns = ", ".join(names)
    if requested is not None:
        if requested in names:
            return requested
        raise TraceError(
            f"no time column '{requested}'{did_you_mean(requested, names)} (columns: {columns})",
            path=where,
            row=1,
        )
    for candidate in DEFAULT_TIME_COLUMNS:
        if candidate in names:
            return candidate
    hint = did_you_mean("time", names) or did_you_mean("t", names)
    if hint:
        hint = hint.replace("did you mean", "did you mean --time-column")
    raise TraceError(
        f"no time column: expected a column named 'time' or 't'{hint} (columns: {columns}); "
        "name another one with --time-column",
        path=where,
        row=1,
    )


# ----------------------------------------------------------------------------- the data


def _read_numeric(where: str, names: list[str]) -> pd.DataFrame:
    """The fast path: every cell parsed as float64 by pandas' C reader (holes become NaN)."""
    try:
        return _read_csv(where, names, dtype=np.float64)
    except pd.errors.ParserError as exc:
        _raise_parser_error(exc, where)
    except ValueError:  # a non-numeric cell; pandas names neither its row nor its column
        _raise_first_bad_cell(where, names)


def _read_csv(where: str, names: list[str], **options: object) -> pd.DataFrame:
    try:
        # skip_blank_lines=False keeps data row i on file line i + 2, so errors can name it.
        return pd.read_csv(
            where,
            engine="c",
            header=0,
            names=names,
            skipinitialspace=True,
            skip_blank_lines=False,
            encoding="utf-8-sig",
            **options,
        )
    except UnicodeDecodeError:
        raise TraceError("not UTF-8 text; is this a CSV file?", path=where) from None


def _raise_parser_error(exc: pd.errors.ParserError, where: str) -> NoReturn:
    match = _TOO_MANY_FIELDS.search(str(exc))
    if match is None:
        raise TraceError(f"malformed CSV: {exc}", path=where) from None
    expected, line, saw = match.groups()
    raise TraceError(
        f"{saw} fields, but the header names {expected} columns", path=where, row=int(line)
    ) from None


def _data_length(filled: np.ndarray) -> int:
    """The number of rows up to the last one with a value: blank lines at the end are ignored.

    ``filled`` is the (rows, columns) mask of cells that hold something.
    """
    if filled.size and filled[-1].any():  # the common case: no blank line at the end
        return int(filled.shape[0])
    rows = np.flatnonzero(filled.any(axis=1))
    return int(rows[-1]) + 1 if rows.size else 0


def _raise_first_bad_cell(where: str, names: list[str]) -> NoReturn:
    """Re-read the file as text and raise a TraceError for the first cell that is not finite.

    Scans column by column with vectorised conversion (no loop over rows) and reports the cell
    on the earliest line, first column first.
    """
    text = _read_csv(where, names, dtype=str, na_filter=False, keep_default_na=False)
    text = text.apply(lambda column: column.str.strip())
    text = text.iloc[: _data_length((text != "").to_numpy())]
    blank_rows = (text == "").all(axis=1).to_numpy()
    if blank_rows.any():
        row = int(np.argmax(blank_rows))
        raise TraceError("blank line inside the data", path=where, row=row + _FIRST_DATA_LINE)
    best: tuple[int, int, str] | None = None  # (row, column position, name)
    for position, name in enumerate(names):
        numbers = pd.to_numeric(text[name], errors="coerce").to_numpy(dtype=np.float64)
        bad = np.flatnonzero(~np.isfinite(numbers))
        if bad.size and (best is None or bad[0] < best[0]):
            best = (int(bad[0]), position, name)
    if best is None:  # the fast path saw a bad cell, so this pass must find one
        raise AssertionError(f"{where}: the bad cell was not found on re-reading")
    row, _, name = best
    cell = str(text[name].iloc[row])
    if cell == "":
        message = "missing value"
    elif _is_number(cell):
        message = f"value {cell!r} is not a finite number"
    else:
        message = f"non-numeric value {cell!r}"
    raise TraceError(message, path=where, row=row + _FIRST_DATA_LINE, column=name)


def _check_increasing(times: np.ndarray, name: str, where: str) -> None:
    steps = np.flatnonzero(np.diff(times) <= 0)
    if steps.size:
        i = int(steps[0])
        later, earlier = float(times[i + 1]), float(times[i])
        raise TraceError(
            f"timestamps must increase strictly: {later!r} follows {earlier!r} "
            f"on line {i + _FIRST_DATA_LINE}",
            path=where,
            row=i + 1 + _FIRST_DATA_LINE,
            column=name,
        )

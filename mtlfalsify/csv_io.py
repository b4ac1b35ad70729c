r"""Read traces from CSV files and write them back (counterexamples, examples).

A trace file is comma-separated UTF-8 text with a header line naming the columns; one column is
the time (``time``, else ``t``, else the name given as ``time_column``) and every other column
is a signal. Every cell must be a finite number and the times must increase strictly.

The input is read exactly once (:mod:`mtlfalsify.trace_source`): a path, ``-`` for standard
input, a pipe or FIFO; gzip, bzip2, xz, zstd and one-member zip content is decompressed
(recognised by its magic bytes, not the suffix). A UTF-8 byte order mark before the header is
skipped. Empty or whitespace-only lines at the end of the input are ignored; any other line
is a row, so a blank line, a line of commas only, or a row of ``NaN``, ``NA``, ``NULL``,
``#N/A`` ... cells, is an error wherever it stands (no NA spelling is special). A row is one
line: cells may be quoted (``"1.5"``), but a quote must close on its line.

**One reader for check and monitor.** :class:`RowParser` reads the bytes of a trace in any
pieces: :func:`read_trace` (``mtlfalsify check``) gives it the whole input at once,
``mtlfalsify monitor`` the pieces a pipe or a growing file delivers (through
:mod:`mtlfalsify.online.rows`). It parses the complete lines it has with pandas' C reader and
holds back a last line without a line end and trailing blank lines (rows only if more
follows), and every error it reports is the one on the earliest line, so the answer does not
depend on the pieces: for every input both commands accept the same values or reject it with
the same located message.

The parser is pandas' C reader with ``dtype=float64``: a 10^6-row, six-column file takes about
0.5 s of CPU on the 2-core development machine (``benchmarks/csv_read.py``). A row with more
fields than the header is an error (pandas would silently take the first column as an index).
Only when the fast path fails (a non-numeric cell, a hole, NaN/inf) does a second,
string-typed pass over the same bytes judge every cell by one rule (ASCII decimal syntax,
surrounded by ASCII whitespace at most) and locate the first bad cell, so the error names its
1-based file line (the header is line 1) and its column::

    data/run.csv: line 17: column 'v_ego': error: non-numeric value 'fast'

**Limits.** A line (the header or a row) may hold at most :data:`MAX_LINE_BYTES` (64 MiB)
and a cell (a column name or a value) at most :data:`MAX_CELL_BYTES` (1 MiB), line ends not
counted; more is a located error (``run.csv: line 3: column 'x': error: a cell of 10485760
bytes; at most 1 MiB per cell``), found before pandas sees the line, and ``monitor`` stops
at a line that passes the limit without a line end (``/dev/zero``) instead of buffering it.
The input as a whole is limited by :mod:`mtlfalsify.trace_source` (``check``: 1 GiB, after
decompression; ``MTLFALSIFY_MAX_INPUT_BYTES`` sets another limit).

>>> import tempfile, pathlib, numpy as np
>>> path = pathlib.Path(tempfile.mkdtemp()) / "tr.csv"
>>> _ = path.write_text("time,x\n0,1.5\n0.1,-2\n")
>>> read_trace(path)["x"].tolist()
[1.5, -2.0]
"""

from __future__ import annotations

import csv
import io
import os
import re
import warnings
from collections import Counter
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from mtlfalsify.atomic import atomic_write
from mtlfalsify.errors import TraceError, WriteError, did_you_mean
from mtlfalsify.trace import Trace
from mtlfalsify.trace_source import describe_bytes, read_source, source_name

FloatArray = NDArray[np.float64]

#: Time column names tried, in order, when none is given.
DEFAULT_TIME_COLUMNS = ("time", "t")
#: The longest line (the header or a row) a trace may have, in bytes, its line end excluded.
MAX_LINE_BYTES = 64 << 20
#: The longest cell (a column name or a value) a trace may have, in bytes.
MAX_CELL_BYTES = 1 << 20

# pandas reports a row with too many fields as "Expected 2 fields in line 3, saw 3".
_TOO_MANY_FIELDS = re.compile(r"Expected (\d+) fields in line (\d+), saw (\d+)")
_BOM = b"\xef\xbb\xbf"
# A POSIX (ustar) or GNU tar archive has "ustar" at offset 257 of its first block.
_TAR_MAGIC_OFFSET = 257
# Rows per chunk of the locating pass: bounded memory, and an early bad cell is found early.
_CHUNK_ROWS = 1 << 16
# What may surround a number in a cell (what pandas' C parser skips): ASCII whitespace only.
_ASCII_SPACE = " \t\n\v\f\r"
_WHITESPACE = _ASCII_SPACE.encode()
# The one rule for a numeric cell: ASCII decimal notation, as the C parser reads it (no "_"
# digit groups, no non-ASCII digits, no hex, no NA spellings). Written so that a failing
# match backtracks in linear time (a 10^6-digit cell is judged in milliseconds).
_DECIMAL = r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
# Spellings of inf and nan that Python reads as numbers: reported as "not a finite number".
_NON_FINITE = re.compile(r"[+-]?(?:inf|infinity|nan)", re.IGNORECASE)
# Cells longer than this are shown cut in messages.
_SHOWN_CHARACTERS = 60


class RowChunk(NamedTuple):
    """Rows parsed together: ``values`` of shape (rows, columns), in header order."""

    values: FloatArray
    #: The 1-based file line of the first row.
    line: int


def read_trace(path: str | os.PathLike[str], *, time_column: str | None = None) -> Trace:
    """Read a CSV trace: a header line, a time column, and one numeric column per signal.

    Args:
        path: The CSV file (possibly compressed), a pipe, or ``-`` for standard input.
        time_column: Name of the time column; by default ``time``, or else ``t``.

    Returns:
        An unbatched :class:`~mtlfalsify.trace.Trace` whose signals are all non-time columns,
        in file order, with ``trace.path`` set to ``str(path)`` (``<stdin>`` for ``-``).

    Raises:
        TraceError: Located at the file, line and column: the file is missing, unreadable,
            an archive, damaged compressed data, over a limit, not UTF-8 or empty; the header
            is missing, has an unnamed or duplicate column, or lacks the time column (the
            message lists the columns and suggests the closest); a cell is missing,
            non-numeric, NaN or infinite; a row has too many fields; the timestamps do not
            increase strictly. The error on the earliest line is the one reported.
    """
    where = source_name(path)
    parser = RowParser(where, time_column=time_column)
    chunks = [
        chunk.values
        for chunk in (parser.feed(read_source(path)), parser.close())
        if chunk is not None
    ]
    values = chunks[0] if len(chunks) == 1 else np.concatenate(chunks)
    assert parser.names is not None
    assert parser.time_index is not None
    columns = dict(zip(parser.names, values.T, strict=True))
    times = columns.pop(parser.names[parser.time_index])
    return Trace(times, columns, path=where)


def write_trace(trace: Trace, path: str | os.PathLike[str], *, force: bool = False) -> Path:
    """Write an unbatched trace as CSV (``time`` first, then the signals) that reads back exactly.

    Floats are written in their shortest round-trip form, so ``read_trace(write_trace(tr, p))``
    reproduces every value bit for bit. The file is written through
    :func:`mtlfalsify.atomic.atomic_write`: a reader never sees half a file, a full disk
    leaves nothing behind, and the file gets the umask's permissions.

    Args:
        trace: The trace to write; a batched trace must be narrowed first with ``select(i)``.
        path: Destination file.
        force: Overwrite an existing file (refused by default).

    Returns:
        The destination path.

    Raises:
        TraceError: The trace is batched or has a signal named ``time``.
        WriteError: The file exists and ``force`` is false, or it cannot be written (missing
            or read-only folder, full disk), with the path and the reason.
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
        raise WriteError("file exists; refusing to overwrite it without --force", path=str(path))
    frame = pd.DataFrame({"time": trace.times, **{name: trace[name] for name in trace.names}})
    with atomic_write(target, overwrite=force) as handle:
        frame.to_csv(handle, index=False, lineterminator="\n")
    return target


class _Body:
    """Lines to parse: ``data[start:]``, without copying ``data`` (pandas reads it from start).

    ``check`` gives the reader a whole file; its rows are everything after the header line,
    and a copy of them would cost as much as a tenth of pandas' parse.
    """

    __slots__ = ("data", "start")

    def __init__(self, data: bytes, start: int = 0) -> None:
        self.data = data
        self.start = start

    def __len__(self) -> int:
        return len(self.data) - self.start

    def open(self) -> io.BytesIO:
        handle = io.BytesIO(self.data)  # shares the bytes until written to
        handle.seek(self.start)
        return handle

    def codes(self) -> np.ndarray:
        return np.frombuffer(self.data, dtype=np.uint8, offset=self.start)

    def has(self, byte: bytes) -> bool:
        return self.data.find(byte, self.start) >= 0

    def find(self, byte: bytes, start: int, stop: int) -> int:
        """Like ``bytes.find`` on the lines (offsets relative to the body)."""
        found = self.data.find(byte, self.start + start, self.start + stop)
        return found - self.start if found >= 0 else -1

    def text(self, start: int = 0, stop: int | None = None) -> bytes:
        """A copy of lines' bytes ``[start:stop]`` (error paths)."""
        end = len(self.data) if stop is None else self.start + stop
        return self.data[self.start + start : end]


class _LineError(Exception):
    """An error at one line that stops the parse; a line before it may still hold an error."""

    def __init__(self, error: TraceError) -> None:
        super().__init__(str(error))
        self.error = error


class RowParser:
    r"""The CSV trace reader: bytes in any pieces -> rows of finite floats, or a located error.

    ``feed`` parses the complete lines it has (after what earlier pieces left over) and
    returns their values; ``close`` parses the rest at the end of the input. The first line
    is the header (a UTF-8 byte order mark before it is skipped). A last line without a line
    end, and whitespace-only lines after the last row, are held back until more arrives; a
    held line that passes :data:`MAX_LINE_BYTES` is an error at once. Whatever the pieces,
    the rows and the error reported (the one on the earliest line) are those of the whole
    input read at once: :func:`read_trace` is ``feed(everything)`` then ``close()``.

    Args:
        where: The input's name for messages (``<stdin>`` for standard input).
        time_column: The time column's name, or None for ``time``, else ``t``.

    Attributes:
        names: The column names once the header is read, else None.
        time_index: The time column's position in ``names``, once known.
        rows: How many rows have been parsed.

    Example:
        >>> parser = RowParser("live.csv")
        >>> parser.feed(b"time,x\n0,1\n1,") is None  # "1," may still grow
        False
        >>> parser.feed(b"2\n").values.tolist(), parser.close()
        ([[1.0, 2.0]], None)
    """

    def __init__(self, where: str, *, time_column: str | None = None) -> None:
        self.where = where
        self.time_column = time_column
        self.names: list[str] | None = None
        self.time_index: int | None = None
        self.rows = 0
        # Bytes not parsed yet, from the start of a line: the first bytes before the header
        # is complete, else at most one held blank line and the partial last line.
        self._pending = b""
        # Pieces after _pending that hold no line end (a long line arriving), not joined yet:
        # joining on every piece would copy the line again each time.
        self._more: list[bytes] = []
        self._open = 0  # bytes of the line _pending (and _more) ends with, not yet ended
        self._line = 1  # the file line _pending starts at
        self._blank = 0  # blank lines held back (only the first is kept in _pending)
        self._previous: tuple[float, int] | None = None  # the last row's time and line

    def feed(self, data: bytes) -> RowChunk | None:
        """Parse the complete lines of ``data`` after what was held back; None if no rows.

        Raises:
            TraceError: A malformed header or row, located; a line past the line limit.
        """
        if self._pending and not self._pending.endswith(b"\r") and not _has_line_end(data):
            self._more.append(data)  # the open line goes on
            self._open += len(data)
            if self._open <= MAX_LINE_BYTES:
                return None
            data = b""  # past the limit: the checks below raise the located error
        text = self._gathered() if self._pending else b""
        text = text + data if text and data else text or data
        begin = 0
        if self.names is None:
            after = self._header(text, final=False)
            if after is None:
                self._pending, self._open = text, len(text)
                return None
            begin = after
        return self._take(text, begin, final=False)

    def close(self) -> RowChunk | None:
        """Parse what is held back (a last line may lack its line end); None if no rows.

        Raises:
            TraceError: As :meth:`feed`; also an empty input, or no data row after the header.
        """
        text, self._pending = self._gathered(), b""
        begin = 0
        if self.names is None:
            after = self._header(text, final=True)
            assert after is not None
            begin = after
        chunk = self._take(text, begin, final=True)
        if self.rows == 0:
            raise TraceError("no data rows after the header", path=self.where)
        return chunk

    def incomplete_line(self) -> int | None:
        """The file line of a held last line that has no line end and is not blank, or None."""
        text = self._pending = self._gathered()
        if text.endswith(b"\r"):  # a line end (of an old Mac file), complete at the end
            return None
        if self.names is None:
            return 1 if text.strip(_WHITESPACE).removeprefix(_BOM).strip(_WHITESPACE) else None
        end = _complete_end(text)
        return self._line + self._blank if text[end:].strip(_WHITESPACE) else None

    def _gathered(self) -> bytes:
        """``_pending`` with the pieces of its open line joined to it."""
        if self._more:
            self._pending = b"".join([self._pending, *self._more])
            self._more = []
        return self._pending

    # ------------------------------------------------------------------------- the header

    def _header(self, text: bytes, *, final: bool) -> int | None:
        """Read the header line of ``text``; return the offset after it (None: not complete)."""
        if not final and len(text) < len(_BOM) and _BOM.startswith(text):
            return None  # a byte order mark may be arriving
        start = len(_BOM) if text.startswith(_BOM) else 0
        end = _first_line_end(text, start, final=final)
        if (end is None or end > _TAR_MAGIC_OFFSET) and (
            text[_TAR_MAGIC_OFFSET : _TAR_MAGIC_OFFSET + 5] == b"ustar"
        ):
            raise TraceError(
                "is a tar archive, not a CSV file; extract the trace from it first",
                path=self.where,
            )
        if end is None:
            if len(text) - start > MAX_LINE_BYTES:
                raise _long_line(len(text) - start, self.where, 1, ended=False)
            return None
        line = text[start:end].rstrip(b"\r\n")
        if len(line) > MAX_LINE_BYTES:
            raise _long_line(len(line), self.where, 1)
        self.names = _header_names(line, self.where, empty=start == len(text))
        self.time_index = self.names.index(
            _pick_time_column(self.names, self.time_column, self.where)
        )
        self._line = 2
        return end

    # ------------------------------------------------------------------------- the rows

    def _take(self, text: bytes, begin: int, *, final: bool) -> RowChunk | None:
        """Parse ``text[begin:]`` up to its last complete non-blank line; hold the rest."""
        end = len(text) if final else max(_complete_end(text), begin)
        stop = _content_end(text, end, begin)
        if stop == begin:  # blank lines and a partial line only
            self._hold(text[begin:] if begin else text, end - begin, final=final)
            return None
        cut = _after_line_end(text, stop, end)
        first = self._line
        body = _Body(text, begin) if cut == len(text) else _Body(text[begin:cut])
        values = self._parse(body, first, self._previous)
        assert self.time_index is not None
        self.rows += len(values)
        self._line += len(values)  # a row is one line
        self._blank = 0
        self._previous = (float(values[-1, self.time_index]), self._line - 1)
        rest = text[cut:]
        self._hold(rest, len(rest) if final else _complete_end(rest), final=final)
        return RowChunk(values, first)

    def _hold(self, text: bytes, end: int, *, final: bool) -> None:
        """Keep ``text``: blank complete lines up to ``end``, then a partial line.

        ``text`` starts with the held blank line, if one is held. The blank lines are kept
        as their first one (a row only if more follows, and then the earliest error), the
        count of them in ``_blank``; the partial line whole, up to the line limit.
        """
        held = bool(self._blank)
        if end:
            index, length = _longest_line(text[:end])
            if length > MAX_LINE_BYTES:
                line = self._line + index + (self._blank - 1 if held and index else 0)
                raise _long_line(length, self.where, line)
        if final:  # trailing blank lines are not rows
            self._pending, self._blank = b"", 0
            return
        partial = text[end:]
        if end:
            lines = _count_lines(text[:end])
            self._blank = self._blank + lines - 1 if held else lines
            text = text[: _after_line_end(text, 0, end)] + partial
        self._pending, self._open = text, len(partial)
        if len(partial.rstrip(b"\r")) > MAX_LINE_BYTES:
            if self._blank:  # the held blank line is a row now, and the earlier error
                self._parse(_Body(text), self._line, self._previous)
            raise _long_line(len(partial), self.where, self._line + self._blank, ended=False)

    def _parse(self, body: _Body, first: int, previous: tuple[float, int] | None) -> FloatArray:
        """The values of the lines of ``body`` (file line ``first`` on), or the earliest error."""
        try:
            return self._parse_lines(body, first, previous)
        except _LineError as stop:
            line = stop.error.row
            if line is not None and line > first:  # an earlier line may hold another error
                starts = _line_bounds(body)[0]
                if line - first < len(starts):
                    prefix = body.text(0, int(starts[line - first]))
                    self._parse(_Body(prefix), first, previous)
            raise stop.error from None

    def _parse_lines(
        self, body: _Body, first: int, previous: tuple[float, int] | None
    ) -> FloatArray:
        assert self.names is not None
        assert self.time_index is not None
        error = _structural_error(body, first, self.names, self.where)
        if error is not None:
            raise _LineError(error)
        values, bad = self._numbers(body, first)
        name = self.names[self.time_index]
        _check_increasing(values[:, self.time_index], name, self.where, first, previous)
        if bad is not None:
            raise bad
        return values

    def _numbers(self, body: _Body, first: int) -> tuple[FloatArray, TraceError | None]:
        """The values, pandas' float64 fast path else the judging pass, and a bad cell's error.

        With an error, the values are those of the rows before the bad one.
        """
        assert self.names is not None
        names, where = self.names, self.where
        try:
            with warnings.catch_warnings():
                # pandas warns, with index_col=False, when the first row has a field too many
                warnings.simplefilter("error", pd.errors.ParserWarning)
                try:
                    values = _read_csv(body, names, dtype=np.float64).to_numpy(dtype=np.float64)
                except (pd.errors.ParserError, UnicodeDecodeError):
                    raise
                except ValueError:  # a non-numeric cell; pandas names neither row nor column
                    return _judge_cells(body, names, where, first)
                if not np.isfinite(values).all():
                    return _judge_cells(body, names, where, first)
                return values, None
        except pd.errors.ParserWarning:
            raise _LineError(_field_count_error(body, names, where, first, None)) from None
        except pd.errors.ParserError as exc:
            raise _LineError(_field_count_error(body, names, where, first, exc)) from None
        except UnicodeDecodeError:
            try:
                body.text().decode("utf-8")
            except UnicodeDecodeError as exc:
                starts = _line_bounds(body)[0]
                line: int | None = first + int(np.searchsorted(starts, exc.start, side="right")) - 1
            else:  # pragma: no cover - pandas decodes in chunks; the text as a whole is fine
                line = None
            raise _LineError(
                TraceError("not UTF-8 text; is this a CSV file?", path=where, row=line)
            ) from None


# ----------------------------------------------------------------------------- line helpers


def _has_line_end(data: bytes) -> bool:
    return b"\n" in data or b"\r" in data


def _first_line_end(text: bytes, start: int, *, final: bool) -> int | None:
    r"""The offset after the first line of ``text[start:]`` and its line end; None if open.

    A line ends at ``\n``, ``\r\n`` or ``\r``; a ``\r`` at the very end of ``text`` may be
    the first half of ``\r\n``, so the line is complete only when ``final``.
    """
    newline = text.find(b"\n", start)
    carriage = text.find(b"\r", start, len(text) if newline < 0 else newline)
    if carriage >= 0:
        if carriage + 1 == len(text) and not final:
            return None
        return carriage + 2 if text[carriage + 1 : carriage + 2] == b"\n" else carriage + 1
    if newline >= 0:
        return newline + 1
    return len(text) if final else None


def _complete_end(text: bytes) -> int:
    r"""The offset after the last complete line (0 if none); a final ``\r`` may still grow."""
    last = max(text.rfind(b"\n"), text.rfind(b"\r"))
    if last == len(text) - 1 and last >= 0 and text[last] == 0x0D:
        last = max(text.rfind(b"\n", 0, last), text.rfind(b"\r", 0, last))
    return last + 1


def _content_end(text: bytes, end: int, floor: int = 0) -> int:
    """The offset after the last byte in ``[floor, end)`` not ASCII whitespace (floor: none)."""
    window = 4096  # look at the tail first: rstrip of the whole text would copy it
    position = end
    while position > floor:
        start = max(position - window, floor)
        kept = text[start:position].rstrip(_WHITESPACE)
        if kept:
            return start + len(kept)
        position = start
    return floor


def _after_line_end(text: bytes, position: int, end: int) -> int:
    """The offset after the line end at or after ``position`` (``end`` if none before it)."""
    newline = text.find(b"\n", position, end)
    carriage = text.find(b"\r", position, end if newline < 0 else newline)
    if carriage >= 0:
        return carriage + 2 if text[carriage + 1 : carriage + 2] == b"\n" else carriage + 1
    return end if newline < 0 else newline + 1


def _line_bounds(body: _Body | bytes) -> tuple[np.ndarray, np.ndarray]:
    r"""Where each line of ``body`` starts and where its content stops (before ``\r\n``...)."""
    if isinstance(body, bytes):
        body = _Body(body)
    codes = body.codes()
    if not body.has(b"\r"):
        stops = np.flatnonzero(codes == 0x0A)
        nexts = stops + 1
    else:
        carriage = codes == 0x0D
        alone = codes == 0x0A
        alone[1:] &= ~carriage[:-1]  # the \n of \r\n belongs to its \r
        stops = np.flatnonzero(carriage | alone)
        pairs = np.zeros(stops.size, dtype=bool)
        inside = stops + 1 < codes.size
        pairs[inside] = carriage[stops[inside]] & (codes[stops[inside] + 1] == 0x0A)
        nexts = stops + 1 + pairs
    if not nexts.size or nexts[-1] < codes.size:  # a last line without a line end
        stops = np.append(stops, codes.size)
        nexts = np.append(nexts, codes.size)
    starts = np.concatenate(([0], nexts[:-1])) if nexts.size else nexts
    return starts.astype(np.int64), stops.astype(np.int64)


def _may_hold_long_lines(body: _Body) -> bool:
    """Whether a line of ``body`` may pass :data:`MAX_CELL_BYTES` (False: none does).

    A line of more than 2h bytes holds a whole aligned block of h bytes, so when every block
    of h = MAX_CELL_BYTES / 2 holds a line end, no line is longer: a few searches for a
    file of any size, instead of a scan of every line end.
    """
    if len(body) <= MAX_CELL_BYTES:
        return False
    block = max(MAX_CELL_BYTES // 2, 1)
    for start in range(0, len(body) - block + 1, block):
        stop = start + block
        if body.find(b"\n", start, stop) < 0 and body.find(b"\r", start, stop) < 0:
            return True
    return False


def _count_lines(text: bytes) -> int:
    return int(_line_bounds(text)[0].size) if text else 0


def _longest_line(text: bytes) -> tuple[int, int]:
    """(index, length) of the longest line of ``text``, line ends excluded; (0, 0) if empty."""
    if len(text) <= MAX_CELL_BYTES:  # the common case needs no scan
        return 0, len(text)
    starts, stops = _line_bounds(text)
    lengths = stops - starts
    index = int(np.argmax(lengths))
    return index, int(lengths[index])


def _long_line(length: int, where: str, line: int, *, ended: bool = True) -> TraceError:
    what = f"a line of {length} bytes" if ended else f"more than {length} bytes without a line end"
    return TraceError(
        f"{what}; at most {describe_bytes(MAX_LINE_BYTES)} per line", path=where, row=line
    )


def _long_cell(length: int, where: str, line: int, column: str | None) -> TraceError:
    return TraceError(
        f"a cell of {length} bytes; at most {describe_bytes(MAX_CELL_BYTES)} per cell",
        path=where,
        row=line,
        column=column,
    )


def _structural_error(body: _Body, first: int, names: list[str], where: str) -> TraceError | None:
    """The earliest line too long, cell too long, or quote not closed on its line; or None.

    These are found before pandas reads the lines: a quote left open would make it read on
    across lines (a row would not be one line), a huge cell costs it time and memory.
    """
    quoted = body.has(b'"')
    if not quoted and not _may_hold_long_lines(body):
        return None
    starts, stops = _line_bounds(body)
    found: list[tuple[int, TraceError]] = []
    lengths = stops - starts
    for k in np.flatnonzero(lengths > MAX_CELL_BYTES).tolist():  # each 1 MiB or more: few
        if lengths[k] > MAX_LINE_BYTES:
            found.append((k, _long_line(int(lengths[k]), where, first + k)))
            break
        codes = body.codes()[int(starts[k]) : int(stops[k])]
        commas = np.concatenate(([-1], np.flatnonzero(codes == 0x2C), [codes.size]))
        widths = np.diff(commas) - 1
        wide = np.flatnonzero(widths > MAX_CELL_BYTES)
        if wide.size:
            field = int(wide[0])
            column = names[field] if field < len(names) else None
            found.append((k, _long_cell(int(widths[field]), where, first + k, column)))
            break
    if quoted:
        quotes = body.codes() == 0x22
        counts = np.concatenate(([0], np.cumsum(quotes, dtype=np.int64)))
        odd = np.flatnonzero((counts[stops] - counts[starts]) % 2)
        if odd.size:
            k = int(odd[0])
            found.append(
                (
                    k,
                    TraceError(
                        'a quote (") is not closed on its line; a row must be one line',
                        path=where,
                        row=first + k,
                    ),
                )
            )
    return min(found, key=lambda item: item[0])[1] if found else None


def _field_count_error(
    body: _Body, names: list[str], where: str, first: int, exc: Exception | None
) -> TraceError:
    """The error of a row with a field too many: pandas' line, or the first line's own count.

    pandas takes the first row's width as the expected one when it has a field too many
    (it then warns, or reports a later row against that width).
    """
    head = body.text(0, MAX_LINE_BYTES + 2)
    first_line = head[: _after_line_end(head, 0, len(head))].rstrip(b"\r\n")
    fields = len(_header_fields(first_line.decode("utf-8", errors="replace"), where))
    if fields > len(names):
        return _fields(fields, len(names), where, first)
    match = _TOO_MANY_FIELDS.search(str(exc)) if exc is not None else None
    if match is None:
        return TraceError(f"malformed CSV: {exc}", path=where)
    _, line, saw = match.groups()
    return _fields(int(saw), len(names), where, first + int(line) - 1)


def _fields(saw: int, expected: int, where: str, line: int) -> TraceError:
    return TraceError(
        f"{saw} fields, but the header names {expected} columns", path=where, row=line
    )


# ----------------------------------------------------------------------------- the header


def _header_names(line: bytes, where: str, *, empty: bool) -> list[str]:
    """The validated column names of the header line (its line end removed)."""
    try:
        first = line.decode("utf-8")
    except UnicodeDecodeError:
        raise TraceError("not UTF-8 text; is this a CSV file?", path=where, row=1) from None
    if not first.strip():
        reason = "file is empty" if empty else "the first line is blank"
        raise TraceError(f"{reason}; expected a header line such as 'time,x'", path=where)
    names = [name.strip() for name in _header_fields(first, where)]
    if len(line) > MAX_CELL_BYTES:
        for position, name in enumerate(names, start=1):
            if len(name.encode("utf-8")) > MAX_CELL_BYTES:
                raise TraceError(
                    f"column {position} of the header: a name of {len(name.encode('utf-8'))} "
                    f"bytes; at most {describe_bytes(MAX_CELL_BYTES)} per cell",
                    path=where,
                    row=1,
                )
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
    counts = Counter(names)
    duplicates = sorted(name for name, count in counts.items() if count > 1)
    if duplicates:
        listed = ", ".join(f"'{name}'" for name in duplicates[:10])
        more = f" and {len(duplicates) - 10} more" if len(duplicates) > 10 else ""
        raise TraceError(f"duplicate column names in the header: {listed}{more}", path=where, row=1)
    return names


def _header_fields(line: str, where: str) -> list[str]:
    """Split the header line into fields (quotes as in the csv module; no field size limit)."""
    if '"' not in line:
        return line.split(",")
    limit = csv.field_size_limit()
    csv.field_size_limit(max(limit, len(line) + 1))  # the default limit is 131,072 characters
    try:
        return next(csv.reader([line]))
    except csv.Error as exc:
        raise TraceError(f"malformed header: {exc}", path=where, row=1) from None
    finally:
        csv.field_size_limit(limit)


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


def _read_csv(body: _Body, names: list[str], **options: object) -> pd.DataFrame:
    """Parse rows (no header line); no NA spellings (``na_filter=False``), no blank skipping.

    ``skip_blank_lines=False`` keeps row i on line i of ``body``, so errors can name it.
    ``index_col=False`` stops pandas from silently making the first column an index when
    every row has one field more than the header (it warns instead; see
    :meth:`RowParser._numbers`).
    """
    return pd.read_csv(
        body.open(),
        engine="c",
        header=None,
        names=names,
        index_col=False,
        skipinitialspace=True,
        skip_blank_lines=False,
        na_filter=False,
        encoding="utf-8",
        **options,
    )


def _judge_cells(
    body: _Body, names: list[str], where: str, first: int
) -> tuple[FloatArray, TraceError | None]:
    """Judge every cell by the one numeric rule: the values, and the first bad cell's error.

    The leading chunks of :data:`_CHUNK_ROWS` rows that pandas reads as finite floats are kept
    as they are; from the first chunk that fails on, the text is read (in chunks: memory stays
    bounded) and each chunk scanned column by column with vectorised matching (no loop over
    rows), finding the cell on the earliest line, first column first; the values returned are
    those of the rows before it. Runs only when the fast path failed, so it normally finds
    one; should pandas have refused a cell the rule accepts, every value is returned.
    """
    parts, offset = _finite_prefix(body, names)
    options = {
        "dtype": str,
        "keep_default_na": False,
        "chunksize": _CHUNK_ROWS,
        "skiprows": range(offset),
    }
    with _read_csv(body, names, **options) as rows:
        for chunk in rows:
            values, bad = _judge_chunk(chunk, names, where, first + offset)
            if bad is not None:
                assert bad.row is not None  # _judge_chunk locates the cell it judges bad
                parts.append(values[: bad.row - first - offset])
                return np.concatenate(parts), bad
            parts.append(values)
            offset += len(chunk)
    return np.concatenate(parts), None


def _finite_prefix(body: _Body, names: list[str]) -> tuple[list[np.ndarray], int]:
    """The leading chunks that read as finite float64 values, and how many rows they hold."""
    parts, offset = [np.empty((0, len(names)))], 0
    with _read_csv(body, names, dtype=np.float64, chunksize=_CHUNK_ROWS) as chunks:
        while True:
            try:
                values = next(chunks).to_numpy(dtype=np.float64)
            except StopIteration:
                break
            except (pd.errors.ParserError, UnicodeDecodeError):
                raise  # located by RowParser._numbers
            except ValueError:  # this chunk holds a non-numeric cell
                break
            if not np.isfinite(values).all():
                break
            parts.append(values)
            offset += len(values)
    return parts, offset


def _judge_chunk(
    text: pd.DataFrame, names: list[str], where: str, first: int
) -> tuple[FloatArray, TraceError | None]:
    """The values of one chunk of rows (file line ``first`` on), and its first bad cell's error.

    Numeric cells are converted one by one (an object array): a fixed-width string array
    would take the longest cell's width for every cell.
    """
    cells = text.apply(lambda column: column.str.strip(_ASCII_SPACE))
    values = np.empty(cells.shape, dtype=np.float64)
    best: tuple[int, str] | None = None  # (row, column name) of the earliest bad cell
    for position, name in enumerate(names):
        column = cells[name]
        numeric = column.str.fullmatch(_DECIMAL).to_numpy(dtype=bool)
        values[numeric, position] = column[numeric].to_numpy(dtype=object).astype(np.float64)
        values[~numeric, position] = np.nan
        bad = np.flatnonzero(~np.isfinite(values[:, position]))
        if bad.size and (best is None or bad[0] < best[0]):
            best = (int(bad[0]), name)
    if best is None:
        return values, None
    row, name = best
    line = first + row
    if (cells.iloc[row] == "").all():
        return values, TraceError(
            "row without any value (a blank line or commas only) inside the data",
            path=where,
            row=line,
        )
    cell = str(cells[name].iloc[row])
    if cell == "":
        message = "missing value"
    elif re.fullmatch(_DECIMAL, cell) or _NON_FINITE.fullmatch(cell):
        message = f"value {_shown(cell)} is not a finite number"
    else:
        message = f"non-numeric value {_shown(cell)}"
    return values, TraceError(message, path=where, row=line, column=name)


def _shown(cell: str) -> str:
    """A cell as messages show it: its repr, cut after a few dozen characters."""
    if len(cell) <= _SHOWN_CHARACTERS:
        return repr(cell)
    return f"{cell[: _SHOWN_CHARACTERS // 2]!r}... ({len(cell)} characters)"


def _check_increasing(
    times: np.ndarray, name: str, where: str, first: int, previous: tuple[float, int] | None
) -> None:
    """Raise at the first time (file line ``first`` on) not after the one before it."""
    if previous is not None:
        times = np.concatenate(([previous[0]], times))
        first -= 1
    steps = np.flatnonzero(np.diff(times) <= 0)
    if steps.size:
        i = int(steps[0])
        later, earlier = float(times[i + 1]), float(times[i])
        earlier_line = previous[1] if previous is not None and i == 0 else first + i
        raise TraceError(
            f"timestamps must increase strictly: {later!r} follows {earlier!r} "
            f"on line {earlier_line}",
            path=where,
            row=first + i + 1,
            column=name,
        )

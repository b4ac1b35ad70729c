"""What one input, one line and one cell may take: limits, located errors, bounded work.

Compressed data is decompressed in pieces and stops at the input limit (a "zip bomb" costs
no memory); a line or a cell over its limit is an error before pandas sees it; a line that
never ends (``/dev/zero``) stops ``monitor`` at the line limit. Tests lower the limits
(module constants, or ``MTLFALSIFY_MAX_INPUT_BYTES``) to stay small, and count the bytes
decompressed instead of timing anything.
"""

from __future__ import annotations

import bz2
import gzip
import io
import lzma
import zipfile

import pytest

from mtlfalsify import csv_io, trace_source
from mtlfalsify.cli import main
from mtlfalsify.csv_io import read_trace
from mtlfalsify.errors import ConfigError, TraceError
from mtlfalsify.trace_source import Decoder

MiB = 1 << 20


def _zip(data: bytes) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("run.csv", data)
    return buffer.getvalue()


def _zstd(data: bytes) -> bytes:
    zstandard = pytest.importorskip("zstandard")
    return zstandard.ZstdCompressor().compress(data)


COMPRESSORS = {
    "gzip": gzip.compress,
    "bzip2": bz2.compress,
    "xz": lzma.compress,
    "zstd": _zstd,
    "zip": _zip,
}
# 32 MiB of rows that compress to a few kilobytes
BOMB = b"time,x\n" + b"0,0\n" * (8 * MiB)


@pytest.fixture
def spec(tmp_path):
    path = tmp_path / "s.mtl"
    path.write_text("spec s = G (x > -1)\n")
    return path


def run(argv, capsys) -> tuple[int, str]:
    code = main(argv)
    return code, capsys.readouterr().err


@pytest.mark.parametrize("kind", sorted(COMPRESSORS))
def test_a_decompression_bomb_stops_at_the_input_limit(tmp_path, spec, kind, monkeypatch, capsys):
    monkeypatch.setenv(trace_source.MAX_INPUT_VARIABLE, str(4 * MiB))
    path = tmp_path / "bomb.csv"
    path.write_bytes(COMPRESSORS[kind](BOMB))
    assert path.stat().st_size < MiB
    code, err = run(["check", str(path), str(spec)], capsys)
    assert code == 2
    assert err == (
        f"{path}: error: decompresses to more than 4 MiB, the input limit; set "
        "MTLFALSIFY_MAX_INPUT_BYTES to a larger number of bytes to read it\n"
    )


@pytest.mark.parametrize("kind", sorted(COMPRESSORS))
def test_decompression_is_incremental_and_counts_its_output(kind):
    # what the decoder yields before it stops: the limit and at most a few pieces more
    limit = 4 * MiB
    decoder = Decoder("bomb.gz", limit=limit)
    sizes: list[int] = []

    def drain() -> None:
        for piece in decoder.feed(COMPRESSORS[kind](BOMB)):
            sizes.append(len(piece))
        for piece in decoder.close():
            sizes.append(len(piece))

    with pytest.raises(TraceError, match="decompresses to more than 4 MiB"):
        drain()
    produced, largest = sum(sizes), max(sizes)
    assert produced <= limit + trace_source.PIECE_BYTES
    assert largest <= 2 * trace_source.PIECE_BYTES


@pytest.mark.parametrize("kind", sorted(COMPRESSORS))
def test_monitor_streams_a_bomb_and_stops_at_the_line_limit(
    tmp_path, spec, kind, monkeypatch, capsys
):
    # monitor has no input limit (it keeps one line at a time): an endless line stops it
    monkeypatch.setattr(csv_io, "MAX_LINE_BYTES", 2 * MiB)
    path = tmp_path / "zeros.csv"
    path.write_bytes(COMPRESSORS[kind](b"time,x\n0," + b"0" * (32 * MiB)))
    code, err = run(["monitor", str(spec), str(path)], capsys)
    assert code == 2
    assert err.startswith(f"{path}: line 2: error: more than ")
    assert err.endswith("bytes without a line end; at most 2 MiB per line\n")


def test_monitor_of_dev_zero_stops_at_the_line_limit(spec, monkeypatch, capsys):
    monkeypatch.setattr(csv_io, "MAX_LINE_BYTES", 4 * MiB)
    code, err = run(["monitor", str(spec), "/dev/zero"], capsys)
    assert code == 2
    assert err.startswith("/dev/zero: line 1: error: more than ")
    assert "without a line end; at most 4 MiB per line" in err


def test_check_of_dev_zero_stops_at_the_input_limit(spec, monkeypatch, capsys):
    monkeypatch.setenv(trace_source.MAX_INPUT_VARIABLE, str(2 * MiB))
    code, err = run(["check", "/dev/zero", str(spec)], capsys)
    assert code == 2
    assert err.startswith("/dev/zero: error: holds more than 2 MiB, the input limit")


def test_a_file_over_the_input_limit_is_refused_before_it_is_read(tmp_path, spec, monkeypatch):
    path = tmp_path / "big.csv"
    path.write_bytes(b"time,x\n" + b"0,0\n" * MiB)
    monkeypatch.setenv(trace_source.MAX_INPUT_VARIABLE, "1000")
    reads = []
    monkeypatch.setattr(trace_source, "_read_capped", lambda *a: reads.append(a) or b"")
    with pytest.raises(TraceError, match=r"is 4194311 bytes, more than 1000 bytes, the input"):
        read_trace(path)
    assert reads == []


@pytest.mark.parametrize("value", ["", "lots", "0", "-5", "1.5"])
def test_a_bad_input_limit_variable_is_a_config_error(tmp_path, spec, value, monkeypatch, capsys):
    monkeypatch.setenv(trace_source.MAX_INPUT_VARIABLE, value)
    with pytest.raises(ConfigError, match="is not a positive number of bytes"):
        trace_source.input_limit()
    path = tmp_path / "tr.csv"
    path.write_text("time,x\n0,1\n")
    code, err = run(["check", str(path), str(spec)], capsys)
    assert code == 2
    assert "MTLFALSIFY_MAX_INPUT_BYTES" in err


def test_the_input_limit_variable_raises_the_limit(monkeypatch):
    monkeypatch.setenv(trace_source.MAX_INPUT_VARIABLE, "3_000_000_000")
    assert trace_source.input_limit() == 3_000_000_000
    monkeypatch.delenv(trace_source.MAX_INPUT_VARIABLE)
    assert trace_source.input_limit() == trace_source.MAX_INPUT_BYTES == 1 << 30


# --------------------------------------------------------------------------- cells and lines


@pytest.mark.timeout(120)
@pytest.mark.parametrize("command", ["check", "monitor"])
def test_a_ten_megabyte_cell_is_a_located_error(tmp_path, spec, command, capsys):
    # the audit's case: 34 s and 5.2 GB before; now refused before pandas reads the line
    path = tmp_path / "wide.csv"
    path.write_bytes(b"time,x\n0,1\n1," + b"1" * (10 * MiB) + b"\n")
    argv = (
        [command, str(path), str(spec)] if command == "check" else [command, str(spec), str(path)]
    )
    code, err = run(argv, capsys)
    assert code == 2
    assert err == (
        f"{path}: line 3: column 'x': error: a cell of 10485760 bytes; at most 1 MiB per cell\n"
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("time,x\n0,{long}\n", "line 2: column 'x': error: a cell of 2000 bytes"),
        ("time,x\n0,1\n1,{long},\n", "line 3: column 'x': error: a cell of 2000 bytes"),
        ("time,x\n0,1,{long}\n", "line 2: error: a cell of 2000 bytes"),  # no column there
        ("time,{long}\n0,1\n", "line 1: error: column 2 of the header: a name of 2000 bytes"),
        ('time,"{long}"\n0,1\n', "line 1: error: column 2 of the header: a name of 2000 bytes"),
        ("time,x\n0,1\n1,fast\n2,{long}\n", "line 3: column 'x': error: non-numeric value 'fast'"),
        (
            "time,x\n0,1\n1," + "1," * 1600 + "1\n",
            "line 3: error: a line of 3203 bytes; at most 3000 bytes per line",
        ),
    ],
)
@pytest.mark.parametrize("command", ["check", "monitor"])
def test_cells_and_lines_over_their_limits_are_located(
    tmp_path, spec, text, message, command, monkeypatch, capsys
):
    monkeypatch.setattr(csv_io, "MAX_CELL_BYTES", 1000)
    monkeypatch.setattr(csv_io, "MAX_LINE_BYTES", 3000)
    path = tmp_path / "tr.csv"
    path.write_text(text.format(long="9" * 2000 if "header" not in message else "v" * 2000))
    argv = (
        [command, str(path), str(spec)] if command == "check" else [command, str(spec), str(path)]
    )
    code, err = run(argv, capsys)
    assert code == 2
    assert err.startswith(f"{path}: {message}"), err


@pytest.mark.timeout(60)
def test_a_long_bad_cell_is_judged_in_linear_time(tmp_path):
    # the old numeric pattern backtracked quadratically: hours for this cell
    path = tmp_path / "tr.csv"
    path.write_text("time,x\n0," + "1" * 500_000 + "x\n")
    with pytest.raises(TraceError) as info:
        read_trace(path)
    assert (info.value.row, info.value.column) == (2, "x")
    assert (
        info.value.message
        == "non-numeric value '111111111111111111111111111111'... (500001 characters)"
    )


def test_a_quoted_cell_with_commas_is_shown_cut(tmp_path):
    path = tmp_path / "tr.csv"
    path.write_text('time,x\n0,"' + "1," * 5000 + '"\n')
    with pytest.raises(TraceError) as info:
        read_trace(path)
    assert info.value.message.endswith("... (10000 characters)")
    assert len(str(info.value)) < 200


def test_a_held_blank_line_before_an_endless_line_is_the_error(monkeypatch):
    # a piece ends on a blank line, the next brings a line over the limit: the blank line is
    # the earlier error (csv_io passed the bytes, not a _Body, and raised AttributeError)
    monkeypatch.setattr(csv_io, "MAX_CELL_BYTES", 50)
    monkeypatch.setattr(csv_io, "MAX_LINE_BYTES", 100)
    parser = csv_io.RowParser("tr.csv")
    parser.feed(b"time,x\n0,1\n")
    parser.feed(b"1,2\n\n")
    with pytest.raises(TraceError, match=r"^tr\.csv: line 4: error: row without any value"):
        parser.feed(b"2," + b"3" * 200)

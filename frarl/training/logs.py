"""Run logs that survive a resume: the SB3 logger CSV and our own per-step CSV tables.

SB3's ``CSVOutputFormat`` opens ``progress.csv`` with mode ``"w+"``, so a resumed run would
erase its history. :class:`ResumableCSVOutputFormat` instead keeps the rows up to the
checkpoint step (rows written after the checkpoint belong to the killed, lost segment and are
dropped, so the log never shows a step twice) and appends after them. :func:`truncate_csv` does
the same for ``curves.csv`` and ``falsification_log.csv``, which :func:`append_row` extends.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from stable_baselines3.common.logger import CSVOutputFormat, KVWriter, Logger, make_output_format

from frarl.training.run_folder import RunFolder
from mtlfalsify.errors import ConfigError

#: The column of progress.csv holding the step count of each row.
STEP_KEY = "time/total_timesteps"


def truncate_csv(path: Path, step_column: str, last_step: int) -> None:
    """Keep the header and the complete rows of ``path`` whose ``step_column`` is <= ``last_step``.

    A row cut short by a kill mid-write (wrong column count or an unparsable step) is dropped.
    """
    if not path.is_file():
        return
    with path.open(newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    if not rows:
        return
    header, body = rows[0], rows[1:]
    col = header.index(step_column) if step_column in header else None

    def keep(row: list[str]) -> bool:
        if len(row) != len(header):
            return False
        if col is None:
            return True
        try:
            return float(row[col]) <= last_step
        except ValueError:
            return False

    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows([header, *filter(keep, body)])
    path.write_text(buffer.getvalue(), encoding="utf-8")


def append_row(path: Path, row: Mapping[str, Any]) -> None:
    """Append ``row`` to a CSV file, writing the header first if the file is new."""
    new = not path.is_file() or path.stat().st_size == 0
    with path.open("a", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(row), lineterminator="\n")
        if new:
            writer.writeheader()
        writer.writerow(row)


class ResumableCSVOutputFormat(CSVOutputFormat):
    """SB3's CSV writer continuing an existing file instead of truncating it.

    Args:
        filename: The CSV file; created if missing.
        last_step: Rows with a larger ``time/total_timesteps`` are dropped first (the part of a
            killed run after its last checkpoint).
    """

    def __init__(self, filename: str, last_step: int) -> None:
        path = Path(filename)
        truncate_csv(path, STEP_KEY, last_step)
        path.touch()
        self.file = path.open("r+", encoding="utf-8")  # SB3 rewrites the header in place
        first = self.file.readline().rstrip("\n")
        self.keys = first.split(",") if first else []
        self.file.seek(0, io.SEEK_END)
        self.separator = ","
        self.quotechar = '"'


def require_tensorboard() -> None:
    """Raise a ConfigError unless the optional ``tensorboard`` package is importable."""
    try:
        import tensorboard as _  # noqa: F401 -- only checks availability
    except ImportError:
        raise ConfigError(
            "tensorboard: true needs the 'tensorboard' package (pip install tensorboard)"
        ) from None


def make_logger(run: RunFolder, *, resume_step: int | None, tensorboard: bool) -> Logger:
    """The SB3 logger of a run: progress.csv always, TensorBoard files if asked.

    Args:
        run: The run folder.
        resume_step: The checkpoint step a resumed run continues from, or None for a new run.
        tensorboard: Also write TensorBoard event files under ``run/tensorboard``.
    """
    if tensorboard:
        require_tensorboard()
    formats: list[KVWriter] = [ResumableCSVOutputFormat(str(run.progress_csv), resume_step or 0)]
    if tensorboard:
        formats.append(make_output_format("tensorboard", str(run.root / "tensorboard")))
    return Logger(folder=str(run.root), output_formats=formats)

"""How a benchmark hands back its results: one JSON file, written atomically, and its rerun line."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mtlfalsify.atomic import atomic_write_text


def write_results(path: Path, payload: dict[str, Any], rerun: str) -> None:
    """Write ``payload`` to ``path`` as JSON, atomically, and print where and how to rerun.

    The folders are made; NaN and infinity are refused, as in every JSON file of the project.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(payload, indent=2, allow_nan=False) + "\n"
    atomic_write_text(path, text, overwrite=True)
    print(f"wrote {path}")
    print(f"rerun: {rerun}")

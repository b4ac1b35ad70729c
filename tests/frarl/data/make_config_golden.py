"""Write tests/frarl/data/config_golden.json: every committed config, loaded and dumped.

Run from the repository root (``.venv/bin/python tests/frarl/data/make_config_golden.py``);
the JSON is committed and read by tests/frarl/training/test_config_golden.py. It was written
before the config schema split (the car-following sections moved to
:mod:`frarl.car_following.training.config`), so the test holds the split to the surface the
files had: each file's :func:`~frarl.training.config.config_to_dict` of
:func:`~frarl.training.config.load_config`, with the repository's absolute path written as
``<repo>`` (the resolved spec paths).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from frarl.training.config import config_to_dict, load_config
from mtlfalsify.atomic import atomic_write_text

ROOT = Path(__file__).resolve().parents[3]
OUT = Path(__file__).parent / "config_golden.json"
#: Where the committed configs lie: shipped ones, the examples' and every run folder's.
PATTERNS = ("configs/*.yaml", "frarl/examples/*.yaml", "results/**/config.yaml")


def config_files(root: Path = ROOT) -> list[str]:
    """The config files under ``root`` (repository-relative, sorted)."""
    found = {p.relative_to(root).as_posix() for pattern in PATTERNS for p in root.glob(pattern)}
    return sorted(found)


def normalised(value: Any, root: Path = ROOT) -> Any:
    """``value`` with ``root``'s absolute path in every string replaced by ``<repo>``."""
    if isinstance(value, dict):
        return {k: normalised(v, root) for k, v in value.items()}
    if isinstance(value, list):
        return [normalised(v, root) for v in value]
    if isinstance(value, str):
        return value.replace(str(root), "<repo>")
    return value


def dump(relative: str, root: Path = ROOT) -> dict[str, Any]:
    """The normalised resolved dump of the config at ``relative``."""
    result: dict[str, Any] = normalised(config_to_dict(load_config(root / relative)), root)
    return result


def main() -> None:
    """Write :data:`OUT` atomically and print what it holds."""
    rows = [f"{json.dumps(f)}: {json.dumps(dump(f), sort_keys=True)}" for f in config_files()]
    atomic_write_text(OUT, "{\n" + ",\n".join(rows) + "\n}\n", overwrite=True)  # a line each
    print(f"wrote {OUT} ({len(rows)} configs)")


if __name__ == "__main__":
    main()

"""Locations of the files shipped beside the packages (specs, example traces).

The project installs from its source tree (``pip install -e .``, as ``make`` does), so the
shipped ``specs/`` and ``examples/`` folders at the repository root are found relative to this
package.
"""

from __future__ import annotations

from pathlib import Path

REPOSITORY_ROOT = Path(__file__).resolve().parent.parent
SPECS_DIR = REPOSITORY_ROOT / "specs"
EXAMPLES_DIR = REPOSITORY_ROOT / "examples"


def shipped_spec(relative: str) -> Path:
    """Return the path of a shipped spec, e.g. ``shipped_spec("frarl/ba.mtl")``."""
    path = SPECS_DIR / relative
    if not path.is_file():
        raise FileNotFoundError(f"no shipped spec {relative!r} under {SPECS_DIR}")
    return path

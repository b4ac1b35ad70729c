"""Make ``tests.semantics.strategies`` importable under ``--import-mode=importlib``.

importlib mode does not put test directories on ``sys.path``; the repository root is added so
that the shared hypothesis strategies import as a (namespace) package module.
"""

from __future__ import annotations

import sys
from pathlib import Path

_ROOT = str(Path(__file__).resolve().parents[2])
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path, monkeypatch):
    """Never read or write the user's ~/.cache/frarl from tests."""
    monkeypatch.setenv("FRARL_CACHE", str(tmp_path / "frarl-cache"))

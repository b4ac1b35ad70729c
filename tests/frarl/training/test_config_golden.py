"""Every committed config loads and dumps as it did when tests/frarl/data/config_golden.json was
written (tests/frarl/data/make_config_golden.py): the YAML surface of the config schema.

The fixture covers the shipped configs, the examples' and every committed run folder's
``config.yaml``; a shipped or example config added since must be added to it (rerun the
script), so no config escapes the check.
"""

from __future__ import annotations

import json

import pytest

from tests.frarl.data.make_config_golden import OUT, config_files, dump

GOLDEN: dict[str, dict] = json.loads(OUT.read_text())


def test_the_fixture_holds_every_shipped_and_example_config():
    curated = [f for f in config_files() if not f.startswith("results/")]
    assert set(curated) <= set(GOLDEN), "rerun tests/frarl/data/make_config_golden.py"
    assert sum(f.startswith("results/") for f in GOLDEN) >= 162  # the run folders' configs


@pytest.mark.parametrize("relative", sorted(GOLDEN))
def test_a_committed_config_loads_and_dumps_as_before(relative):
    assert dump(relative) == GOLDEN[relative]

"""studies/families.py: held-out scenario families derived from a domain's space, end to end.

The families keep the space's box and sampling times and reshape only the signals; the
stage attacks a measured cell of the domain study (a tiny quadrotor one here) with each
family and both falsifiers, writes ``families.json`` and ``families.md``, skips a cell
already attacked, and refuses a cell attacked with other settings (exit 2).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from frarl.examples import quadrotor
from studies import domains, families
from tests.frarl.test_domain_study import TINY

TINY_QUADROTOR = dataclasses.replace(domains.builtin_domains()["quadrotor"], **TINY)
DOMAIN = "tests.frarl.test_families:TINY_QUADROTOR"


@pytest.mark.parametrize("family", sorted(families.FAMILIES))
def test_a_family_keeps_the_box_and_times_and_reshapes_the_signals(family):
    space = quadrotor.search_space()
    reshaped = families.family_space(space, family)
    assert reshaped.initial == space.initial
    np.testing.assert_array_equal(reshaped.times, space.times)
    expected = {
        "pchip-2x": (16, "pchip", 16),
        "linear": (8, "linear", 8),
        "steps-2x": (16, "constant", 16),
        "steps-free": (8, "constant", 8 + 7),  # the 7 switch times are searched too
    }[family]
    for name, signal in reshaped.inputs.items():
        assert signal.bounds == space.inputs[name].bounds
        assert (signal.control_points, signal.interpolation, signal.n_params) == expected
    if family == "steps-free":
        assert reshaped.inputs["wind"].min_dwell == pytest.approx(5.0 / 32)


def test_the_stage_attacks_a_measured_cell_once_and_tabulates(tmp_path, capsys):
    run = ["run", "--domain", DOMAIN, "--methods", "ppo", "--seeds", "0", "--steps", "256",
           "--test", "4", "--falsify-runs", "1", "--falsify-budget", "6", "--curve-every",
           "128", "--curve-n", "2", "--out", str(tmp_path)]  # fmt: skip
    assert domains.main(run) == 0
    attack = ["--domain", DOMAIN, "--methods", "ppo", "rarl", "--seeds", "0", "--budget", "8",
              "--out", str(tmp_path)]  # fmt: skip
    capsys.readouterr()
    assert families.main(attack) == 0
    out = capsys.readouterr()
    assert "rarl/seed_0: not measured yet, skipped" in out.err
    path = tmp_path / "quadrotor" / "ppo" / "seed_0" / "families.json"
    record = json.loads(path.read_text())
    assert record["settings"] == {"budget": 8, "falsifiers": ["cma", "cross-entropy"]}
    broken = 0
    for family in families.FAMILIES:
        entry = record[family]
        members = entry["by_falsifier"]
        assert set(members) == set(families.FALSIFIERS)
        assert all(1 <= m["simulations"] <= 8 for m in members.values())
        assert all(m["falsified"] == (m["robustness"] < 0) for m in members.values())
        assert entry["broken"] == any(m["falsified"] for m in members.values())
        assert entry["min_robustness"] == min(m["robustness"] for m in members.values())
        broken += entry["broken"]
    table = (tmp_path / "quadrotor" / "families.md").read_text()
    assert table in out.out  # printed as written
    row = next(line for line in table.splitlines() if line.startswith("| ppo |"))
    assert row.count("/1 (") == len(families.FAMILIES)
    assert row.endswith(f"| {int(broken > 0)}/1 |")
    stamp = path.stat().st_mtime_ns
    assert families.main(attack) == 0  # attacked before: read back, not rerun
    assert "attacking" not in capsys.readouterr().err
    assert path.stat().st_mtime_ns == stamp
    attack[attack.index("--budget") + 1] = "9"
    assert families.main(attack) == 2
    assert "written with" in capsys.readouterr().err


def test_nothing_measured_is_an_error_with_exit_2(tmp_path, capsys):
    assert families.main(["--domain", DOMAIN, "--out", str(tmp_path)]) == 2
    assert "no measured cell" in capsys.readouterr().err

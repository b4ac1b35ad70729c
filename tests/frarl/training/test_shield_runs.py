"""``frarl falsify --shield`` and ``frarl evaluate --shield``: the shield baseline on a run.

The policy is a planted reckless one (full throttle whatever it sees), so the plain policy is
falsified at once and collides, while behind the safety shield of :mod:`frarl.car_following.shield`
it is neither; the shielded results are saved apart from the policy's own.
"""

from __future__ import annotations

import json

import pytest
import torch

from frarl.car_following.evaluation import evaluate
from frarl.car_following.shield import shielded
from frarl.car_following.training.data import scenario_set
from frarl.car_following.training.envs import world_params
from frarl.cli import main
from frarl.training.post import evaluate_run, load_run_policy
from frarl.training.world import world_of

from .planted import trained_run

#: The keys of a plain car-following summary.json (before the shield existed).
PLAIN_KEYS = {
    "schema_version",
    "policy_steps",
    "method",
    "budget",
    "spec",
    "space",
    "standstill",
    "n_runs",
    "n_falsified",
    "min_robustness",
    "simulations",
    "wall_time_s",
    "runs",
}


@pytest.fixture(scope="module")
def reckless(tmp_path_factory):
    """A tiny run whose saved policy is full throttle (action +1) in every state."""
    run = trained_run(tmp_path_factory.mktemp("shield") / "run")
    _, model = load_run_policy(run)
    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.fill_(1.0)
    model.save(run / "model.zip")
    return run


def falsify(run, *extra):
    return main(["falsify", str(run), "--runs", "1", "--budget", "60", "--json", *extra])


def test_the_shield_stops_what_falsifies_the_plain_policy(reckless, capsys):
    assert falsify(reckless) == 1
    plain = json.loads((reckless / "falsification" / "summary.json").read_text())
    assert plain["n_falsified"] == 1
    assert set(plain) == PLAIN_KEYS
    capsys.readouterr()
    assert falsify(reckless, "--shield") == 0
    printed = json.loads(capsys.readouterr().out)
    summary = json.loads((reckless / "falsification_shield" / "summary.json").read_text())
    assert summary == printed
    assert summary["shield"] is True
    assert set(summary) == PLAIN_KEYS | {"shield"}
    assert summary["n_falsified"] == 0
    assert summary["min_robustness"] >= 0
    assert summary["simulations"] == 60  # an unbroken policy spends the whole budget
    # the plain results are untouched by the shielded run
    again = json.loads((reckless / "falsification" / "summary.json").read_text())
    assert again == plain


def test_a_shielded_falsification_in_the_other_world_records_it(reckless, tmp_path):
    out = tmp_path / "hold"
    assert falsify(reckless, "--shield", "--standstill", "hold", "--out", str(out)) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["standstill"] == "hold"
    assert summary["shield"] is True


@pytest.mark.parametrize(
    ("argv", "name"),
    [
        ([], "test_shield"),
        (["--standstill", "reverse"], "test_shield"),  # the run's own world
        (["--standstill", "hold"], "test_hold_shield"),
    ],
)
def test_evaluate_shield_saves_under_its_own_name(reckless, capsys, argv, name):
    assert main(["evaluate", str(reckless), "--shield", "--json", *argv]) == 0
    printed = json.loads(capsys.readouterr().out)
    saved = json.loads((reckless / "evaluation" / f"{name}.json").read_text())
    assert saved == printed
    assert saved["shield"] is True
    assert saved["collision_rate"] == 0.0


def test_evaluate_shield_is_the_shielded_policy_and_the_default_is_unchanged(reckless):
    cfg, model = load_run_policy(reckless, standstill="hold")
    data = scenario_set(cfg.env, "test")
    params = world_params(cfg.env)
    by_hand = evaluate(shielded(model, params=params), data, system=cfg.system, name="test")
    got = evaluate_run(reckless, "test", n=None, standstill="hold", shield=True)
    expected = by_hand.to_dict()
    assert {k: got[k] for k in expected} == expected
    plain = evaluate_run(reckless, "test", standstill="hold")
    assert "shield" not in plain
    assert plain["collision_rate"] > 0
    assert plain == json.loads((reckless / "evaluation" / "test_hold.json").read_text())
    assert world_of(cfg).policy(cfg, model) is model

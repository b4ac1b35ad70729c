"""``env.standstill`` (issue 12): one world model for training, evaluation and falsification.

A config's ``env.standstill: hold`` must reach every place the car-following world is built
(the training VecEnv, its closed loop for FRARL's rounds, the learning curves, ``frarl
evaluate`` and ``frarl falsify``), and ``--standstill`` tests a run's policy in the other
world without touching the run's own results.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from frarl.car_following.envs.dynamics import DEFAULT_PARAMS
from frarl.car_following.training.data import fixed_subset, scenario_set
from frarl.car_following.training.envs import (
    base_env,
    closed_loop_system,
    make_vec_env,
    world_params,
)
from frarl.cli import main
from frarl.training.config import load_config
from mtlfalsify.errors import ConfigError


def full_brake(obs):
    """Every pair brakes at a_max whatever it sees (at v = 0 a point mass then reverses)."""
    return -np.ones((len(obs), 1), dtype=np.float32)


def test_a_bad_standstill_is_a_located_config_error(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("method: ppo\nenv:\n  standstill: park\n")
    with pytest.raises(ConfigError, match=r"c.yaml:3: env.standstill"):
        load_config(path)


def test_the_default_is_the_papers_point_mass(tiny):
    assert world_params(tiny("ppo").env) is DEFAULT_PARAMS
    assert DEFAULT_PARAMS.standstill == "reverse"


def test_the_training_env_and_closed_loop_use_the_configured_world(tiny):
    cfg = tiny("frarl", env={"standstill": "hold"})
    data = scenario_set(cfg.env, "train")
    env = make_vec_env(cfg, data, seed=0)
    assert base_env(env).params.standstill == "hold"
    # FRARL's rounds falsify the env's own closed loop: the same world as training
    assert base_env(env).closed_loop_system(full_brake).params.standstill == "hold"


@pytest.mark.parametrize("standstill", ["reverse", "hold"])
def test_full_braking_reverses_only_in_the_point_mass_world(tiny, standstill):
    cfg = tiny("ppo", env={"standstill": standstill})
    system = closed_loop_system(full_brake, cfg.system, world_params(cfg.env))
    data = fixed_subset(scenario_set(cfg.env, "test"), 5, 0)
    x0 = {"gap_offset": np.full(5, 5.0), "v_lead0": data.v_lead0}
    times = np.arange(DEFAULT_PARAMS.max_steps + 1) * DEFAULT_PARAMS.dt
    inputs = {"a_lead": np.zeros((5, times.size))}
    v_ego = np.asarray(system.simulate(x0, inputs, times)["v_ego"])
    assert np.all(v_ego[:, 0] > 0)
    if standstill == "hold":
        assert v_ego.min() == 0.0  # stopped and held
    else:
        assert v_ego.min() < 0.0  # braking on at v = 0 drives backwards


def test_evaluate_and_falsify_in_the_other_world(config_file, tmp_path, capsys):
    cfg = config_file("ppo", total_steps=512, env={"standstill": "hold"})
    run = tmp_path / "run"
    assert main(["train", str(cfg), "--out", str(run), "--no-progress"]) == 0
    own = json.loads((run / "evaluation" / "test.json").read_text())
    assert own["standstill"] == "hold"
    capsys.readouterr()

    assert main(["evaluate", str(run), "--standstill", "reverse", "--json"]) == 0
    other = json.loads(capsys.readouterr().out)
    assert other["standstill"] == "reverse"
    # the run's own evaluation stays; the other world's goes beside it
    assert json.loads((run / "evaluation" / "test.json").read_text()) == own
    assert json.loads((run / "evaluation" / "test_reverse.json").read_text()) == other
    # holding brakes can only remove failures: up to its first braked stop a trajectory is the
    # same in both worlds, and there the point mass fails (reverse) at once
    assert own["reverse_rate"] == 0.0
    failures = {
        k: m["collision_rate"] + m["reverse_rate"] for k, m in (("hold", own), ("rev", other))
    }
    assert failures["rev"] >= failures["hold"]

    out = tmp_path / "f"
    code = main(["falsify", str(run), "--runs", "1", "--budget", "50", "--out", str(out)])
    assert code in (0, 1)
    assert json.loads((out / "summary.json").read_text())["standstill"] == "hold"
    out2 = tmp_path / "f2"
    args = ["falsify", str(run), "--runs", "1", "--budget", "50", "--standstill", "reverse"]
    assert main([*args, "--out", str(out2)]) in (0, 1)
    assert json.loads((out2 / "summary.json").read_text())["standstill"] == "reverse"
    capsys.readouterr()
    assert main(["evaluate", str(run), "--standstill", "stop"]) == 2
    assert "--standstill" in capsys.readouterr().err

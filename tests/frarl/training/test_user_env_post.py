"""`frarl evaluate` and `frarl falsify` on a user-env run (`env: {id: ...}`), from the CLI."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import yaml

from frarl.cli import main
from frarl.examples import pendulum
from frarl.policy import deterministic_policy
from frarl.scenario_env import scenario_row
from frarl.training.post import load_run_policy
from mtlfalsify.cli import main as mtlfalsify_main
from mtlfalsify.falsify.space import SearchSpace

SPACE = {
    "initial": {"theta0": [-0.1, 0.1]},
    "inputs": {"gust": {"bounds": [-4.5, 4.5], "control_points": 6}},
    "horizon": 5.0,
    "dt": 0.05,
}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A 512-step PPO run on the pendulum, trained by `frarl train` from a YAML config."""
    root = tmp_path_factory.mktemp("user_env_run")
    config = {
        "method": "ppo",
        "total_steps": 512,
        "seed": 0,
        "ppo": {"n_steps": 128, "batch_size": 64, "n_epochs": 1},
        "env": {"id": "frarl/Pendulum-v0", "kwargs": {"max_torque": 6.0}, "n_envs": 2},
        "falsification": {"spec": str(pendulum.SPEC_PATH), "spec_name": "upright", "space": SPACE},
        "evaluation": {"every_steps": 0, "n_scenarios": 8, "seed": 3},
        "checkpoint": {"every_steps": 0},
    }
    path = root / "pendulum.yaml"
    path.write_text(yaml.safe_dump(config), encoding="utf-8")
    assert main(["train", str(path), "--out", str(root / "run"), "--no-progress"]) == 0
    return root / "run"


def test_evaluate_json_is_seeded_and_its_return_matches_a_hand_rollout(run, capsys):
    assert main(["evaluate", str(run), "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["n_episodes"] == 8
    assert metrics["steps"] == 512
    assert metrics["min_robustness"] <= min(
        metrics["median_robustness"], metrics["mean_robustness"]
    )
    assert (metrics["violation_rate"] > 0) == (metrics["min_robustness"] < 0)
    assert main(["evaluate", str(run), "--json"]) == 0  # the same fixed set every time
    assert json.loads(capsys.readouterr().out) == metrics
    assert main(["evaluate", str(run), "--json", "--n", "1"]) == 0
    one = json.loads(capsys.readouterr().out)
    # oracle: the first scenario of the seeded draw, rolled out by hand with the env's rewards
    cfg, model = load_run_policy(run)
    space = SearchSpace.from_dict(SPACE)
    x0, inputs = space.decode(np.random.default_rng(3).random((1, space.dim)))
    env = gym.make("frarl/Pendulum-v0", max_torque=6.0)
    obs, _ = env.reset(seed=cfg.seed, options={"scenario": scenario_row({**x0, **inputs}, 0)})
    act, total = deterministic_policy(model), 0.0
    for _ in range(space.times.size - 1):
        obs, reward, terminated, truncated, _ = env.step(act(obs[None])[0])
        total += reward
        if terminated or truncated:
            break
    assert one["mean_return"] == pytest.approx(total, rel=1e-12)


def test_falsify_writes_a_counterexample_mtlfalsify_check_confirms(run, capsys, tmp_path):
    out = tmp_path / "falsification"
    code = main(["falsify", str(run), "--runs", "1", "--budget", "30", "--out", str(out), "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert code == 1
    assert summary["n_falsified"] == 1
    assert summary["spec"] == "upright"
    assert summary["simulations"] <= 30
    trace, spec = out / "run_0" / "trace.csv", out / "run_0" / "spec.mtl"
    assert mtlfalsify_main(["check", str(trace), str(spec)]) == 1
    capsys.readouterr()
    # the same output folder rules as a car-following run: no overwrite without --force
    assert main(["falsify", str(run), "--runs", "1", "--budget", "30", "--out", str(out)]) == 2


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["evaluate", "RUN", "--scenarios", "random"], "one evaluation set"),
        (
            ["falsify", "RUN", "--space", "rich", "--runs", "1"],
            "--space: a run on env.id frarl/Pendulum-v0 does not take it (an option of "
            "car-following runs (system: ba|acc))",
        ),
        (["evaluate", "RUN", "--shield"], "--shield: a run on env.id frarl/Pendulum-v0"),
        (["falsify", "RUN", "--shield", "--runs", "1"], "--shield: a run on env.id"),
        (["evaluate", "RUN", "--standstill", "hold"], "--standstill: a run on env.id"),
    ],
)
def test_car_following_only_options_are_clear_errors(run, capsys, argv, message):
    assert main([str(run) if a == "RUN" else a for a in argv]) == 2
    assert message in capsys.readouterr().err


def test_a_user_env_run_without_a_search_space_cannot_be_tested():
    from frarl.training.config import config_from_dict
    from frarl.training.run_policy import evaluate_user_policy
    from frarl.training.world import World
    from mtlfalsify.errors import ConfigError

    cfg = config_from_dict(
        {
            "method": "ppo",
            "env": {"id": "frarl/Pendulum-v0"},
            "falsification": {"spec": str(pendulum.SPEC_PATH)},
        }
    )
    with pytest.raises(ConfigError, match=r"falsification\.space: is needed to evaluate"):
        evaluate_user_policy(cfg, model=None)
    with pytest.raises(ConfigError, match=r"falsification\.space: is needed to falsify"):
        World().falsification_problem(cfg, model=None)

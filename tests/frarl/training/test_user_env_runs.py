"""Issue 11: a user-env run (`env: {id: ...}`) gets what a car-following run gets.

Learning curves, checkpoints and an exact resume through the trainer's machinery, the saved
evaluation, `frarl report`, and file paths read from the config's folder.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import yaml

from frarl.cli import main
from frarl.examples import pendulum
from frarl.reporting import load_run, write_report
from frarl.training import checkpoint as ckpt
from frarl.training.config import config_from_dict, load_config, save_config
from frarl.training.run_folder import RunBusyError, RunFolder, RunLock, write_json
from frarl.training.trainer import resume, train
from frarl.training.world import World

SPACE = {
    "initial": {"theta0": [-0.1, 0.1]},
    "inputs": {"gust": {"bounds": [-4.5, 4.5], "control_points": 6}},
    "horizon": 5.0,
    "dt": 0.05,
}


def _config(method: str) -> dict:
    """1536 steps in iterations of 256; curves and checkpoints every 512; rounds from 512."""
    return {
        "method": method,
        "total_steps": 1536,
        "warmup_steps": 300,
        "ppo": {"n_steps": 128, "batch_size": 64, "n_epochs": 1},
        "env": {"id": "frarl/Pendulum-v0", "n_envs": 2},
        "falsification": {
            "spec": "specs/pendulum.mtl",  # relative: read from the config's folder
            "spec_name": "upright",
            "space": SPACE,
            "every_iterations": 2,
            "n_scenarios": 3,
            "budget": 40,
            "max_runs": 1,
        },
        "rarl": {"protagonist_iterations": 2},
        "evaluation": {"every_steps": 512, "n_scenarios": 8},
        "checkpoint": {"every_steps": 512, "keep": 2},
    }


def _write_config(folder, method: str):
    (folder / "specs").mkdir(parents=True, exist_ok=True)
    shutil.copy(pendulum.SPEC_PATH, folder / "specs" / "pendulum.mtl")
    path = folder / f"{method}.yaml"
    path.write_text(yaml.safe_dump(_config(method)), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def frarl_run(tmp_path_factory):
    """A FRARL run on the pendulum trained by `frarl train` from another working directory."""
    root = tmp_path_factory.mktemp("user_env_runs")
    config = _write_config(root / "configs", "frarl")
    elsewhere = root / "elsewhere"
    elsewhere.mkdir()
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(elsewhere)
        assert main(["train", str(config), "--out", str(root / "run"), "--no-progress"]) == 0
    return config, root / "run"


@pytest.mark.parametrize("method", ["frarl", "rarl"])
def test_stopped_and_resumed_equals_the_uninterrupted_run_bit_for_bit(tmp_path, frarl_run, method):
    config = frarl_run[0] if method == "frarl" else _write_config(tmp_path, method)
    cfg = load_config(config)
    whole = frarl_run[1] if method == "frarl" else train(cfg, tmp_path / "whole", progress=False)
    stopped = train(cfg, tmp_path / "stopped", progress=False, stop_at=1100)  # mid-rollout
    run = RunFolder(stopped)
    assert run.read_status()["state"] == "running"
    assert [p.name for p in ckpt.list_checkpoints(run)] == ["step_000000512", "step_000001024"]
    with RunLock(stopped), pytest.raises(RunBusyError):  # the run lock of car-following runs
        resume(stopped, progress=False)
    resume(stopped, progress=False)
    assert run.read_status()["state"] == "finished"
    a = World().load_policy(whole / "model.zip", cfg).policy.state_dict()
    b = World().load_policy(stopped / "model.zip", cfg).policy.state_dict()
    for name in a:
        np.testing.assert_array_equal(a[name].numpy(), b[name].numpy(), err_msg=name)
    curves = (whole / "curves.csv").read_text()
    assert curves == (stopped / "curves.csv").read_text()
    assert [int(line.split(",")[0]) for line in curves.splitlines()[1:]] == [0, 512, 1024, 1536]
    if method == "frarl":
        log, again = (
            [line.split(",")[:8] for line in (folder / "falsification_log.csv").read_text().split()]
            for folder in (whole, stopped)
        )
        assert log == again  # all but the wall time
        assert [row[0] for row in log[1:]] == ["512", "1024"]
        assert (stopped / "falsified_pool.npz").is_file()


def test_the_run_records_the_spec_read_from_the_config_folder(frarl_run, tmp_path, capsys):
    config, run = frarl_run
    recorded = yaml.safe_load((run / "config.yaml").read_text())["falsification"]["spec"]
    assert recorded == str(config.parent / "specs" / "pendulum.mtl")
    bad = yaml.safe_load(config.read_text())
    bad["falsification"]["spec"] = "specs/missing.mtl"
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(bad, sort_keys=False))
    assert main(["train", str(path), "--out", str(tmp_path / "never"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "falsification.spec 'specs/missing.mtl' is not a file" in err
    assert str(tmp_path / "specs" / "missing.mtl") in err
    assert not (tmp_path / "never").exists()


def test_evaluate_saves_the_full_set_json_and_report_reads_the_run(frarl_run, tmp_path, capsys):
    _, run = frarl_run
    saved = json.loads((run / "evaluation" / "test.json").read_text())  # frarl train's final
    assert saved["steps"] == 1536
    assert saved["n_episodes"] == 8
    assert main(["evaluate", str(run), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == saved
    assert main(["evaluate", str(run), "--json", "--n", "2"]) == 0  # a subset is not saved
    assert json.loads(capsys.readouterr().out)["n_episodes"] == 2
    assert json.loads((run / "evaluation" / "test.json").read_text()) == saved
    falsified = ["falsify", str(run), "--runs", "1", "--budget", "30", "--json"]
    assert main(falsified) in (0, 1)
    capsys.readouterr()

    summary = load_run(run)
    assert (summary.system, summary.method) == ("frarl/Pendulum-v0", "frarl")
    car = _car_following_run(tmp_path / "ba_ppo")
    report = write_report([run, car], tmp_path / "report")
    text = report.read_text()
    assert "| PPO | 10% | 20% |" in text  # the car-following run keeps its Table II
    assert (tmp_path / "report" / "curves_ba_random.png").is_file()
    assert "frarl/Pendulum-v0" in text
    rate = f"{100 * saved['violation_rate']:.3g}%"
    row = next(line for line in text.splitlines() if line.startswith("| frarl/Pendulum-v0 |"))
    assert rate in row
    assert f"{saved['mean_return']:.4g}" in row
    assert "1/1" in text or "0/1" in text  # the falsification table
    assert (tmp_path / "report" / "curves_frarl_Pendulum_v0_test.png").is_file()


def _car_following_run(root):
    """A BA run folder with its evaluation and curves written by hand (no training)."""
    run = RunFolder(root)
    root.mkdir()
    save_config(config_from_dict({"method": "ppo", "system": "ba"}), run.config)
    metrics = {"n_episodes": 10, "reverse_rate": 0.1, "collision_rate": 0.2, "mean_reward": 1.0}
    for scenarios in ("test", "random"):
        write_json(run.evaluation(scenarios), metrics)
    rows = ["step,scenarios,mean_reward"] + [
        f"{s},{n},1.0" for s in (0, 9) for n in ("test", "random")
    ]
    run.curves_csv.write_text("\n".join(rows) + "\n")
    return root


def test_an_env_without_the_resume_hooks_resumes_with_new_episodes(tmp_path, capsys):
    cfg = config_from_dict(
        {
            "method": "ppo",
            "total_steps": 768,
            "ppo": {"n_steps": 128, "batch_size": 64, "n_epochs": 1},
            "env": {"id": "Pendulum-v1", "n_envs": 2},  # gymnasium's: no episode_state()
            "evaluation": {"every_steps": 0},
            "checkpoint": {"every_steps": 256},
        }
    )
    out = train(cfg, tmp_path / "run", progress=False, stop_at=600)
    with np.load(ckpt.latest_checkpoint(RunFolder(out)) / "episodes.npz") as saved:
        assert saved.files == []  # nothing to continue the episodes from
    resume(out, progress=False)
    assert "the resumed run starts new episodes" in capsys.readouterr().err
    assert RunFolder(out).read_status()["state"] == "finished"
    assert World().load_policy(out / "model.zip", cfg).num_timesteps == 768


@pytest.mark.parametrize("method", ["ppo", "rarl"])
def test_a_space_the_env_does_not_read_is_refused_before_training(tmp_path, capsys, method):
    # frarl runs get check_scenario_env through FrarlCallback; PPO and RARL runs get it
    # when the run is built: a typo'd input name was read by no one (PPO) or surfaced from
    # inside the env (RARL), thousands of steps in
    cfg = _config(method)
    cfg["falsification"]["space"] = {**SPACE, "inputs": {"gusts": SPACE["inputs"]["gust"]}}
    (tmp_path / "specs").mkdir()
    shutil.copy(pendulum.SPEC_PATH, tmp_path / "specs" / "pendulum.mtl")
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(cfg), encoding="utf-8")
    code = main(["train", str(path), "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "gusts" in err
    assert "Traceback" not in err
    assert not (tmp_path / "run").exists()  # a failed setup leaves no run behind

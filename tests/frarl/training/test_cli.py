"""The frarl command line: exit codes, outputs, refusal to overwrite, resume after a real kill."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from frarl.cli import main
from frarl.training.run_folder import RunFolder
from mtlfalsify.cli import main as mtlfalsify_main


def test_train_evaluate_falsify_report(config_file, tmp_path, capsys):
    cfg = config_file("frarl", total_steps=1024)
    run = tmp_path / "runs" / "a"
    assert main(["train", str(cfg), "--out", str(run), "--seed", "3", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "test:" in out
    assert "random:" in out
    assert f"run folder: {run}" in out
    assert yaml.safe_load((run / "config.yaml").read_text())["seed"] == 3
    assert json.loads((run / "evaluation" / "test.json").read_text())["steps"] == 1024

    assert main(["evaluate", str(run), "--scenarios", "random", "--n", "20", "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["n_episodes"] == 20
    assert set(metrics) >= {"collision_rate", "reverse_rate", "mean_reward", "robustness"}

    code = main(["falsify", str(run), "--runs", "2", "--budget", "100", "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert code == (1 if summary["n_falsified"] else 0)
    assert summary["n_runs"] == 2
    for entry in summary["runs"]:
        folder = run / "falsification" / entry["folder"]
        # mtlfalsify check confirms (exit 1) every counterexample the falsifier reports
        verdict = mtlfalsify_main(["check", str(folder / "trace.csv"), str(folder / "spec.mtl")])
        assert verdict == (1 if entry["falsified"] else 0)
    capsys.readouterr()
    assert main(["falsify", str(run), "--runs", "1"]) == 2  # refuses to overwrite
    assert "exists; pass --force" in capsys.readouterr().err

    assert main(["report", str(tmp_path / "runs"), "--out", str(tmp_path / "report")]) == 0
    text = capsys.readouterr().out
    assert "| Violation | BA Reverse | BA Collision |" in text
    assert (tmp_path / "report" / "curves_ba_test.png").is_file()


def test_errors_exit_2_with_one_line(config_file, tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("method: ppo\nppo:\n  lerning_rate: 0.1\n")
    assert main(["train", str(bad), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "unknown key 'ppo.lerning_rate'; did you mean 'learning_rate'?" in err
    assert "Traceback" not in err
    assert main(["train", str(config_file("ppo"))]) == 2
    assert "needs CONFIG and --out" in capsys.readouterr().err
    assert main(["evaluate", str(tmp_path)]) == 2
    assert "not a frarl run folder" in capsys.readouterr().err
    cfg = config_file("ppo", total_steps=256, evaluation={"every_steps": 0})
    run = tmp_path / "run"
    assert main(["train", str(cfg), "--out", str(run), "--no-progress", "--no-final-eval"]) == 0
    assert main(["train", str(cfg), "--out", str(run), "--no-progress"]) == 2
    assert "pass --force to overwrite it or --resume" in capsys.readouterr().err
    assert main(["train", "--resume", str(run), "--no-progress"]) == 2
    assert "already finished" in capsys.readouterr().err


def _checkpointed(run):
    if not list(run.checkpoints.glob("step_*[0-9]")):
        return False
    try:
        return run.read_status().get("steps", 0) >= 1024
    except (OSError, ValueError):  # status.json not written yet
        return False


def test_resume_after_a_real_kill(config_file, tmp_path):
    """Kill `frarl train` with SIGKILL after its first checkpoint, resume, finish."""
    cfg = config_file("ppo", total_steps=4096, checkpoint={"every_steps": 1024})
    run = RunFolder(tmp_path / "run")
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "frarl.cli",
            "train",
            str(cfg),
            "--out",
            str(run.root),
            "--no-progress",
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 120
        # a checkpoint is renamed into place before status.json records its step: wait for both
        while not _checkpointed(run) and time.monotonic() < deadline:
            if proc.poll() is not None:
                pytest.fail(f"training exited early with {proc.returncode}")
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    status = run.read_status()
    assert status["state"] == "running"
    killed_at = status["steps"]
    assert 1024 <= killed_at < 4096
    assert main(["train", "--resume", str(run.root), "--no-progress", "--no-final-eval"]) == 0
    status = run.read_status()
    assert status["state"] == "finished"
    assert status["steps"] == 4096
    with run.progress_csv.open(newline="") as handle:
        logged = [int(row["time/total_timesteps"]) for row in csv.DictReader(handle)]
    assert logged == sorted(set(logged))  # each step once: the killed tail was dropped
    assert logged[-1] == 4096


def test_truncated_logs_drop_rows_cut_by_a_kill(tmp_path):
    from frarl.training.logs import truncate_csv

    path = tmp_path / "log.csv"
    path.write_text("step,value\n0,1.5\n256,2.5\n512,3.5\n768,4.")
    truncate_csv(path, "step", 512)
    assert path.read_text() == "step,value\n0,1.5\n256,2.5\n512,3.5\n"
    path.write_text("a,step,b\n1,0,2\n1,25")
    truncate_csv(path, "step", 512)
    assert path.read_text() == "a,step,b\n1,0,2\n"


def test_sweep_on_ray_without_ray_exits_2_naming_the_extra(
    config_file, tmp_path, capsys, monkeypatch
):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    code = main(
        [
            "sweep",
            str(config_file("ppo")),
            "--out",
            str(tmp_path / "s"),
            "--seeds",
            "1",
            "--methods",
            "ppo",
            "--systems",
            "ba",
            "--backend",
            "ray",
        ]
    )
    assert code == 2
    assert "pip install 'mtlfalsify[ray]'" in capsys.readouterr().err


def test_demo_runs_end_to_end_on_tiny_configs(config_file, tmp_path, monkeypatch, capsys):
    import frarl.car_following.demo

    monkeypatch.setattr(
        frarl.car_following.demo,
        "CONFIGS",
        {
            "ppo": str(config_file("ppo", total_steps=512)),
            "frarl": str(config_file("frarl", total_steps=1024)),
        },
    )
    out = tmp_path / "demo"
    assert (
        frarl.car_following.demo.main(
            ["--out", str(out), "--falsify-runs", "1", "--falsify-budget", "50"]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "| PPO |" in text
    assert "| FRARL |" in text
    assert "Table II shape" in text
    assert (out / "report" / "report.md").is_file()
    for method in ("ppo", "frarl"):
        assert (out / f"ba_{method}" / "falsification" / "summary.json").is_file()
        assert (out / f"ba_{method}" / "evaluation" / "random.json").is_file()


def test_demo_refuses_a_bad_steps_before_training_anything(tmp_path, capsys):
    import frarl.car_following.demo

    out = tmp_path / "demo"
    # below FRARL's 40,000-step warm-up: the frarl config is refused before PPO trains
    assert frarl.car_following.demo.main(["--out", str(out), "--steps", "4096"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("frarl demo: error: command line: --steps (4096) must exceed")
    assert "Traceback" not in err
    assert not out.exists()

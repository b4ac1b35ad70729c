"""Issue 10 item 18: killed with SIGKILL at a random step and resumed, a run ends bit for bit
where the uninterrupted run with the same seed ends (policy parameters, curves, FRARL log)."""

from __future__ import annotations

import csv
import random
import subprocess
import sys

import numpy as np
import yaml

from frarl.car_following.envs.car_following import action_space, observation_space
from frarl.cli import main
from frarl.training.config import load_config
from frarl.training.ppo import load_ppo
from frarl.training.run_folder import RunFolder

from .conftest import tiny_dict

#: Runs ``frarl train`` and SIGKILLs itself once ``argv[1]`` steps are done (mid-rollout).
KILL_AT = """
import os, signal, sys
from frarl.car_following.envs.car_following import action_space, observation_space
from frarl.cli import main
from frarl.training.trainer import Trainer

step = int(sys.argv[1])
advance = Trainer.advance_progress

def advance_then_die(self, steps):
    advance(self, steps)
    if self.model.num_timesteps >= step:
        os.kill(os.getpid(), signal.SIGKILL)

Trainer.advance_progress = advance_then_die
sys.exit(main(["train", sys.argv[2], "--out", sys.argv[3], "--no-progress", "--no-final-eval"]))
"""


def _rows(path, drop=("wall_time_s",)):
    with open(path, newline="") as handle:
        return [{k: v for k, v in row.items() if k not in drop} for row in csv.DictReader(handle)]


def test_resume_after_sigkill_is_bit_identical(tmp_path):
    total, every = 1536, 512
    data = tiny_dict(
        "frarl",
        total_steps=total,
        checkpoint={"every_steps": every, "keep": 2},
        evaluation={"n_scenarios": 16},
        falsification={"budget": 40, "max_runs": 1},
    )
    config = tmp_path / "frarl.yaml"
    config.write_text(yaml.safe_dump(data))
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    train = ["train", str(config), "--no-progress", "--no-final-eval"]
    assert main([*train, "--out", str(whole)]) == 0

    seed = random.SystemRandom().randrange(2**32)
    kill_at = random.Random(seed).randrange(every + 8, total - 8, 8)  # 8 envs per step
    why = f"killed at step {kill_at} (seed {seed})"
    proc = subprocess.run(
        [sys.executable, "-c", KILL_AT, str(kill_at), str(config), str(killed)], check=False
    )
    assert proc.returncode == -9, why
    assert RunFolder(killed).read_status()["state"] == "running", why
    assert main(["train", "--resume", str(killed), "--no-progress", "--no-final-eval"]) == 0

    cfg = load_config(config)
    spaces = (observation_space(), action_space())
    a = load_ppo(whole / "model.zip", cfg.ppo, None, spaces=spaces).policy.state_dict()
    b = load_ppo(killed / "model.zip", cfg.ppo, None, spaces=spaces).policy.state_dict()
    assert a.keys() == b.keys()
    for name in a:
        np.testing.assert_array_equal(a[name].numpy(), b[name].numpy(), err_msg=why)
    assert (whole / "curves.csv").read_text() == (killed / "curves.csv").read_text(), why
    assert _rows(whole / "falsification_log.csv") == _rows(killed / "falsification_log.csv"), why
    assert (whole / "falsified_pool.npz").is_file()
    with np.load(whole / "falsified_pool.npz") as x, np.load(killed / "falsified_pool.npz") as y:
        assert x.files == y.files
        for key in x.files:
            np.testing.assert_array_equal(x[key], y[key], err_msg=why)

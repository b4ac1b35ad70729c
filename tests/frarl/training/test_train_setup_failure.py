"""``frarl train`` that fails before training starts leaves no run behind (audit item 6).

It used to leave a folder with status ``running`` (config, status, marker, lock), so the same
command, run again once the setup was fixed, was refused ("run folder exists; pass
--force"). Now a run that failed before its first step is removed (only frarl's files), and
the retry works as it would have the first time.
"""

from __future__ import annotations

import shutil

import pytest
import yaml

from frarl.car_following.training.trainer import CarFollowingTrainer
from frarl.cli import main
from frarl.training.run_folder import RunFolder
from frarl.training.trainer import Trainer
from mtlfalsify.errors import ConfigError

from .conftest import tiny_dict


def _config(tmp_path, **changes):
    path = tmp_path / "ppo.yaml"
    path.write_text(yaml.safe_dump(tiny_dict("ppo", total_steps=256, **changes)))
    return path


def _fail_once(monkeypatch, error):
    """Make the next car-following Trainer's setup raise ``error`` (the one after it works)."""
    real = CarFollowingTrainer.build_world

    def build_world(self):
        monkeypatch.setattr(CarFollowingTrainer, "build_world", real)
        raise error

    monkeypatch.setattr(CarFollowingTrainer, "build_world", build_world)


@pytest.mark.parametrize(
    ("error", "code"),
    [(ConfigError("simulated bad setup"), 2), (RuntimeError("simulated bug"), 3)],
)
def test_the_same_command_works_after_a_failed_setup(tmp_path, monkeypatch, capsys, error, code):
    out = tmp_path / "runs" / "r"
    argv = ["train", str(_config(tmp_path)), "--out", str(out), "--no-progress", "--no-final-eval"]
    _fail_once(monkeypatch, error)
    assert main(argv) == code
    assert "simulated" in capsys.readouterr().err
    assert not out.exists()
    assert (tmp_path / "runs").is_dir()  # the parent the user has is left alone
    assert main(argv) == 0
    assert RunFolder(out).read_status()["state"] == "finished"


def test_a_failed_setup_with_force_keeps_the_folder_and_the_users_files(tmp_path, monkeypatch):
    out = tmp_path / "r"
    out.mkdir()  # the user's empty folder: --force may use it, never remove it
    argv = ["train", str(_config(tmp_path)), "--out", str(out), "--no-progress", "--no-final-eval"]
    _fail_once(monkeypatch, ConfigError("simulated bad setup"))
    assert main([*argv, "--force"]) == 2
    assert out.is_dir()
    assert list(out.iterdir()) == []
    assert main([*argv, "--force"]) == 0


def test_a_missing_init_model_then_fixed(tmp_path, capsys):
    """The real thing: ``init_model`` names a policy that is not there yet."""
    source = tmp_path / "source"
    argv = ["train", str(_config(tmp_path)), "--out", str(source), "--no-progress"]
    assert main([*argv, "--no-final-eval"]) == 0
    init = tmp_path / "init" / "model.zip"
    config = tmp_path / "fine_tune.yaml"
    config.write_text(yaml.safe_dump(tiny_dict("ppo", total_steps=256, init_model=str(init))))
    out = tmp_path / "tuned"
    argv = ["train", str(config), "--out", str(out), "--no-progress", "--no-final-eval"]
    assert main(argv) == 2
    assert "init_model" in capsys.readouterr().err
    assert not out.exists()
    init.parent.mkdir()
    shutil.copy(source / "model.zip", init)
    assert main(argv) == 0


def test_a_run_that_trained_keeps_its_folder(tmp_path, monkeypatch, capsys):
    """The counterpart: once a step is trained, a failure leaves a resumable run."""
    out = tmp_path / "r"
    real = Trainer.finish

    def finish(self, wall_time):
        raise ConfigError("simulated failure at the end")

    monkeypatch.setattr(Trainer, "finish", finish)
    argv = ["train", str(_config(tmp_path)), "--out", str(out), "--no-progress", "--no-final-eval"]
    assert main(argv) == 2
    assert RunFolder(out).read_status()["state"] == "running"
    monkeypatch.setattr(Trainer, "finish", real)

"""Each method trains end to end, writes checkpoints and metrics, and resumes after a kill."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from stable_baselines3 import PPO

from frarl.training import checkpoint as ckpt
from frarl.training.run_folder import RunFolder
from frarl.training.trainer import resume, train
from mtlfalsify.errors import ConfigError


def rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.mark.parametrize(
    ("method", "system"), [("ppo", "ba"), ("rarl", "ba"), ("frarl", "ba"), ("frarl", "acc")]
)
def test_method_trains_end_to_end(tiny, tmp_path, method, system):
    cfg = tiny(method, system=system)
    out = train(cfg, tmp_path / method, progress=False)
    run = RunFolder(out)
    status = run.read_status()
    assert status["state"] == "finished"
    assert status["steps"] == cfg.total_steps
    # the policy and its Adam state are saved and load back at the final step
    model = PPO.load(run.model)
    assert model.num_timesteps == cfg.total_steps
    assert "policy.optimizer" in model._get_torch_save_params()[0]
    steps = [int(p.name.split("_")[1]) for p in ckpt.list_checkpoints(run)]
    assert steps == [1024, 2048]
    # learning curves: every 512 steps on both fixed subsets, from the initial policy on
    curves = rows(run.curves_csv)
    assert [int(r["step"]) for r in curves if r["scenarios"] == "test"] == [
        0,
        512,
        1024,
        1536,
        2048,
    ]
    assert {r["scenarios"] for r in curves} == {"test", "random"}
    for r in curves:
        assert float(r["mean_reward"]) <= 0.0  # every reward term is <= 0 (eqs. 13, 14)
        assert 0.0 <= float(r["collision_rate"]) + float(r["reverse_rate"]) <= 1.0
    progress = rows(run.progress_csv)
    logged = [int(r["time/total_timesteps"]) for r in progress if r["time/total_timesteps"]]
    assert logged == sorted(logged)
    assert logged[-1] == cfg.total_steps
    assert "train/loss" in progress[0]
    if method == "rarl":
        assert run.adversary.is_file()
        assert all((p / "adversary.zip").is_file() for p in ckpt.list_checkpoints(run))
    if method == "frarl":
        log = rows(run.falsification_log)
        # t > t_f = 512 first at iteration 3; rounds every 2 iterations, none at the end
        assert [int(r["step"]) for r in log] == [768, 1280, 1792]
        assert all(int(r["simulations"]) > 0 for r in log)
        assert all(float(r["wall_time_s"]) > 0 for r in log)


def test_run_folder_is_never_overwritten_without_force(tiny, tmp_path):
    cfg = tiny("ppo", total_steps=256, evaluation={"every_steps": 0})
    train(cfg, tmp_path / "run", progress=False)
    with pytest.raises(ConfigError, match="run folder exists; pass --force"):
        train(cfg, tmp_path / "run", progress=False)
    train(cfg, tmp_path / "run", force=True, progress=False)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "precious.txt").write_text("keep me")
    with pytest.raises(ConfigError, match="not marked as a frarl run folder"):
        train(cfg, tmp_path / "other", force=True, progress=False)
    assert (tmp_path / "other" / "precious.txt").read_text() == "keep me"


@pytest.mark.parametrize("method", ["ppo", "frarl"])
def test_resume_after_kill_continues_from_the_checkpoint(tiny, tmp_path, method):
    cfg = tiny(method)
    out = tmp_path / "run"
    # "kill" mid-rollout after the checkpoint at 1024 steps
    train(cfg, out, progress=False, stop_at=1400)
    run = RunFolder(out)
    status = run.read_status()
    assert status["state"] == "running"
    assert ckpt.latest_checkpoint(run).name == "step_000001024"
    state = ckpt.load_state(ckpt.latest_checkpoint(run))
    assert state.steps == 1024
    rounds_before = state.falsification_rounds
    resume(out, progress=False)
    status = run.read_status()
    assert status["state"] == "finished"
    assert status["steps"] == cfg.total_steps
    assert PPO.load(run.model).num_timesteps == cfg.total_steps
    # the logs hold every step once: the killed segment after 1024 was cut
    logged = [int(r["time/total_timesteps"]) for r in rows(run.progress_csv)]
    assert logged == sorted(set(logged))
    assert logged[-1] == cfg.total_steps
    test_curve = [int(r["step"]) for r in rows(run.curves_csv) if r["scenarios"] == "test"]
    assert test_curve == [0, 512, 1024, 1536, 2048]
    if method == "frarl":
        log = [int(r["step"]) for r in rows(run.falsification_log)]
        assert log == [768, 1280, 1792]  # the round at 1280, after the kill, is not doubled
        assert rounds_before == 1
        assert ckpt.load_state(ckpt.latest_checkpoint(run)).falsification_rounds == 3
    with pytest.raises(ConfigError, match="already finished"):
        resume(out, progress=False)


def test_resume_restores_policy_optimizer_and_rng(tiny, tmp_path):
    cfg = tiny("ppo")
    out = tmp_path / "run"
    train(cfg, out, progress=False, stop_at=1100)
    folder = ckpt.latest_checkpoint(RunFolder(out))
    saved = PPO.load(folder / "model.zip")
    snapshot = ckpt.load_rng(folder)
    from frarl.car_following.training.trainer import CarFollowingTrainer
    from frarl.training.config import load_config

    trainer = CarFollowingTrainer(
        load_config(RunFolder(out).config), RunFolder(out), checkpoint=folder, progress=False
    )
    for a, b in zip(saved.policy.parameters(), trainer.model.policy.parameters(), strict=True):
        np.testing.assert_array_equal(a.detach().numpy(), b.detach().numpy())
    opt_a = saved.policy.optimizer.state_dict()["state"]
    opt_b = trainer.model.policy.optimizer.state_dict()["state"]
    assert opt_a.keys() == opt_b.keys()
    assert len(opt_a) > 0
    np.testing.assert_array_equal(opt_a[0]["exp_avg"].numpy(), opt_b[0]["exp_avg"].numpy())
    import torch

    assert torch.get_rng_state().tolist() == snapshot["torch"]
    assert trainer.env.venv._rng.bit_generator.state == snapshot["generators"]["env"]
    # the scenario stream continues from the saved state (PPO.load's reseed is cancelled)
    expected = np.random.default_rng()
    expected.bit_generator.state = snapshot["generators"]["env"]
    drawn = trainer.train_set.sample(cfg.env.n_envs, expected)
    trainer.env.reset()
    np.testing.assert_allclose(trainer.env.venv._sim.v_lead, drawn.v_lead0)
    trainer.close()


def test_resume_without_checkpoint_is_a_clear_error(tiny, tmp_path):
    cfg = tiny("ppo")
    train(cfg, tmp_path / "run", progress=False, stop_at=300)
    with pytest.raises(ConfigError, match="no checkpoint to resume from"):
        resume(tmp_path / "run", progress=False)
    with pytest.raises(ConfigError, match="not a frarl run folder"):
        resume(tmp_path, progress=False)


def test_resolved_config_is_saved(tiny, tmp_path):
    cfg = tiny("ppo", total_steps=256, evaluation={"every_steps": 0})
    out = train(cfg, tmp_path / "run", progress=False)
    from frarl.training.config import load_config

    assert load_config(RunFolder(out).config) == cfg
    assert json.loads(RunFolder(out).status_file.read_text())["method"] == "ppo"


def test_tensorboard_without_the_package_is_a_clear_error(tiny, tmp_path, monkeypatch):
    # the rl extra installs tensorboard; None in sys.modules makes the import fail
    monkeypatch.setitem(__import__("sys").modules, "tensorboard", None)
    cfg = tiny("ppo", tensorboard=True)
    with pytest.raises(ConfigError, match=r"tensorboard: true needs the 'tensorboard' package"):
        train(cfg, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()  # checked before anything is written


def test_resume_restores_the_falsified_pool_into_the_env(tiny, tmp_path):
    from frarl.car_following.training.envs import base_env
    from frarl.car_following.training.falsification import pool_scenarios
    from frarl.car_following.training.trainer import CarFollowingTrainer
    from frarl.counterexamples import CounterexamplePool
    from frarl.training.config import load_config

    cfg = tiny("frarl")
    out = tmp_path / "run"
    train(cfg, out, progress=False, stop_at=1100)  # round at 768, checkpoint at 1024
    folder = ckpt.latest_checkpoint(RunFolder(out))
    saved = CounterexamplePool.load(folder / "pool.npz", cfg.falsification.pool_size)
    assert len(saved) > 0
    trainer = CarFollowingTrainer(
        load_config(RunFolder(out).config), RunFolder(out), checkpoint=folder, progress=False
    )
    try:
        assert trainer.frarl.rounds == 1
        for name, values in saved.arrays.items():
            np.testing.assert_array_equal(trainer.frarl.pool.arrays[name], values)
        played = base_env(trainer.env).scenarios  # mixing_ratio 1: the pool, as the env plays it
        expected = pool_scenarios(saved.arrays)
        np.testing.assert_array_equal(played.gap0, expected.gap0)
        np.testing.assert_array_equal(played.lead_accel, expected.lead_accel)
    finally:
        trainer.close()

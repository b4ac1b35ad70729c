"""RARL has one implementation, the public ``frarl.rarl.learn``: ``frarl train`` runs it, a
script written with the public API reproduces a ``frarl train`` run bit for bit, and a run
resumed from its checkpoints (inside a round and at a round's start) ends where the
uninterrupted run ends."""

from __future__ import annotations

import csv
import doctest

import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecMonitor

from frarl import rarl
from frarl.car_following.envs.vec_env import CarFollowingVecEnv
from frarl.car_following.training.data import scenario_set
from frarl.env_checker import ScenarioEnvError
from frarl.examples import pendulum
from frarl.training.ppo import make_ppo, use_one_torch_thread
from frarl.training.run_folder import RunFolder
from frarl.training.trainer import resume, train
from mtlfalsify import parse
from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify import SearchSpace


def assert_same_policy(a, b):
    assert a.num_timesteps == b.num_timesteps
    for name, value in a.policy.state_dict().items():
        assert torch.equal(value, b.policy.state_dict()[name]), name


def test_alternation_places_each_iteration():
    assert doctest.testmod(rarl).failed == 0
    # warm-up of 3 iterations, then rounds of N_mu = 2: (rounds begun, iterations to the next)
    got = [rarl.alternation(i, 3, 2) for i in range(8)]
    assert got == [(0, 3), (0, 2), (0, 1), (1, 2), (1, 1), (2, 2), (2, 1), (3, 2)]
    assert [rarl.alternation(i, 1, 3) for i in (0, 1, 3, 4)] == [(0, 1), (1, 3), (1, 1), (2, 3)]


def test_frarl_train_rarl_is_the_public_learn_and_resumes_bit_for_bit(tiny, tmp_path):
    # warmup 0: the first round at the first boundary with t > 0 (iteration 1, t = 256), then
    # every N_mu = 3 iterations: rounds at 256 and 1024, of N_nu = 2 adversary iterations
    cfg = tiny(
        "rarl",
        total_steps=1792,
        warmup_steps=0,
        rarl={"protagonist_iterations": 3, "adversary_iterations": 2},
        checkpoint={"every_steps": 256},
        evaluation={"n_scenarios": 16},
    )
    whole = RunFolder(train(cfg, tmp_path / "whole", progress=False))
    pro_cli, adv_cli = PPO.load(whole.model), PPO.load(whole.adversary)
    assert adv_cli.num_timesteps == 2 * 2 * 256

    # the same run written with the public API: two envs, two PPOs, frarl.rarl.learn
    train_set = scenario_set(cfg.env, "train")

    def role_env(seed, role):
        cars = CarFollowingVecEnv(8, "ba", train_set, seed=seed)
        return VecMonitor(rarl.InputControlledVecEnv(cars, {"a_lead": (-10.0, 3.0)}, role))

    protagonist = make_ppo(cfg.ppo, role_env(0, "protagonist"), seed=0)
    adversary = make_ppo(cfg.ppo, role_env(1, "adversary"), seed=1)
    rarl.learn(protagonist, adversary, 1792, protagonist_iterations=3, adversary_iterations=2)
    assert_same_policy(pro_cli, protagonist)
    assert_same_policy(adv_cli, adversary)

    # stopped at 700 (checkpoint 512: inside round 1), resumed and stopped at 1100
    # (checkpoint 1024: round 2 has begun, its adversary iterations done), resumed to the end
    out = tmp_path / "killed"
    train(cfg, out, progress=False, stop_at=700)
    assert RunFolder(out).read_status()["checkpoint"] == "step_000000512"
    resume(out, progress=False, stop_at=1100)
    assert RunFolder(out).read_status()["checkpoint"] == "step_000001024"
    resume(out, progress=False)
    killed = RunFolder(out)
    assert_same_policy(pro_cli, PPO.load(killed.model))
    assert_same_policy(adv_cli, PPO.load(killed.adversary))  # no adversary round twice
    assert whole.curves_csv.read_text() == killed.curves_csv.read_text()


def _pendulum_pair():
    use_one_torch_thread()  # as frarl train does: tiny updates on a busy machine
    kwargs = {"n_steps": 64, "batch_size": 64, "n_epochs": 1, "seed": 0}

    def role_env(role):
        venv = make_vec_env("frarl/Pendulum-v0", n_envs=2, seed=0)
        return rarl.InputControlledVecEnv(venv, pendulum.search_space(), role)

    protagonist = PPO("MlpPolicy", role_env("protagonist"), **kwargs)
    return protagonist, PPO("MlpPolicy", role_env("adversary"), **kwargs), role_env


@pytest.fixture
def learn_calls(monkeypatch):
    """The (role, steps) of every PPO.learn call, in order."""
    calls = []
    original = PPO.learn

    def recording(self, total_timesteps, *args, **kwargs):
        calls.append((rarl.controlled(self.get_env()).role[:3], total_timesteps))
        return original(self, total_timesteps, *args, **kwargs)

    monkeypatch.setattr(PPO, "learn", recording)
    return calls


def test_learn_continues_saved_models_inside_their_round(tmp_path, learn_calls):
    # 128 steps per iteration; warmup 0: rounds begin at iterations 1, 3, 5 (N_mu = 2)
    protagonist, adversary, role_env = _pendulum_pair()

    def reload(protagonist, adversary):
        protagonist.save(tmp_path / "pro.zip")
        adversary.save(tmp_path / "adv.zip")
        learn_calls.clear()
        return (
            PPO.load(tmp_path / "pro.zip", env=role_env("protagonist")),
            PPO.load(tmp_path / "adv.zip", env=role_env("adversary")),
        )

    rarl.learn(protagonist, adversary, 384, protagonist_iterations=2)
    assert learn_calls == [("pro", 128), ("adv", 128), ("pro", 256)]
    # stopped where round 2 begins: its adversary iterations come first (the loaded
    # protagonist has no logger yet; the round's log keys wait for its learn)
    protagonist, adversary = reload(protagonist, adversary)
    rarl.learn(protagonist, adversary, 512, protagonist_iterations=2)
    assert learn_calls == [("adv", 128), ("pro", 128)]
    # stopped inside round 2, whose adversary iterations were done: none again
    protagonist, adversary = reload(protagonist, adversary)
    protagonist.set_logger(configure(str(tmp_path / "log"), ["csv"]))
    rarl.learn(protagonist, adversary, 768, protagonist_iterations=2)
    assert learn_calls == [("pro", 128), ("adv", 128), ("pro", 128)]
    assert (protagonist.num_timesteps, adversary.num_timesteps) == (768, 3 * 128)
    protagonist.logger.close()
    with open(tmp_path / "log" / "progress.csv") as handle:
        logged = [row["rarl/adversary_steps"] for row in csv.DictReader(handle)]
    assert logged == ["", "384"]  # the round's keys, in the row of the iteration after it


def test_learn_stops_when_a_callback_stops_training(learn_calls):
    class StopAt(BaseCallback):
        def _on_step(self):
            return self.num_timesteps < 300

    protagonist, adversary, _ = _pendulum_pair()
    rarl.learn(protagonist, adversary, 1024, protagonist_iterations=2, callback=StopAt())
    assert protagonist.num_timesteps == 300  # the step where it said stop; no further round
    assert learn_calls == [("pro", 128), ("adv", 128), ("pro", 256)]


def test_learn_rejects_swapped_roles_and_bad_counts():
    protagonist, adversary, _ = _pendulum_pair()
    with pytest.raises(ConfigError, match="roles swapped"):
        rarl.learn(adversary, protagonist, 256)
    with pytest.raises(ConfigError, match="must be >= 1"):
        rarl.learn(protagonist, adversary, 256, protagonist_iterations=0)
    with pytest.raises(ConfigError, match="InputControlledVecEnv"):
        rarl.learn(PPO("MlpPolicy", "Pendulum-v1", n_steps=64), adversary, 256)


def _pair_on(space):
    """A protagonist and an adversary on pendulums whose inputs come from ``space``."""
    kwargs = {"n_steps": 64, "batch_size": 64, "n_epochs": 1, "seed": 0}
    pro, adv = (
        rarl.InputControlledVecEnv(make_vec_env("frarl/Pendulum-v0", n_envs=2, seed=0), space, r)
        for r in rarl.ROLES
    )
    return PPO("MlpPolicy", pro, **kwargs), PPO("MlpPolicy", adv, **kwargs)


def test_learn_checks_the_env_its_space_and_spec_before_step_0():
    """rarl.learn runs frarl.check_scenario_env: each misfit raises before any step."""
    base = pendulum.search_space()
    wrong_step = SearchSpace(
        initial=dict(base.initial), inputs=dict(base.inputs), horizon=5.0, dt=0.1
    )
    protagonist, adversary = _pair_on(wrong_step)
    with pytest.raises(ScenarioEnvError, match=r"steps dt = 0\.05 s but the search space"):
        rarl.learn(protagonist, adversary, 256)
    protagonist, adversary = _pair_on(pendulum.search_space())
    with pytest.raises(ScenarioEnvError, match=r"the spec reads \['phi'\], which the env"):
        rarl.learn(protagonist, adversary, 256, spec=parse("G (abs(phi) < 1)"))
    renamed = SearchSpace(
        initial={"theta_0": (-0.1, 0.1)}, inputs=dict(base.inputs), horizon=5.0, dt=0.05
    )
    with pytest.raises(ScenarioEnvError, match=r"names: \['theta_0', 'gust'\]\): make the env"):
        rarl.learn(protagonist, adversary, 256, space=renamed)
    assert (protagonist.num_timesteps, adversary.num_timesteps) == (0, 0)
    rarl.learn(protagonist, adversary, 128, spec=pendulum.SPEC_PATH)  # a fit passes
    assert protagonist.num_timesteps == 128

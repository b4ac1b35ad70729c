"""FastPPO's update against SB3's own ``PPO.train``: same parameters, logs and RNG draws."""

from __future__ import annotations

import copy
import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

from frarl.training.config import PPOConfig
from frarl.training.fast_ppo import FastMlpPolicy, FastPPO
from frarl.training.ppo import load_ppo, make_ppo, policy_kwargs
from mtlfalsify.errors import ConfigError

#: Parameters after one train() agree with SB3's to this (float32 sums in another order).
ATOL = 1e-6


def _pair(shared: bool = True, activation: str = "tanh", **kwargs):
    """An SB3 PPO and a FastPPO, identical at birth, on two Pendulum envs (Box actions)."""
    cfg = PPOConfig(shared_network=shared, activation=activation)
    args = {
        "n_steps": 48,
        "batch_size": 32,
        "n_epochs": 3,
        "policy_kwargs": policy_kwargs(cfg),
        "seed": 3,
        "device": "cpu",
        **kwargs,
    }
    models = []
    for cls in (PPO, FastPPO):
        env = make_vec_env("Pendulum-v1", n_envs=2, seed=3)
        model = cls("MlpPolicy", env, **args)
        model.set_logger(configure(None, []))
        models.append(model)
    return models


def _collect(model) -> None:
    model._setup_learn(10**6)
    callback = CallbackList([])
    callback.init_callback(model)
    model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)


def _train_both(sb3, fast) -> float:
    """Train each once on the same rollout and RNG state; the max abs parameter difference."""
    fast.rollout_buffer = copy.deepcopy(sb3.rollout_buffer)
    state = np.random.get_state()  # noqa: NPY002 -- SB3 draws from it
    sb3.train()
    after_sb3 = np.random.get_state()  # noqa: NPY002 -- SB3 draws from it
    np.random.set_state(state)  # noqa: NPY002 -- SB3 draws from it
    fast.train()
    after_fast = np.random.get_state()  # noqa: NPY002 -- SB3 draws from it
    # the same minibatch permutations were drawn, so later rollouts draw the same numbers
    assert after_sb3[1].tolist() == after_fast[1].tolist()
    assert after_sb3[2] == after_fast[2]
    ours = fast.policy.state_dict()
    return max((v - ours[k]).abs().max().item() for k, v in sb3.policy.state_dict().items())


VARIANTS = {
    "paper": {},
    "separate-networks": {"shared": False},
    "relu": {"activation": "relu"},
    "entropy-bonus": {"ent_coef": 0.01},
    "raw-advantages": {"normalize_advantage": False},
    "value-clipping": {"clip_range_vf": 0.05},
    "kl-early-stop": {"target_kl": 1e-7},
    "other-coefficients": {"vf_coef": 0.9, "max_grad_norm": 0.05, "clip_range": 0.1},
    # 96 rows: two minibatches of 40 and a last one of 16 (SB3 warns, and trains on it)
    "short-last-minibatch": {"batch_size": 40},
}


@pytest.mark.filterwarnings("ignore:You have specified a mini-batch size:UserWarning")
@pytest.mark.parametrize("variant", VARIANTS, ids=list(VARIANTS))
def test_train_matches_sb3(variant):
    sb3, fast = _pair(**VARIANTS[variant])
    for iteration in range(2):
        _collect(sb3)
        diff = _train_both(sb3, fast)
        assert diff <= ATOL, (iteration, diff)
        mine, theirs = fast.logger.name_to_value, sb3.logger.name_to_value
        assert set(mine) == set(theirs)
        assert mine["train/n_updates"] == theirs["train/n_updates"]
        for key, value in theirs.items():
            # float32 means of O(1) terms that cancel: compare to 1e-6 absolute
            assert mine[key] == pytest.approx(value, rel=1e-4, abs=1e-6), key
    if variant == "kl-early-stop":  # each update stopped in its first epoch
        assert fast._n_updates == 2
    # Adam's moments and step counts, as SB3's optimizer saves them
    ours, theirs = fast.policy.optimizer.state_dict(), sb3.policy.optimizer.state_dict()
    for index, state in theirs["state"].items():
        assert float(ours["state"][index]["step"]) == float(state["step"])
        for name in ("exp_avg", "exp_avg_sq"):
            torch.testing.assert_close(ours["state"][index][name], state[name], atol=ATOL, rtol=0)


def test_parameters_stay_with_sb3_over_several_updates():
    """Five updates in a row, each on its own rollout: the gap stays at float32 rounding."""
    sb3, fast = _pair()
    diffs = []
    for _ in range(5):
        _collect(sb3)
        diffs.append(_train_both(sb3, fast))
        fast.policy.load_state_dict(sb3.policy.state_dict())  # the next rollout is SB3's
    assert max(diffs) <= ATOL, diffs


def test_save_load_resumes_the_update_exactly(tmp_path):
    """A loaded model's Adam state is adopted into new flat buffers: same next update."""
    _, fast = _pair()
    _collect(fast)
    fast.train()
    fast.save(tmp_path / "model.zip")
    loaded = FastPPO.load(tmp_path / "model.zip", env=fast.env, device="cpu")
    loaded.set_logger(configure(None, []))
    _collect(fast)
    loaded.rollout_buffer = copy.deepcopy(fast.rollout_buffer)
    state = np.random.get_state()  # noqa: NPY002 -- SB3 draws from it
    fast.train()
    np.random.set_state(state)  # noqa: NPY002 -- SB3 draws from it
    loaded.train()
    for name, value in fast.policy.state_dict().items():
        assert torch.equal(value, loaded.policy.state_dict()[name]), name


def test_flat_buffers_follow_a_loaded_optimizer_state():
    """load_state_dict replaces Adam's tensors; the next train() adopts them, not stale ones."""
    sb3, fast = _pair()
    _collect(sb3)
    _train_both(sb3, fast)
    # a copy: load_state_dict keeps the very tensors it is given, which SB3 updates in place
    fast.policy.optimizer.load_state_dict(copy.deepcopy(sb3.policy.optimizer.state_dict()))
    fast.policy.load_state_dict(sb3.policy.state_dict())
    _collect(sb3)
    assert _train_both(sb3, fast) <= ATOL


def test_make_ppo_and_load_ppo_build_fast_ppo(tmp_path):
    env = make_vec_env("Pendulum-v1", n_envs=2, seed=0)
    cfg = PPOConfig(n_steps=32, batch_size=32, n_epochs=1)
    model = make_ppo(cfg, env, seed=0)
    assert type(model) is FastPPO
    model.learn(64)
    model.save(tmp_path / "m.zip")
    assert type(load_ppo(tmp_path / "m.zip", cfg, env)) is FastPPO


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"use_sde": True}, "gSDE"),
        ({"policy_kwargs": {"optimizer_kwargs": {"weight_decay": 0.1}}}, "weight_decay"),
        ({"policy_kwargs": {"optimizer_class": torch.optim.SGD}}, "torch.optim.Adam"),
        ({"policy_kwargs": {"activation_fn": torch.nn.ELU}}, "Linear\\+tanh/relu"),
    ],
    ids=["gsde", "weight-decay", "sgd", "elu"],
)
def test_unsupported_settings_are_refused_at_construction(kwargs, message):
    env = make_vec_env("Pendulum-v1", n_envs=1, seed=0)
    with pytest.raises(ConfigError, match=message):
        FastPPO("MlpPolicy", env, n_steps=32, batch_size=32, **kwargs)


def test_discrete_actions_are_refused_at_construction():
    env = make_vec_env("CartPole-v1", n_envs=1, seed=0)
    assert isinstance(env.action_space, gym.spaces.Discrete)
    with pytest.raises(ConfigError, match="Box action space"):
        FastPPO("MlpPolicy", env, n_steps=32, batch_size=32)


def test_make_ppo_trains_with_sb3s_ppo_where_fast_ppo_cannot_run(tmp_path):
    env = make_vec_env("CartPole-v1", n_envs=1, seed=0)
    cfg = dataclasses.replace(PPOConfig(), n_steps=32, batch_size=32, n_epochs=1)
    model = make_ppo(cfg, env, seed=0)
    assert type(model) is PPO  # Discrete actions: SB3's own update, not a refusal
    model.learn(64)
    model.save(tmp_path / "m.zip")
    assert type(load_ppo(tmp_path / "m.zip", cfg, env)) is PPO


@pytest.mark.parametrize("deterministic", [False, True])
def test_rollout_pass_matches_sb3_forward_and_its_random_draws(deterministic):
    """FastMlpPolicy.forward without autograd: SB3's actions, values, log-probs and draws."""
    sb3, fast = _pair()
    obs = torch.as_tensor(sb3.env.reset(), dtype=torch.float32).repeat(8, 1)
    torch.manual_seed(5)
    with torch.no_grad():
        theirs = sb3.policy(obs, deterministic=deterministic)
    after_sb3 = torch.rand(3)
    torch.manual_seed(5)
    with torch.no_grad():
        ours = fast.policy(obs, deterministic=deterministic)
    assert torch.equal(torch.rand(3), after_sb3)  # the same numbers drawn from torch
    for mine, reference in zip(ours, theirs, strict=True):
        assert mine.shape == reference.shape
        assert mine.dtype == reference.dtype
        torch.testing.assert_close(mine, reference, atol=ATOL, rtol=0)


def test_rollout_pass_under_autograd_is_sb3s_forward():
    """A caller differentiating the policy gets SB3's graph, bit for bit."""
    sb3, fast = _pair()
    obs = torch.as_tensor(sb3.env.reset(), dtype=torch.float32)
    torch.manual_seed(5)
    theirs = sb3.policy(obs)
    torch.manual_seed(5)
    ours = fast.policy(obs)
    assert ours[1].requires_grad
    for mine, reference in zip(ours, theirs, strict=True):
        assert torch.equal(mine, reference)


def test_fast_path_builds_no_distribution_and_no_autograd_graph(monkeypatch):
    """What makes it fast, counted: no Normal objects, no backward pass, rollout or update."""
    _, fast = _pair()

    def refuse(*args, **kwargs):
        raise AssertionError("the slow path ran")

    monkeypatch.setattr(torch.distributions.Normal, "__init__", refuse)
    monkeypatch.setattr(torch.autograd, "backward", refuse)
    monkeypatch.setattr(torch.autograd, "grad", refuse)
    _collect(fast)
    fast.train()
    assert fast._n_updates == fast.n_epochs


def test_parameters_and_moments_sit_on_64_byte_boundaries():
    """As torch's own allocations do, so a flattened policy acts as an unflattened one."""
    _, fast = _pair()
    _collect(fast)
    fast.train()
    state = fast.policy.optimizer.state
    for p in fast.policy.parameters():
        assert p.data_ptr() % 64 == 0
        assert state[p]["exp_avg"].data_ptr() % 64 == 0
        assert state[p]["exp_avg_sq"].data_ptr() % 64 == 0


def test_values_do_not_depend_on_where_the_observations_lie_in_memory():
    """MKL rounds small products by operand alignment; FastMlpPolicy reads aligned copies."""
    space = gym.spaces.Box(-1.0, 1.0, shape=(5,), dtype=np.float32)
    action = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
    policy = FastMlpPolicy(space, action, lambda _: 3e-4)
    obs = np.random.default_rng(0).standard_normal((2, 5)).astype(np.float32)
    buffer = np.zeros(obs.size + 32, np.float32)
    start = (-(buffer.ctypes.data // 4)) % 16  # the first 64-byte boundary in the buffer
    with torch.no_grad():
        reference = policy.predict_values(torch.from_numpy(obs.copy()))
        for offset in range(16):
            shifted = buffer[start + offset : start + offset + obs.size].reshape(obs.shape)
            shifted[...] = obs
            values = policy.predict_values(torch.from_numpy(shifted))
            assert torch.equal(values, reference), offset

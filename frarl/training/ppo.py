"""SB3 PPO as the paper configures it: a shared 64x64 tanh actor-critic network.

The paper ("Baseline Model") uses OpenAI Baselines' PPO with a *shared* policy/value network
(Baselines' ``value_network='shared'``): one MLP trunk feeds both the Gaussian action head and
the value head, so the loss ``L^{CLIP+VF}`` of eq. (16) trains the trunk jointly. SB3 >= 1.8
removed shared layers from ``net_arch``; we recover exactly that architecture by making the
trunk SB3's (shared) *features extractor* and leaving ``net_arch=dict(pi=[], vf=[])``, so the
heads sit directly on the shared features. ``shared_network: false`` gives SB3's default
separate trunks (``net_arch=dict(pi=[64, 64], vf=[64, 64])``).
"""

from __future__ import annotations

import json
import pickle
import warnings
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.utils import ConstantSchedule
from stable_baselines3.common.vec_env import VecEnv

from frarl.training.config import PPOConfig
from frarl.training.fast_ppo import FastPPO
from frarl.training.networks import ACTIVATIONS, SharedMlp
from mtlfalsify.errors import ConfigError


def use_one_torch_thread() -> None:
    """Pin torch to one intra-op thread for this process.

    With the default (one thread per core) a 64x64 MLP update spends its time in thread
    synchronisation, and on a 2-core machine with the other core busy PPO updates ran up to
    13x slower; parallelism belongs to processes (the sweep), not to torch.
    """
    torch.set_num_threads(1)


def policy_kwargs(cfg: PPOConfig) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` for the shared or separate 64x64 architecture of ``cfg``."""
    common = {
        "activation_fn": ACTIVATIONS[cfg.activation],
        "log_std_init": cfg.log_std_init,
        "ortho_init": cfg.ortho_init,
    }
    if cfg.shared_network:
        return {
            **common,
            "features_extractor_class": SharedMlp,
            "features_extractor_kwargs": {
                "hidden_sizes": tuple(cfg.hidden_sizes),
                "activation": cfg.activation,
            },
            "net_arch": {"pi": [], "vf": []},
        }
    return {**common, "net_arch": {"pi": list(cfg.hidden_sizes), "vf": list(cfg.hidden_sizes)}}


def ppo_kwargs(cfg: PPOConfig, *, seed: int, tensorboard_log: str | None = None) -> dict[str, Any]:
    """The constructor arguments of a PPO agent (SB3's or ours) with every setting from ``cfg``.

    Args:
        cfg: PPO hyper-parameters.
        seed: Seed of torch, numpy and the env.
        tensorboard_log: Folder for TensorBoard files, or None.
    """
    return {
        "learning_rate": cfg.learning_rate,
        "n_steps": cfg.n_steps,
        "batch_size": cfg.batch_size,
        "n_epochs": cfg.n_epochs,
        "gamma": cfg.gamma,
        "gae_lambda": cfg.gae_lambda,
        "clip_range": cfg.clip_range,
        "ent_coef": cfg.ent_coef,
        "vf_coef": cfg.vf_coef,
        "max_grad_norm": cfg.max_grad_norm,
        "normalize_advantage": cfg.normalize_advantage,
        "policy_kwargs": policy_kwargs(cfg),
        "tensorboard_log": tensorboard_log,
        "device": cfg.device,
        "seed": seed,
        "verbose": 0,
    }


def agent_class(spaces: tuple[gym.Space, gym.Space], device: str = "cpu") -> type[PPO]:
    """The PPO class that trains on these (observation, action) spaces and ``device``.

    :class:`frarl.training.fast_ppo.FastPPO` (SB3's update at a fraction of its cost) where
    it runs: Box observations that are not images, Box actions (a diagonal Gaussian), the
    CPU. Anything else (Discrete or MultiDiscrete actions, images, a GPU) trains with SB3's
    own :class:`~stable_baselines3.PPO`, the update FastPPO computes, rather than being
    refused.
    """
    from stable_baselines3.common.preprocessing import is_image_space
    from stable_baselines3.common.utils import get_device

    obs, act = spaces
    box_obs = isinstance(obs, gym.spaces.Box) and not is_image_space(obs)
    on_cpu = get_device(device).type == "cpu"
    return FastPPO if box_obs and isinstance(act, gym.spaces.Box) and on_cpu else PPO


def make_ppo(cfg: PPOConfig, env: VecEnv, *, seed: int, tensorboard_log: str | None = None) -> PPO:
    """Build a PPO agent with every hyper-parameter taken from ``cfg`` (:func:`ppo_kwargs`).

    The agent is a :class:`frarl.training.fast_ppo.FastPPO` (SB3's PPO with SB3's update
    computed at a fraction of its cost) for every client (the car-following and generic
    trainers, RARL and FRARL alike), or SB3's PPO where FastPPO does not run
    (:func:`agent_class`).

    Args:
        cfg: PPO hyper-parameters.
        env: The (native batched) VecEnv it trains on.
        seed: Seed of torch, numpy and the env.
        tensorboard_log: Folder for TensorBoard files, or None.
    """
    use_one_torch_thread()
    cls = agent_class((env.observation_space, env.action_space), cfg.device)
    return cls("MlpPolicy", env, **ppo_kwargs(cfg, seed=seed, tensorboard_log=tensorboard_log))


def _pickled_overrides(
    cfg: PPOConfig, spaces: tuple[gym.Space, gym.Space], agent: type[PPO]
) -> dict[str, Any]:
    """What replaces each entry of a PPO zip's ``data`` that SB3 stores cloudpickled.

    Rebuilt from our config (schedules, architecture) and the env's (observation, action)
    spaces; None for the rollout state, which a resume restores from the checkpoint's own
    files.
    """
    obs_space, act_space = spaces
    return {
        "policy_class": agent.policy_aliases["MlpPolicy"],
        "policy_kwargs": policy_kwargs(cfg),
        "observation_space": obs_space,
        "action_space": act_space,
        "lr_schedule": ConstantSchedule(cfg.learning_rate),
        "learning_rate": cfg.learning_rate,
        "clip_range": cfg.clip_range,
        "clip_range_vf": None,
        "rollout_buffer_class": RolloutBuffer,
        "rollout_buffer_kwargs": {},
        "action_noise": None,
        "env": None,
        "_last_obs": None,
        "_last_episode_starts": None,
        "_last_original_obs": None,
        "ep_info_buffer": None,
        "ep_success_buffer": None,
    }


#: Plain JSON entries of the ``data`` of a PPO zip (numbers, strings, booleans, None).
PLAIN_ENTRIES = frozenset(
    {
        "verbose",
        "num_timesteps",
        "_total_timesteps",
        "_num_timesteps_at_start",
        "seed",
        "start_time",
        "tensorboard_log",
        "_episode_num",
        "use_sde",
        "sde_sample_freq",
        "_current_progress_remaining",
        "_stats_window_size",
        "_n_updates",
        "n_envs",
        "n_steps",
        "gamma",
        "gae_lambda",
        "ent_coef",
        "vf_coef",
        "max_grad_norm",
        "batch_size",
        "n_epochs",
        "normalize_advantage",
        "target_kl",
    }
)


#: What a missing, damaged or refused policy file raises while loading.
_BAD_FILE = (
    OSError,
    EOFError,
    KeyError,
    ValueError,
    RuntimeError,
    TypeError,
    zipfile.BadZipFile,
    pickle.UnpicklingError,
)


def _zip_entries(path: str) -> dict[str, Any]:
    """The ``data`` JSON of an SB3 zip, parsed as plain JSON (nothing is unpickled)."""
    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data").decode("utf-8"))
    if not isinstance(data, dict):
        raise ValueError("its 'data' entry is not a JSON object")
    return data


def _custom_objects(
    path: str, cfg: PPOConfig, spaces: tuple[gym.Space, gym.Space], agent: type[PPO]
) -> dict[str, Any]:
    """Replacements for every entry of ``path``'s data that SB3 would otherwise unpickle.

    Raises:
        ValueError: If the zip holds an entry we neither know as plain data nor replace.
    """
    overrides = _pickled_overrides(cfg, spaces, agent)
    for key, value in _zip_entries(path).items():
        pickled = isinstance(value, dict) and ":serialized:" in value
        if key in overrides:
            continue
        if pickled or key not in PLAIN_ENTRIES:
            raise ValueError(f"unexpected entry {key!r} in its data (frarl loads no pickles)")
        if not (value is None or isinstance(value, (bool, int, float, str))):
            raise ValueError(f"entry {key!r} is not a plain number or string")
    return overrides


def load_ppo(
    path: str | Path,
    cfg: PPOConfig,
    env: VecEnv | None,
    *,
    device: str = "cpu",
    spaces: tuple[gym.Space, gym.Space] | None = None,
) -> PPO:
    """Load a saved PPO agent (policy and Adam state) without unpickling anything from it.

    SB3's ``PPO.load`` would cloudpickle-load the zip's schedules, spaces, policy class and
    rollout state. Here every such entry is replaced (``custom_objects``) by what ``cfg`` and
    ``env`` rebuild, so only plain JSON and the tensors (``torch.load(weights_only=True)``)
    are read; a zip with any other entry is refused. Rollout state (``_last_obs``, episode
    buffers) comes back empty: a resume restores it from the checkpoint's own files.

    Args:
        path: An SB3 ``.zip`` (ours, or another PPO zip with the same architecture).
        cfg: The PPO config the agent was trained with (architecture, clip range, lr).
        env: The env to attach, or None for inference only (then ``spaces`` gives the
            observation and action spaces, e.g. those of one copy of the env).
        device: Torch device.
        spaces: The (observation, action) spaces when ``env`` is None.

    Raises:
        ConfigError: If the file is missing, damaged, not a PPO zip of ``cfg``'s architecture,
            or holds entries that would need unpickling.
    """
    use_one_torch_thread()
    if env is not None:
        spaces = (env.observation_space, env.action_space)
    if spaces is None:
        raise TypeError("load_ppo needs the env or its (observation, action) spaces")
    try:
        agent = agent_class(spaces, device)  # its policy class is the one the zip loads into
        custom = _custom_objects(str(path), cfg, spaces, agent)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # SB3's "could not deserialize" never applies here
            return agent.load(path, env=env, device=device, custom_objects=custom)
    except _BAD_FILE as exc:
        raise ConfigError(f"{path}: cannot load this policy: {_reason(exc)}") from None


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0][:300]}" if text else type(exc).__name__

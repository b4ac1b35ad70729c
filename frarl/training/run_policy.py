"""A run's saved policy file, checked before SB3 reads it, and a scenario env's spec and space.

:func:`check_policy_file` refuses an SB3 zip whose plain entries SB3 could not use as they
are (any run's); :func:`user_spec`, :func:`user_space`, :func:`make_user_env` and
:func:`evaluate_user_policy` are what a run on a scenario env (``env.id``) is tested with
(:class:`frarl.training.world.World`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.space import SearchSpace
from mtlfalsify.spec import Spec

#: The plain entries of an SB3 PPO zip's ``data`` (``frarl.training.ppo.PLAIN_ENTRIES``) and
#: the JSON types each may have; SB3 uses them as they are (buffer sizes, loop counts).
_INT, _NUMBER = (int,), (int, float)
PLAIN_TYPES: dict[str, tuple[type, ...]] = {
    "verbose": _INT,
    "num_timesteps": _INT,
    "_total_timesteps": _INT,
    "_num_timesteps_at_start": _INT,
    "seed": (int, type(None)),
    "start_time": _NUMBER,
    "tensorboard_log": (str, type(None)),
    "_episode_num": _INT,
    "use_sde": (bool,),
    "sde_sample_freq": _INT,
    "_current_progress_remaining": _NUMBER,
    "_stats_window_size": _INT,
    "_n_updates": _INT,
    "n_envs": _INT,
    "n_steps": _INT,
    "gamma": _NUMBER,
    "gae_lambda": _NUMBER,
    "ent_coef": _NUMBER,
    "vf_coef": _NUMBER,
    "max_grad_norm": _NUMBER,
    "batch_size": _INT,
    "n_epochs": _INT,
    "normalize_advantage": (bool,),
    "target_kl": (int, float, type(None)),
}
#: The most steps a rollout buffer (``n_steps * n_envs``) may hold: SB3 allocates it when a
#: policy loads, so an absurd size in a damaged zip would exhaust memory instead of failing.
MAX_ROLLOUT = 2**24
#: Entries that size something SB3 allocates or loops over: at least 1, at most MAX_ROLLOUT.
_SIZES = ("n_envs", "n_steps", "batch_size", "n_epochs", "_stats_window_size")


def _policy_data(path: Path) -> dict[str, Any]:
    import json
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data").decode("utf-8"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ConfigError(f"{path}: cannot load this policy: {type(exc).__name__}: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: cannot load this policy: its 'data' entry is not a JSON object")
    return data


def check_policy_file(path: str | Path) -> None:
    """Refuse an SB3 zip whose plain ``data`` entries SB3 could not use as they are.

    Each entry of :data:`PLAIN_TYPES` present must have its JSON type (``num_timesteps`` an
    integer, not ``"many"``), step counts must be >= 0 and sizes in [1, :data:`MAX_ROLLOUT`]
    with ``n_steps * n_envs`` at most :data:`MAX_ROLLOUT` (SB3 allocates the rollout buffer
    when loading). What the entries hold beyond that is :func:`~frarl.training.ppo.load_ppo`'s
    business (it refuses unknown and pickled entries).

    Raises:
        ConfigError: Naming the file and the entry.
    """
    import math

    path = Path(path)
    data = _policy_data(path)
    for key, types in PLAIN_TYPES.items():
        if key not in data:
            continue
        value = data[key]
        if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
            names = " or ".join("null" if t is type(None) else t.__name__ for t in types)
            raise ConfigError(f"{path}: entry {key!r} of its data must be {names}, got {value!r}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"{path}: entry {key!r} of its data is not finite ({value!r})")
    for key in ("num_timesteps", "_total_timesteps", "_num_timesteps_at_start", "_n_updates"):
        if key in data and not 0 <= data[key] < 2**63:
            raise ConfigError(f"{path}: entry {key!r} of its data must be >= 0, got {data[key]}")
    for key in _SIZES:
        if key in data and not 1 <= data[key] <= MAX_ROLLOUT:
            raise ConfigError(
                f"{path}: entry {key!r} of its data must be in [1, {MAX_ROLLOUT}], "
                f"got {data[key]} (the file is damaged)"
            )
    rollout = data.get("n_steps", 1) * data.get("n_envs", 1)
    if rollout > MAX_ROLLOUT:
        raise ConfigError(
            f"{path}: n_steps x n_envs of its data is {rollout}, more than the {MAX_ROLLOUT} "
            "steps a rollout buffer may hold (the file is damaged)"
        )


def user_space(cfg: Any, what: str) -> SearchSpace:
    """A user-env run's search space (``falsification.space``).

    Raises:
        ConfigError: If the config has none (``what`` says what needed it).
    """
    key = "falsification.space"
    if not cfg.falsification.space:
        raise ConfigError(f"{key}: is needed to {what} a run on env.id {cfg.env.id}")
    return SearchSpace.from_dict(cfg.falsification.space, key)


def user_spec(cfg: Any) -> Spec:
    """A user-env run's spec: ``falsification.spec`` (and ``spec_name``, as training used it).

    Raises:
        ConfigError: If the config names no spec file.
    """
    from frarl.callback import load_spec

    f = cfg.falsification
    if f.spec is None:
        raise ConfigError(f"falsification.spec: is needed to test a run on env.id {cfg.env.id}")
    return load_spec(str(f.spec), f.spec_name if f.spec_name != "safety" else None)


def make_user_env(cfg: Any) -> Any:
    """A function building one copy of a user-env run's env (``env.id``, ``env.kwargs``)."""
    import gymnasium as gym

    kwargs = dict(cfg.env.kwargs)
    return lambda: gym.make(cfg.env.id, **kwargs)


def evaluate_user_policy(cfg: Any, model: Any, n: int | None = None) -> dict[str, Any]:
    """A user-env run's deterministic policy on a fixed set of scenarios from its search space.

    ``n`` (default ``evaluation.n_scenarios``) points drawn uniformly from the unit box of
    ``falsification.space`` with ``evaluation.seed`` (the same set on every call), each
    simulated over the space's horizon by :class:`frarl.gym_loop.GymClosedLoop`, and scored
    with the spec's robustness (eq. 3; < 0 is a violation).

    Returns:
        n_episodes, violation_rate, the robustness' mean, median and min, and mean_return
        (the env's rewards summed over the horizon).

    Raises:
        ConfigError: If the config has no spec or search space.
    """
    import numpy as np

    from frarl.gym_loop import GymClosedLoop
    from frarl.policy import deterministic_policy

    spec, space = user_spec(cfg), user_space(cfg, "evaluate")
    n = cfg.evaluation.n_scenarios if n is None else n
    points = np.random.default_rng(cfg.evaluation.seed).random((n, space.dim))
    x0, inputs = space.decode(points)
    system = GymClosedLoop(make_user_env(cfg), deterministic_policy(model), seed=cfg.seed)
    rho = np.asarray(spec.robustness(system.simulate(x0, inputs, space.times)), dtype=float)
    return {
        "n_episodes": int(n),
        "scenarios": f"{n} from falsification.space (evaluation.seed {cfg.evaluation.seed})",
        "spec": spec.name,
        "violation_rate": float(np.mean(rho < 0)),
        "mean_robustness": float(np.mean(rho)),
        "median_robustness": float(np.median(rho)),
        "min_robustness": float(np.min(rho)),
        "mean_return": float(np.mean(system.returns)),
    }

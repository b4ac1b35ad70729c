"""Which ``env.kwargs`` a run's env accepts: refused by name when the config loads.

``env.kwargs`` are the keyword arguments of ``gymnasium.make(env.id, ...)``, so they mean
something only for a user env (``env.id``). A car-following run (no ``env.id``) builds its
env from the keys of ``env`` itself, and would silently ignore them: there, any key is an
error naming the ``env`` keys, with the closest one. For ``env.id``, the keywords are those of
``gymnasium.make`` and of the registered entry point's signature (unless it takes
``**kwargs``); a ``module:Env-v0`` id is checked only when its module is imported to make the
env (:func:`frarl.training.world.user_vec_env`), never while a config loads.

>>> kwargs_problem("frarl/Pendulum-v0", {"max_torq": 2.0}, import_modules=False)[0]
'max_torq'
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Mapping, Sequence
from typing import Any

from mtlfalsify.errors import did_you_mean

#: Keywords ``gymnasium.make`` itself takes (besides the id); the rest go to the env.
MAKE_KEYWORDS = ("disable_env_checker", "max_episode_steps")


def car_following_kwargs_problem(
    kwargs: Mapping[Any, Any], env_keys: Sequence[str]
) -> tuple[str, str] | None:
    """``(name, message)`` for the first of a car-following run's ``env.kwargs``, or None.

    Args:
        kwargs: The config's ``env.kwargs``.
        env_keys: The keys of the ``env`` section that set the car-following env.
    """
    for name in kwargs:
        shown = str(name)
        return shown, (
            "a car-following run takes no env.kwargs (they go to gymnasium.make of a user "
            f"env, env.id); its env is set by the keys of env: {', '.join(env_keys)}"
            f"{did_you_mean(shown, env_keys)}"
        )
    return None


def accepted_kwargs(env_id: str, *, import_modules: bool) -> tuple[str, ...] | None:
    """The keywords ``gymnasium.make(env_id, ...)`` accepts, or None if any (or unknown).

    None when gymnasium is missing, the id is not registered (``gymnasium.make`` reports
    that where the env is made), the entry point cannot be inspected or takes ``**kwargs``,
    or the id is ``module:Env-v0`` and ``import_modules`` is False.
    """
    try:
        import gymnasium
        from gymnasium.envs.registration import load_env_creator
    except ImportError:
        return None
    if ":" in env_id:
        if not import_modules:
            return None
        module, _, env_id = env_id.partition(":")
        try:
            importlib.import_module(module)
        except Exception:  # gymnasium.make reports it where the env is made
            return None
    try:
        creator = gymnasium.spec(env_id).entry_point
        if isinstance(creator, str):
            creator = load_env_creator(creator)
        parameters = inspect.signature(creator).parameters.values()
    except Exception:  # unknown id, failing import: gymnasium.make's errors
        return None
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters):
        return None
    takes = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    return tuple(sorted({p.name for p in parameters if p.kind in takes} | set(MAKE_KEYWORDS)))


def kwargs_problem(
    env_id: str, kwargs: Mapping[Any, Any], *, import_modules: bool
) -> tuple[str, str] | None:
    """``(name, message)`` for the first of ``kwargs`` that ``env_id`` does not take, or None."""
    if not kwargs:
        return None
    accepted = accepted_kwargs(env_id, import_modules=import_modules)
    if accepted is None:
        return None
    for name in kwargs:
        if name not in accepted:
            shown = str(name)
            return shown, (
                f"is not a keyword of {env_id} (it takes {', '.join(accepted)})"
                f"{did_you_mean(shown, accepted)}"
            )
    return None

"""``check_scenario_env``: does an env, a search space and a spec make a FRARL problem?

In the spirit of gymnasium's ``check_env`` and SB3's ``env_checker``, but for the
scenario-env protocol (:mod:`frarl.scenario_env`) and with the closed loop FRARL really
falsifies: :class:`frarl.FrarlCallback` runs it when ``learn`` starts, so a misfit shows
before the first step instead of as a ``KeyError`` from inside the env thousands of steps
later. For every search space it simulates one candidate (drawn with ``seed``) and checks,
in this order:

1. **spaces**: the policy's observation and action spaces are the training env's, and the
   falsifier's env copies (``env_fn``, or ``gymnasium.make`` of the registered id) observe
   and act in the spaces of the training envs, under the same gymnasium wrappers (apart from
   ``ScenarioWrapper``, ``Monitor``, ``TimeLimit``, ``OrderEnforcing``, ``PassiveEnvChecker``,
   ``RecordEpisodeStatistics``, which leave the closed loop alone);
2. **step**: the env's ``dt`` attribute (where it has one, as gymnasium's MuJoCo and
   classic-control envs do) equals the space's sampling step, which must be uniform;
3. **names**: the env reads every name of the space from ``options["scenario"]`` during one
   episode (reset and steps; a batched ``closed_loop_system`` from its ``x0`` and ``inputs``),
   and looks up no name the space lacks (the ``KeyError`` is reported with the space's names);
4. **signals**: the closed loop's trace has every signal the spec reads, finite everywhere;
5. **replay**: simulating the same candidate again gives the same trace, sample for sample
   (the falsifier's counterexample must replay in training);
6. **training reset**: the first training env, reset with the candidate in
   ``options["scenario"]`` and again through its ``set_scenario_pool`` hook (as training
   plays a pooled counterexample), starts with the signals the closed loop starts with: a
   deep copy of a ``DummyVecEnv``'s first env (skipped when it cannot be copied), or a
   ``SubprocVecEnv``'s sub-env 0 itself through ``env_method`` (its envs live in other
   processes, so there is nothing to copy: the check leaves it in that episode with no pool,
   and :class:`frarl.FrarlCallback` resets the training envs again before step 0).

Each misfit raises :class:`ScenarioEnvError` with a sentence that names the fix.

>>> import frarl
>>> from frarl.examples import pendulum
>>> frarl.check_scenario_env("frarl/Pendulum-v0", pendulum.search_space(), pendulum.SPEC_PATH)
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import SubprocVecEnv, VecEnv

from frarl.gym_loop import (
    GymClosedLoop,
    as_vec_env,
    closed_loop_of,
    model_closed_loop,
    unwrap_vec_env,
)
from frarl.scenario_env import POOL_HOOK, scenario_row
from mtlfalsify.errors import ConfigError, TraceError
from mtlfalsify.falsify.space import SearchSpace
from mtlfalsify.trace import Trace

#: Gymnasium wrappers that leave the closed loop alone (bookkeeping, episode limits).
PASSIVE_WRAPPERS = frozenset(
    {
        "ScenarioWrapper",
        "Monitor",
        "TimeLimit",
        "OrderEnforcing",
        "PassiveEnvChecker",
        "RecordEpisodeStatistics",
    }
)


class ScenarioEnvError(ConfigError):
    """A scenario env, its search space, its spec and its policy do not fit together."""


class ReadLog(dict[str, Any]):
    """A scenario dict that records which names the env read (``[]``, ``get``, copies).

    Iterating or testing membership reads nothing; copying it (``dict(s)``, ``{**s}``) reads
    every name, so an env that copies its scenario is never accused of ignoring a name.
    """

    def __init__(self, data: Mapping[str, Any], read: set[str]) -> None:
        super().__init__(data)
        self.read = read

    def __getitem__(self, key: Any) -> Any:
        self.read.add(key)
        return super().__getitem__(key)

    def get(self, key: Any, default: Any = None) -> Any:
        """``dict.get``, recording ``key``."""
        self.read.add(key)
        return super().get(key, default)

    def __iter__(self) -> Iterator[Any]:
        # overriding __iter__ makes dict(self) and {**self} go through __getitem__
        return iter(list(super().keys()))

    def items(self) -> Any:
        """``dict.items``, recording every name."""
        self.read.update(self.keys())
        return super().items()

    def values(self) -> Any:
        """``dict.values``, recording every name."""
        self.read.update(self.keys())
        return super().values()

    def copy(self) -> dict[str, Any]:
        """A plain copy, recording every name."""
        self.read.update(self.keys())
        return dict(super().items())

    def pop(self, key: Any, *default: Any) -> Any:
        """``dict.pop``, recording ``key``."""
        self.read.add(key)
        return super().pop(key, *default)


def idle_policy(action_space: gym.Space[Any]) -> Callable[[Any], np.ndarray]:
    """A batched policy that always takes one fixed action, for checking an env without a model.

    The action is 0 clipped into a Box, a Discrete space's first element, or one seeded
    sample of any other space.
    """
    if isinstance(action_space, gym.spaces.Box):
        action = np.clip(np.zeros(action_space.shape), action_space.low, action_space.high)
        action = action.astype(action_space.dtype)
    elif isinstance(action_space, gym.spaces.Discrete):
        action = np.asarray(action_space.start)
    else:
        action_space.seed(0)
        action = np.asarray(action_space.sample())

    def act(obs: Any) -> np.ndarray:
        n = len(next(iter(obs.values()))) if isinstance(obs, Mapping) else len(obs)
        return np.repeat(action[None], n, axis=0)

    return act


def check_scenario_env(
    env: Any,
    space: SearchSpace | Mapping[str, Any] | Sequence[SearchSpace | Mapping[str, Any]],
    spec: Any,
    *,
    model: Any = None,
    env_fn: Callable[[], gym.Env] | None = None,
    spec_name: str | None = None,
    seed: int = 0,
    reset_remote_env: bool = True,
) -> None:
    """Check that ``env``, ``space`` and ``spec`` make a falsification problem (module doc).

    Args:
        env: The training envs (an SB3 VecEnv, with their wrappers), one scenario env, or a
            registered env id.
        space: A search space (or its config mapping), or a sequence of them.
        spec: The spec (a :class:`mtlfalsify.Spec` or a ``.mtl`` path), or None to skip
            check 4 (RARL trains without one).
        model: The SB3 model to simulate (default: a policy holding one fixed action).
        env_fn: Builds one scenario env for the closed loop, as for :class:`FrarlCallback`.
        spec_name: The spec inside the file when ``spec`` is a path.
        seed: Draws the candidate of each space.
        reset_remote_env: Whether check 6 may reset sub-env 0 of a VecEnv whose envs live in
            other processes (a ``SubprocVecEnv``), which leaves it in the checked episode:
            reset the VecEnv before stepping it. False skips check 6 there with a warning.

    Raises:
        ScenarioEnvError: On the first misfit, with a sentence naming the fix.
        ConfigError: If the closed loop cannot be built at all.
    """
    from frarl.callback import load_spec, search_spaces

    spec = load_spec(spec, spec_name)
    venv, make_env = as_vec_env(env, env_fn)
    if model is not None:
        _check_policy_spaces(model, venv)
        system = model_closed_loop(model, venv, make_env)
    else:
        system = closed_loop_of(venv, idle_policy(venv.action_space), make_env)
    copies = system.make_env if isinstance(system, GymClosedLoop) else None
    if copies is not None:
        _check_copies(copies, venv, env_fn)
    rng = np.random.default_rng(seed)
    spaces = search_spaces(space)
    for index, one in enumerate(spaces):
        label = "the search space" if len(spaces) == 1 else f"search space {index}"
        x0, inputs = one.decode(rng.random((1, one.dim)))
        if copies is not None:
            _check_step(copies, one, label)
            _check_names_read(copies, venv.action_space, x0, inputs, one, label)
        else:
            _check_names_read_batched(system, x0, inputs, one, label)
        first = _simulate(system, x0, inputs, one, label)
        _check_signals(first, spec, label)
        _check_replay(first, _simulate(system, x0, inputs, one, label), label)
        if copies is not None:
            _check_training_reset(
                venv, first, {**x0, **inputs}, label, system.seed, reset_remote_env
            )


def scenario_names(space: SearchSpace) -> list[str]:
    """The names a scenario of ``space`` holds: its initial states, then its inputs."""
    return [*space.initial, *space.inputs]


def _name(env: Any) -> str:
    return type(getattr(env, "unwrapped", env)).__name__


def _check_policy_spaces(model: Any, venv: VecEnv) -> None:
    for what in ("observation", "action"):
        ours = getattr(model, f"{what}_space", None)
        theirs = getattr(venv, f"{what}_space")
        if ours is not None and ours != theirs:
            raise ScenarioEnvError(
                f"the policy's {what} space is {ours} but the env's is {theirs}: check the "
                "policy on the env it was trained on (with the same wrappers)"
            )


def _wrappers(env: gym.Env) -> list[str]:
    """The class names of ``env``'s gymnasium wrappers that may change the closed loop."""
    names = []
    while isinstance(env, gym.Wrapper):
        if type(env).__name__ not in PASSIVE_WRAPPERS:
            names.append(type(env).__name__)
        env = env.env
    return names


def _check_copies(copies: Callable[[], gym.Env], venv: VecEnv, env_fn: Any) -> None:
    """The falsifier's env copies act and observe like the training envs (check 1)."""
    how = "env_fn" if env_fn is not None else "gymnasium.make of the training env's id"
    copy_ = copies()
    try:
        base = unwrap_vec_env(venv)
        for what in ("observation", "action"):
            ours, theirs = getattr(copy_, f"{what}_space"), getattr(base, f"{what}_space")
            if ours != theirs:
                raise ScenarioEnvError(
                    f"the falsifier's env copies ({how}) have the {what} space {ours}, the "
                    f"training envs {theirs}: pass env_fn= building the env the policy trains "
                    "on"
                )
        envs = getattr(base, "envs", None)
        if envs:
            trained, copied = _wrappers(envs[0]), _wrappers(copy_)
            if trained != copied:
                raise ScenarioEnvError(
                    f"the training envs are wrapped in {trained or 'nothing'} but the "
                    f"falsifier's env copies ({how}) in {copied or 'nothing'}, so the "
                    "falsifier would test the policy in another closed loop: pass env_fn= "
                    "building the env with the training envs' wrappers"
                )
    finally:
        copy_.close()


def _uniform_dt(space: SearchSpace, label: str) -> float:
    steps = np.diff(space.times)
    if steps.size == 0 or not np.allclose(steps, steps[0], rtol=1e-9, atol=1e-12):
        raise ScenarioEnvError(
            f"{label} samples its inputs at uneven times, but step k of a scenario env applies "
            "sample k: give the space a dt"
        )
    return float(steps[0])


def _check_step(copies: Callable[[], gym.Env], space: SearchSpace, label: str) -> None:
    """The env's step equals the space's sampling step (check 2)."""
    dt = _uniform_dt(space, label)
    env = copies()
    try:
        ours = getattr(env.unwrapped, "dt", None)
    finally:
        env.close()
    if isinstance(ours, (int, float)) and not np.isclose(float(ours), dt, rtol=1e-9, atol=0):
        raise ScenarioEnvError(
            f"{_name(env)} steps dt = {ours} s but {label} samples its inputs every {dt} s, "
            f"and step k applies sample k: make the space's dt {ours} (or the env's {dt})"
        )


def _raised(exc: Exception, who: str, names: list[str], label: str) -> ScenarioEnvError:
    if isinstance(exc, KeyError):
        key = exc.args[0] if exc.args else "?"
        return ScenarioEnvError(
            f"{who} looked up {key!r} in the scenario, which {label} does not have (its names: "
            f"{names}): name the space's initial states and inputs as the env reads them"
        )
    return ScenarioEnvError(
        f"{who} raised {type(exc).__name__} ({exc}) on a scenario of {label} (names: {names}): "
        "make the env accept the names, shapes and values the space decodes"
    )


def _unread(read: set[str], names: list[str], who: str, label: str) -> None:
    unread = sorted(set(names) - read)
    if unread:
        raise ScenarioEnvError(
            f"{who} never read {unread} from its scenario (it read {sorted(set(names) & read)}"
            f"), so the falsifier would search over names the env ignores: rename them in "
            f"{label} to names the env reads, or drop them"
        )


def _check_names_read(
    copies: Callable[[], gym.Env],
    action_space: gym.Space[Any],
    x0: Mapping[str, np.ndarray],
    inputs: Mapping[str, np.ndarray],
    space: SearchSpace,
    label: str,
) -> None:
    """One episode of an env copy reads every name and looks up no other (check 3)."""
    names = scenario_names(space)
    read: set[str] = set()
    scenario = ReadLog(scenario_row({**x0, **inputs}, 0), read)
    env = copies()
    who = f"{_name(env)}.reset(options={{'scenario': ...}})"
    act = idle_policy(action_space)
    try:
        obs, _ = env.reset(seed=0, options={"scenario": scenario})
        who = f"{_name(env)}.step"
        for _ in range(space.times.size - 1):
            obs, _, terminated, truncated, _ = env.step(act([obs])[0])
            if terminated or truncated:
                break
    except ScenarioEnvError:
        raise
    except Exception as exc:
        raise _raised(exc, who, names, label) from exc
    finally:
        env.close()
    _unread(read, names, _name(env), label)


def _check_names_read_batched(
    system: Any,
    x0: Mapping[str, np.ndarray],
    inputs: Mapping[str, np.ndarray],
    space: SearchSpace,
    label: str,
) -> None:
    """The batched closed loop reads every name of x0 and inputs (check 3)."""
    read: set[str] = set()
    who = f"{type(system).__name__}.simulate"
    try:
        system.simulate(ReadLog(x0, read), ReadLog(inputs, read), space.times)
    except Exception as exc:
        raise _raised(exc, who, scenario_names(space), label) from exc
    _unread(read, scenario_names(space), who, label)


def _simulate(
    system: Any,
    x0: Mapping[str, np.ndarray],
    inputs: Mapping[str, np.ndarray],
    space: Any,
    label: str,
) -> Trace:
    try:
        trace: Trace = system.simulate(x0, inputs, space.times)
    except TraceError as exc:
        raise ScenarioEnvError(
            f"the closed loop's trace of a candidate of {label} is not a valid trace ({exc}): "
            "info['signals'] must hold finite floats, under the same names at every sample"
        ) from exc
    except ConfigError:
        raise
    except Exception as exc:
        raise ScenarioEnvError(
            f"simulating a candidate of {label} in the closed loop raised "
            f"{type(exc).__name__}: {exc}"
        ) from exc
    return trace


def _check_signals(trace: Trace, spec: Any, label: str) -> None:
    """Every signal the spec reads is in the trace (check 4; :class:`Trace` made it finite)."""
    wanted = sorted(getattr(spec, "signals", ()))
    missing = [name for name in wanted if name not in trace.names]
    if missing:
        raise ScenarioEnvError(
            f"the spec reads {missing}, which the env does not report in info['signals'] (it "
            f"reports {list(trace.names)}): add them to info['signals'] at reset and after "
            "every step"
        )


def _check_replay(first: Trace, again: Trace, label: str) -> None:
    """The same candidate simulated twice gives the same trace (check 5)."""
    for name in first.names:
        a, b = np.asarray(first[name]), np.asarray(again[name])
        if not np.array_equal(a, b, equal_nan=True):
            k = int(np.flatnonzero(~((a == b) | (np.isnan(a) & np.isnan(b))).reshape(-1))[0])
            raise ScenarioEnvError(
                f"the env does not replay a scenario: two simulations of one candidate of "
                f"{label} differ in {name!r} from t = {first.times[k % a.shape[-1]]} s; draw "
                "the env's randomness from self.np_random after super().reset(seed=seed) so a "
                "counterexample replays in training"
            )


def in_other_processes(venv: VecEnv) -> bool:
    """Whether ``venv`` is (wraps) a ``SubprocVecEnv``, whose envs live in other processes."""
    return isinstance(unwrap_vec_env(venv), SubprocVecEnv)


Start = Callable[[], tuple[Any, dict[str, Any]]]


def _local_starts(
    env: gym.Env, row: Mapping[str, Any], pool: Mapping[str, np.ndarray], seed: int
) -> dict[str, Start]:
    """The two ways a training env in this process starts a scenario (check 6)."""
    starts: dict[str, Start] = {
        "options['scenario']": lambda: env.reset(seed=seed, options={"scenario": row})
    }
    try:
        hook = env.get_wrapper_attr(POOL_HOOK)
    except AttributeError:
        return starts

    def pooled() -> tuple[Any, dict[str, Any]]:
        hook(pool, 1.0)
        return env.reset(seed=seed)

    starts[POOL_HOOK] = pooled
    return starts


def _remote_starts(
    base: VecEnv, row: Mapping[str, Any], pool: Mapping[str, np.ndarray], seed: int
) -> dict[str, Start]:
    """The same starts on sub-env 0 of a VecEnv in other processes, through ``env_method``.

    The pooled start sets the pool back to none afterwards, so the env plays its own
    scenarios until FRARL's callback hands it the real pool.
    """

    def reset(**kwargs: Any) -> tuple[Any, dict[str, Any]]:
        result: tuple[Any, dict[str, Any]] = base.env_method("reset", indices=[0], **kwargs)[0]
        return result

    starts: dict[str, Start] = {
        "options['scenario']": lambda: reset(seed=seed, options={"scenario": dict(row)})
    }
    if not base.has_attr(POOL_HOOK):
        return starts

    def pooled() -> tuple[Any, dict[str, Any]]:
        base.env_method(POOL_HOOK, dict(pool), 1.0, indices=[0])
        try:
            return reset(seed=seed)
        finally:
            base.env_method(POOL_HOOK, None, indices=[0])

    starts[POOL_HOOK] = pooled
    return starts


def _check_training_reset(
    venv: VecEnv,
    trace: Trace,
    scenario: Mapping[str, np.ndarray],
    label: str,
    seed: int,
    reset_remote_env: bool,
) -> None:
    """The first training env starts the candidate as the closed loop does (check 6).

    A ``DummyVecEnv``'s first env is deep-copied and the copy reset; a ``SubprocVecEnv``'s
    envs live in other processes and there is nothing to copy here, so its sub-env 0 itself
    is reset through ``env_method`` (with ``reset_remote_env``; the check is skipped with a
    warning otherwise) and left in that episode: reset the VecEnv before stepping it. Any
    other VecEnv without ``envs`` here is not reset (its ``env_method`` may not reach a
    gymnasium env's ``reset``).
    """
    base = unwrap_vec_env(venv)
    row = scenario_row(scenario, 0)
    pool = {k: np.asarray(v)[:1] for k, v in scenario.items()}
    twin = None
    if in_other_processes(venv):
        if not reset_remote_env:
            warnings.warn(
                f"check 6 (training reset) skipped: the envs of the {type(base).__name__} "
                "live in other processes and were not to be reset; it ran when training "
                "started",
                stacklevel=3,
            )
            return
        starts = _remote_starts(base, row, pool, seed)
    elif not getattr(base, "envs", None):
        return  # another VecEnv without envs here (a batched one): nothing to reset safely
    else:
        try:
            twin = copy.deepcopy(base.envs[0])  # type: ignore[attr-defined]
        except Exception:  # an env holding a window, a socket, ...: the check is skipped
            return
        starts = _local_starts(twin, row, pool, seed)
    try:
        for how, start in starts.items():
            try:
                _, info = start()
            except Exception as exc:
                who = f"the training env's reset (through {how})"
                raise _raised(exc, who, list(row), label) from exc
            signals = info.get("signals") or {}
            for name in trace.names:
                ours, theirs = float(trace[name][0, 0]), signals.get(name)
                if theirs is None or not np.isclose(float(theirs), ours, rtol=1e-9, atol=1e-12):
                    raise ScenarioEnvError(
                        f"the training env starts a scenario of {label} (through {how}) with "
                        f"{name} = {theirs}, the falsifier's closed loop with {ours}: the "
                        "loop's env copies must be the training env (pass env_fn= building "
                        "it) and it must play the scenario it is given"
                    )
    finally:
        if twin is not None:
            twin.close()

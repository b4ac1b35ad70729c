"""``FrarlCallback``: FRARL (Algorithm 1) for any SB3 algorithm on any scenario env.

Pass it to ``learn``::

    model = PPO("MlpPolicy", make_vec_env("frarl/Pendulum-v0", 8, wrapper_class=ScenarioWrapper))
    model.learn(200_000, callback=FrarlCallback("pendulum.mtl", space, warmup_steps=50_000))

At a rollout boundary (SB3's ``on_rollout_start``, i.e. after the previous update) past the
warm-up (the first boundary with ``t > warmup_steps``, then every ``every_iterations``
iterations of an on-policy algorithm, or the first boundary past each further
``every_steps`` steps, for any algorithm: an off-policy one such as SAC collects a rollout
every ``train_freq`` steps), it falsifies the current *deterministic* policy in closed loop
(:func:`frarl.gym_loop.closed_loop_of`), adds the verified counterexamples to its pool
(:mod:`frarl.counterexamples`), and tells every training env to draw its next scenarios from
the pool with probability ``mixing_ratio`` (``env_method("set_scenario_pool", ...)``: a
:class:`frarl.ScenarioWrapper`, or a VecEnv such as the car-following one that implements it).
Each round logs ``falsifier/*`` keys to the model's logger (tensorboard / csv).

Issue 12's options (all off by default, which is Algorithm 1): several search spaces attacked
in turn (``space`` a sequence: round r uses ``space[r % len(space)]``), and prioritised replay
with perturbations of the worst counterexamples (``replay_worst``, ``perturbations``:
:mod:`frarl.replay`). Issue 26's portfolio adversary: ``method`` a list of falsifiers and a
``schedule`` over them (:mod:`frarl.portfolio`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv

from frarl.counterexamples import CounterexamplePool, collect_counterexamples
from frarl.gym_loop import model_closed_loop, torch_threads
from frarl.portfolio import Portfolio, members
from frarl.replay import replay_set, space_bounds
from frarl.scenario_env import POOL_HOOK
from mtlfalsify.errors import ConfigError, MtlError
from mtlfalsify.falsify.space import SearchSpace


def load_spec(spec: Any, name: str | None = None) -> Any:
    """A spec object as given, or the spec ``name`` (default: the only/first one) of a file."""
    if isinstance(spec, (str, Path)):
        from mtlfalsify.spec import load

        return load(str(spec), name=name) if name else load(str(spec))
    return spec


#: A search space as FrarlCallback takes it: the object, or the plain data a config holds.
SpaceLike = SearchSpace | Mapping[str, Any]


def search_spaces(space: SpaceLike | Sequence[SpaceLike]) -> list[SearchSpace]:
    """One search space or a sequence of them, as a non-empty list of SearchSpace objects.

    A mapping is a space as a YAML config writes it (``frarl train``'s
    ``falsification.space``, an RL-Zoo or Hydra callback config): ``initial: {name: [lo,
    hi]}``, ``inputs: {name: {bounds: [lo, hi], control_points: k, interpolation: pchip,
    min_dwell: d}}``, ``horizon`` and ``dt``
    (:meth:`mtlfalsify.SearchSpace.from_dict`).

    >>> [s.dim for s in search_spaces({"initial": {"x0": [-1, 1]}, "horizon": 1, "dt": 0.5})]
    [1]

    Raises:
        ConfigError: If there is none, or an entry is neither a space nor such a mapping
            (naming the entry and its bad key).
    """
    if isinstance(space, (SearchSpace, Mapping)):
        entries: list[Any] = [space]
    elif isinstance(space, Sequence) and not isinstance(space, (str, bytes)):
        entries = list(space)
    else:
        raise ConfigError(
            "space must be a SearchSpace, a mapping with initial, inputs, horizon and dt, or "
            f"a list of them; got {type(space).__name__}"
        )
    if not entries:
        raise ConfigError("FrarlCallback needs at least one search space")
    spaces = []
    for index, entry in enumerate(entries):
        key = "space" if len(entries) == 1 else f"space[{index}]"
        if isinstance(entry, Mapping):
            entry = SearchSpace.from_dict(entry, key)
        if not isinstance(entry, SearchSpace):
            raise ConfigError(
                f"{key}: a search space must be an mtlfalsify SearchSpace or a mapping with "
                f"initial, inputs, horizon and dt; got {type(entry).__name__}"
            )
        spaces.append(entry)
    return spaces


class FrarlCallback(BaseCallback):
    """Falsification-based adversarial training as an SB3 callback (paper, Algorithm 1).

    Args:
        spec: The safety spec (a :class:`mtlfalsify.Spec` or a ``.mtl`` path) over the
            signals the env reports in ``info["signals"]``.
        space: The falsifier's search space: the scenario names the env accepts; or a
            sequence of spaces over the same names, attacked in turn round by round. Each
            may be given as plain data, as a YAML config writes it (:func:`search_spaces`).
        every_iterations: Falsify every this many iterations (rollouts) past the warm-up, for
            an on-policy algorithm (paper: 10, the default when ``every_steps`` is not given).
        every_steps: Falsify at the first rollout boundary past ``warmup_steps`` and then past
            each ``warmup_steps + k * every_steps``: the schedule for an off-policy algorithm
            (which needs it), or in steps for any other.
        n_scenarios: Counterexamples to collect per round (paper: 10).
        warmup_steps: t_f: no falsification until ``t > warmup_steps``.
        method: mtlfalsify falsifier name; or a *portfolio*, a list of names and mappings
            ``{"name": "cma", "options": {...}}`` (:func:`frarl.portfolio.members`), attacked
            by ``schedule``.
        schedule: Which falsifiers of a portfolio attack at each round: ``"round-robin"``
            (one per round, in turn), ``"bandit"`` (one per round, Thompson sampling on
            "found a counterexample", seeded by ``seed``) or ``"all"`` (each with its whole
            budget) (:mod:`frarl.portfolio`).
        budget: Simulations per falsifier run.
        max_runs: Falsifier runs per round at most.
        mixing_ratio: Probability that a training episode plays a pooled counterexample.
        pool_size: Most recent counterexamples kept.
        seed: Base falsifier seed (round r, run j: ``seed + 1000 r + j``).
        options: Falsifier constructor options (of a single ``method``).
        env_fn: Builds one scenario env for closed-loop falsification when the training env
            offers no batched ``closed_loop_system`` and is not a registered gymnasium id.
        spec_name: Spec inside the file when ``spec`` is a path.
        log_csv: Also append one row per round to this CSV file.
        verbose: SB3 verbosity; 1 prints a line per round (step, counterexamples found and
            verified, pool size, min robustness, simulations, wall time).
        replay_worst: Play the pool's this many lowest-robustness counterexamples twice as
            often (0: uniform).
        perturbations: Also play this many random neighbours of the worst counterexamples.
        perturbation_scale: A neighbour's standard deviation, as a fraction of each range.
        certify_rounds: The falsification *certificate* (issue 12): stop training once this
            many consecutive rounds found no counterexample, each within its whole budget
            (``max_runs`` runs of ``budget`` simulations); 0 (default) never stops. Every
            (falsifier, space) pair must also have come back clean within the streak: with
            several spaces every space, with a portfolio every falsifier on every space
            (:mod:`frarl.portfolio`).
            :attr:`certified_step` says when it fired.
        certify_min_steps: The certificate ends training only at a round at or after this
            many steps (its clean streak is counted from the start all the same); 0 (default):
            at any round. A policy that passes the certificate's first rounds has not trained
            at all, and the certificate bounds only what the falsifier's budget finds.
    """

    def __init__(
        self,
        spec: Any,
        space: SpaceLike | Sequence[SpaceLike],
        *,
        every_iterations: int | None = None,
        every_steps: int | None = None,
        n_scenarios: int = 10,
        warmup_steps: int = 0,
        method: str | Sequence[str | Mapping[str, Any]] = "cross-entropy",
        schedule: str = "round-robin",
        budget: int = 500,
        max_runs: int = 20,
        mixing_ratio: float = 1.0,
        pool_size: int = 10,
        seed: int = 0,
        options: dict[str, Any] | None = None,
        env_fn: Any = None,
        spec_name: str | None = None,
        log_csv: str | Path | None = None,
        verbose: int = 0,
        replay_worst: int = 0,
        perturbations: int = 0,
        perturbation_scale: float = 0.05,
        certify_rounds: int = 0,
        certify_min_steps: int = 0,
    ) -> None:
        super().__init__(verbose)
        for name, value in (("every_iterations", every_iterations), ("every_steps", every_steps)):
            if value is not None and (not isinstance(value, (int, np.integer)) or value < 1):
                raise ConfigError(f"{name} must be a positive integer, got {value!r}")
        if every_iterations is not None and every_steps is not None:
            raise ConfigError(
                "give every_iterations (rollouts, on-policy algorithms) or every_steps "
                "(environment steps), not both"
            )
        if n_scenarios < 1 or warmup_steps < 0:
            raise ConfigError("n_scenarios must be >= 1, warmup_steps >= 0")
        if not 0.0 <= mixing_ratio <= 1.0:
            raise ConfigError(f"mixing_ratio must be in [0, 1], got {mixing_ratio}")
        if replay_worst < 0 or perturbations < 0 or not 0.0 <= perturbation_scale <= 1.0:
            raise ConfigError(
                "replay_worst and perturbations must be >= 0, perturbation_scale in [0, 1]"
            )
        if certify_rounds < 0 or certify_min_steps < 0:
            raise ConfigError(
                "certify_rounds and certify_min_steps must be >= 0, got "
                f"{certify_rounds} and {certify_min_steps}"
            )
        self.spec = load_spec(spec, spec_name)
        self.spaces = search_spaces(space)
        self.space = self.spaces[0]
        self.replay_worst, self.perturbations = replay_worst, perturbations
        self.perturbation_scale = perturbation_scale
        self.iterations_given = every_iterations is not None
        self.every_iterations = 10 if every_iterations is None else int(every_iterations)
        self.every_steps = None if every_steps is None else int(every_steps)
        self.n_scenarios = n_scenarios
        self.warmup_steps, self.method, self.budget = warmup_steps, method, budget
        self.max_runs, self.mixing_ratio, self.seed = max_runs, mixing_ratio, seed
        self.options, self.env_fn = options, env_fn
        self.portfolio = Portfolio(
            members(method, options, lookup=False),
            schedule,
            seed=seed,
            certify_rounds=certify_rounds,
            spaces=len(self.spaces),
        )
        self.log_csv = None if log_csv is None else Path(log_csv)
        self.pool = CounterexamplePool(pool_size)
        self.rounds = 0
        self.last_step = -1
        self.history: list[dict[str, Any]] = []
        self.certify_rounds, self.certify_min_steps = certify_rounds, certify_min_steps
        self.clean_rounds = 0  # consecutive rounds without a counterexample, up to now
        self.certified_step: int | None = None

    # -- schedule --------------------------------------------------------------------------
    def rollout_steps(self) -> int:
        """Environment steps per rollout (0 where rollouts last whole episodes).

        ``n_steps * n_envs`` on-policy, ``train_freq`` steps times ``n_envs`` off-policy.
        """
        train_freq = getattr(self.model, "train_freq", None)
        if train_freq is not None and not hasattr(self.model, "n_steps"):
            if getattr(train_freq.unit, "value", "step") != "step":
                return 0
            return int(train_freq.frequency) * self.training_env.num_envs
        return int(getattr(self.model, "n_steps", 1)) * self.training_env.num_envs

    def due(self, step: int, previous: int = -1) -> bool:
        """Whether a round is due at the rollout boundary at ``step`` (class docstring).

        In steps: the number of thresholds ``warmup_steps + k * every_steps`` (k >= 0) below
        ``step`` grew since the previous boundary (``step`` minus a rollout; ``previous``
        where rollouts last whole episodes). In iterations: Algorithm 1's test, from the first
        boundary with ``t > warmup_steps`` on.
        """
        if self.every_steps is not None:
            rollout = self.rollout_steps()
            before = step - rollout if rollout else previous
            return step > 0 and self._passed(step) > self._passed(before)
        rollout = self.rollout_steps()
        since = step // rollout - (self.warmup_steps // rollout + 1)
        return step > 0 and since >= 0 and since % self.every_iterations == 0

    def _passed(self, step: int) -> int:
        """Thresholds ``warmup_steps + k * every_steps`` strictly below ``step``."""
        assert self.every_steps is not None
        if step <= self.warmup_steps:
            return 0
        return (step - self.warmup_steps - 1) // self.every_steps + 1

    def _check_schedule(self) -> None:
        """Refuse a schedule that does not fit the algorithm (before the first step)."""
        from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

        if not isinstance(self.model, OffPolicyAlgorithm) or self.every_steps is not None:
            return
        algo = type(self.model).__name__
        what = "the default every_iterations=10"
        if self.iterations_given:
            what = f"every_iterations={self.every_iterations}"
        raise ConfigError(
            f"{algo} is off-policy: it collects a rollout every train_freq steps "
            f"({self.rollout_steps() or 'one episode'}), so {what} would falsify every few "
            "steps; schedule the rounds in environment steps instead, e.g. "
            "FrarlCallback(..., every_steps=10_000)"
        )

    # -- SB3 hooks -------------------------------------------------------------------------
    def _init_callback(self) -> None:
        if not self.training_env.has_attr(POOL_HOOK):
            raise ConfigError(
                "FrarlCallback needs training envs that accept a scenario pool: wrap them in "
                "frarl.ScenarioWrapper, e.g. make_vec_env(env_id, n, wrapper_class="
                "frarl.ScenarioWrapper)"
            )
        self._check_schedule()
        self._restore_portfolio()
        self._note_threads()
        with torch_threads():  # the policy's tiny batched forward passes (gym_loop)
            self._check_env()
            self._check_falsifier()
        if len(self.pool):
            self.apply_pool(self.training_env)

    def _note_threads(self) -> None:
        """With ``verbose``, say when PPO's own updates run on several CPU threads."""
        import torch

        threads = torch.get_num_threads()
        device = getattr(getattr(self.model, "device", None), "type", "cpu")
        if self.verbose >= 1 and threads > 1 and device == "cpu":
            print(
                f"FRARL: torch trains on {threads} CPU threads; small networks train faster on "
                "one: call torch.set_num_threads(1) before learn, as frarl train does (the "
                "falsifier's closed loop runs on one already)"
            )

    def _check_env(self) -> None:
        """Check the env, the spaces and the spec together (:func:`frarl.check_scenario_env`).

        One candidate of every search space through the closed loop the rounds falsify, and
        one reset of the first training env (a copy, or a ``SubprocVecEnv``'s sub-env 0
        itself before step 0, after which the training envs are reset again): unknown or
        unread scenario names, missing signals, a step that is not the space's, a scenario
        that does not replay, or spaces that do not fit the policy raise before the first
        step.
        """
        from frarl.env_checker import check_scenario_env, in_other_processes

        fresh = self.model.num_timesteps == 0
        check_scenario_env(
            self.training_env,
            self.spaces,
            self.spec,
            model=self.model,
            env_fn=self.env_fn,
            reset_remote_env=fresh,
        )
        if fresh and in_other_processes(self.training_env):
            self._reset_training_envs()

    def _reset_training_envs(self) -> None:
        """Reset the training envs again after the check reset one in its process.

        As SB3's ``_setup_learn`` does before step 0: the policy's first observation is the
        envs' (through their VecEnv wrappers), and every env starts an episode. The envs are
        seeded again with the model's seed (SB3's first reset used it up) and a VecNormalize
        does not count the repeated reset in its statistics, so training starts exactly as it
        would have without the check.
        """
        model = self.model
        if model.seed is not None:
            self.training_env.seed(model.seed)
        normalize = getattr(model, "_vec_normalize_env", None)
        learning = normalize is not None and normalize.training
        if normalize is not None:
            normalize.training = False
        try:
            # assignment: VecEnvObs includes tuples, which SB3 refuses as observation spaces
            model._last_obs = self.training_env.reset()  # type: ignore[assignment]
        finally:
            if normalize is not None:
                normalize.training = learning
        model._last_episode_starts = np.ones((self.training_env.num_envs,), dtype=bool)
        if normalize is not None:
            model._last_original_obs = normalize.get_original_obs()

    def _check_falsifier(self) -> None:
        """Fail at the start of training, not at the first round after the warm-up.

        Builds the closed loop the rounds will falsify and prepares the falsifier on it for
        every search space (:func:`mtlfalsify.falsify.prepare_falsifier`): an unknown method,
        a bad option, a closed loop that cannot be built, or one the method cannot use (the
        ``gradient`` falsifier needs ``simulate_torch``) raises here.
        """
        from mtlfalsify.falsify import prepare_falsifier

        system = self.closed_loop()
        many = len(self.portfolio.members) > 1
        for index, member in enumerate(self.portfolio.members):
            for space in self.spaces:
                try:
                    prepare_falsifier(
                        system, self.spec, space, member.name, self.seed, member.options
                    )
                except MtlError as error:
                    if not many:
                        raise
                    raise ConfigError(
                        f"method[{index}] ('{member.name}') of the portfolio: {error}"
                    ) from None

    def _on_rollout_start(self) -> None:
        step = self.model.num_timesteps
        if step == self.last_step:
            return  # a resumed run: this boundary's round ran before the checkpoint
        previous, self.last_step = self.last_step, step
        if self.due(step, previous):
            with torch_threads():  # restored for the update that follows
                self.falsify_round()

    def _on_step(self) -> bool:
        return self.certified_step is None  # False ends learn(): the policy is certified

    def _restore_portfolio(self) -> None:
        """A resumed run (``rounds`` set, the portfolio not): replay its falsification log.

        ``frarl train --resume`` restores ``rounds``, ``clean_rounds`` and the pool, and cuts
        ``log_csv`` at the checkpoint's step; the portfolio's state is a function of that log
        (:meth:`frarl.portfolio.Portfolio.replay`).
        """
        if self.rounds == 0 or any(self.portfolio.pulls) or self.log_csv is None:
            return
        if self.log_csv.is_file():
            import csv

            with self.log_csv.open(newline="", encoding="utf-8") as handle:
                self.portfolio.replay(csv.DictReader(handle))

    def state_dict(self) -> dict[str, Any]:
        """What resuming the callback needs besides its pool (plain JSON data).

        The round count, the clean streak, the last rollout boundary, the certificate and the
        portfolio's state (:meth:`frarl.portfolio.Portfolio.state_dict`); save it with the
        model and the pool (:meth:`frarl.CounterexamplePool.save`) and hand it to
        :meth:`load_state_dict` before ``learn(..., reset_num_timesteps=False)``.
        """
        return {
            "rounds": self.rounds,
            "clean_rounds": self.clean_rounds,
            "last_step": self.last_step,
            "certified_step": self.certified_step,
            "portfolio": self.portfolio.state_dict(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output.

        Raises:
            ConfigError: If the portfolio state is for other falsifiers or another schedule.
        """
        self.portfolio.load_state_dict(state["portfolio"])
        self.rounds, self.clean_rounds = int(state["rounds"]), int(state["clean_rounds"])
        self.last_step = int(state["last_step"])
        certified = state.get("certified_step")
        self.certified_step = None if certified is None else int(certified)

    @property
    def certified(self) -> bool:
        """Whether the certificate fired: ``certify_rounds`` clean rounds in a row."""
        return self.certified_step is not None

    # -- the round -------------------------------------------------------------------------
    def closed_loop(self) -> Any:
        """The System a round falsifies now: the deterministic policy acting as in training.

        :func:`frarl.gym_loop.model_closed_loop`: the policy sees what the training env's
        wrappers hand it (``VecNormalize`` with today's statistics, ``VecFrameStack``, ...)
        and a recurrent policy carries its LSTM state through each simulated episode.
        """
        return model_closed_loop(self.model, self.training_env, self.env_fn)

    def falsify_round(self) -> dict[str, Any]:
        """Falsify the current policy now, pool the counterexamples, redirect the envs.

        The round's falsifiers are the portfolio's choice (:meth:`Portfolio.choose`); each
        runs :func:`frarl.counterexamples.collect_counterexamples` with its own options and
        the round's seeds (``seed + 1000 * round + j``) and logs a row of its own (``method``
        column); only the first runs mtlfalsify's corner phase, which is the same for every
        falsifier. Returns the round's last row.
        """
        step = self.model.num_timesteps
        system = self.closed_loop()
        index = self.portfolio.space(self.rounds)
        space = self.spaces[index]
        chosen = self.portfolio.choose(self.rounds, self.clean_rounds)
        results, rows = [], []
        for position, member_index in enumerate(chosen):
            member = self.portfolio.members[member_index]
            # the corner phase is the same for every falsifier: the round's first member runs it
            found, robustness, cost = collect_counterexamples(
                system,
                self.spec,
                space,
                n=self.n_scenarios,
                method=member.name,
                budget=self.budget,
                max_runs=self.max_runs,
                seed=self.seed + 1000 * self.rounds,
                options=member.options,
                corners=None if position == 0 else 0,
            )
            if found is not None:
                self.pool.add(found, robustness)
            results.append((member_index, found is not None))
            row = {"step": step, "round": self.rounds + 1, "method": member.name}
            row.update({"pool": len(self.pool), **cost})
            if len(self.spaces) > 1:
                row["space"] = index  # the search space this round attacked
            rows.append(row)
        self.rounds += 1
        self.portfolio.record(results, index)
        dirty = any(found for _, found in results)
        self.clean_rounds = 0 if dirty else self.clean_rounds + 1
        covered = self.portfolio.covered
        streak = self.certify_rounds and self.clean_rounds >= self.certify_rounds and covered
        if streak and step >= self.certify_min_steps:
            self.certified_step = step
        self.apply_pool(self.training_env)
        self.history.extend(rows)
        for row in rows:
            self._log_row(row)
        self._record(rows)
        return rows[-1]

    def _log_row(self, row: dict[str, Any]) -> None:
        """One falsifier's row: to ``log_csv``, and a line with ``verbose`` (naming a member)."""
        if self.log_csv is not None:
            from frarl.training.logs import append_row

            append_row(self.log_csv, row)
        if self.verbose >= 1:
            named = f" ({row['method']})" if len(self.portfolio.members) > 1 else ""
            print(
                f"FRARL round {row['round']} at step {row['step']}{named}: "
                f"{row['verified']} of {row['found']} counterexamples verified, pool "
                f"{row['pool']}, min robustness {row['min_robustness']:.4g}, "
                f"{row['simulations']} simulations in {row['wall_time_s']:.2f} s"
            )

    def _record(self, rows: list[dict[str, Any]]) -> None:
        """The round's ``falsifier/*`` keys in SB3's logger: summed over its falsifiers.

        With a portfolio, each falsifier's own values also go under ``falsifier/<name>/``.
        """
        for key in ("runs", "simulations", "found", "verified", "wall_time_s"):
            self.logger.record(f"falsifier/{key}", sum(row[key] for row in rows))
        self.logger.record("falsifier/min_robustness", min(r["min_robustness"] for r in rows))
        if len(self.portfolio.members) > 1:
            for row in rows:
                for key in ("verified", "min_robustness", "simulations"):
                    self.logger.record(f"falsifier/{row['method']}/{key}", row[key])
        self.logger.record("falsifier/rounds", self.rounds)
        self.logger.record("falsifier/pool_size", len(self.pool))
        self.logger.record("falsifier/clean_rounds", self.clean_rounds)

    def apply_pool(self, env: VecEnv | gym.Env) -> None:
        """Point ``env``'s training envs at the pool (their own scenarios while it is empty)."""
        pool = self.replayed() if len(self.pool) else None
        if isinstance(env, VecEnv):
            env.env_method(POOL_HOOK, pool, self.mixing_ratio)
        else:
            getattr(env, POOL_HOOK)(pool, self.mixing_ratio)

    def replayed(self) -> dict[str, np.ndarray]:
        """The scenarios the envs draw from: the pool, with issue 12's replay when enabled.

        The perturbations' generator is seeded by ``seed`` and the round count, so a resumed
        run replays the same neighbours.
        """
        assert self.pool.arrays is not None
        if not (self.replay_worst or self.perturbations):
            return self.pool.arrays
        return replay_set(
            self.pool.arrays,
            self.pool.robustness,
            space_bounds(self.spaces),
            worst=self.replay_worst,
            perturbations=self.perturbations,
            scale=self.perturbation_scale,
            rng=np.random.default_rng([self.seed, self.rounds]),
        )

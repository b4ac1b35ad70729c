"""Robustness-guided Monte-Carlo falsification: simulated annealing with hit-and-run moves.

Nghiem et al. (HSCC 2010) and Abbas et al. (TECS 2013) sample the Boltzmann-like density
``p(x) ~ exp(-beta * rho(x))`` with a Metropolis chain: from the current point ``x`` propose
``x'`` and accept it with probability ``min(1, exp(-beta (rho(x') - rho(x))))``, so a falsifier
drifts toward low robustness but can climb out of local minima.

Proposals are hit-and-run in the unit box: a direction ``d`` uniform on the sphere, then
``x' = x + t d`` with ``t`` uniform on the part of ``[-s, s]`` that keeps ``x'`` in the box
(``s`` the step, a length in the unit box). The sampler runs ``chains`` independent chains in
parallel, one proposal per chain per round (one batched simulation). S-TaLiRo's SA_Taliro
retunes every 50 trials toward 50% acceptance; here every ``adapt_every`` proposals, when the
acceptance rate ``r`` of the window is above ``target_acceptance + 0.05``, ``beta`` and ``s``
grow by ``adapt_factor`` (fewer uphill moves, longer jumps); below ``target - 0.05`` both shrink.
The initial ``beta`` is ``ln 2 / MAD`` of the initial population's robustness, so a typical
uphill move (one median absolute deviation) is accepted half of the time.
"""

from __future__ import annotations

import math

import numpy as np

from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.base import Falsifier, FloatArray, Seed, check_told


class SimulatedAnnealing(Falsifier):
    """Parallel Metropolis chains with hit-and-run proposals (module docstring).

    Args:
        chains: Number of parallel chains (points per round).
        step: Initial hit-and-run step ``s`` in the unit box (0 < s <= sqrt(d) is useful).
        beta: Initial inverse temperature; None derives it from the first round.
        adapt_every: Proposals between retunings (S-TaLiRo: 50).
        target_acceptance: The acceptance rate the retuning aims at.
        adapt_factor: Multiplicative change of ``beta`` and ``step`` per retuning.
        seed: See :class:`~mtlfalsify.falsify.base.Falsifier`.
    """

    name = "montecarlo"

    def __init__(
        self,
        *,
        chains: int = 10,
        step: float = 0.5,
        beta: float | None = None,
        adapt_every: int = 50,
        target_acceptance: float = 0.5,
        adapt_factor: float = 1.5,
        seed: Seed = 0,
    ) -> None:
        super().__init__(seed=seed)
        self.chains = chains
        self.step = step
        self.beta = beta
        self.adapt_every = adapt_every
        self.target_acceptance = target_acceptance
        self.adapt_factor = adapt_factor

    @property
    def batch_size(self) -> int:
        """One proposal per chain: ``chains``."""
        return self.chains

    def _start(self) -> None:
        if not isinstance(self.chains, int) or self.chains < 1:
            raise ConfigError(f"montecarlo: chains must be a positive integer, got {self.chains!r}")
        if not (self.step > 0 and self.adapt_factor > 1 and self.adapt_every >= 1):
            raise ConfigError("montecarlo: need step > 0, adapt_factor > 1, adapt_every >= 1")
        if not 0 < self.target_acceptance < 1:
            raise ConfigError("montecarlo: target_acceptance must lie in (0, 1)")
        if self.beta is not None and not self.beta > 0:
            raise ConfigError(f"montecarlo: beta must be positive, got {self.beta!r}")
        self._x = np.empty((0, self.dim))
        self._rho = np.empty(0)
        self._beta = self.beta
        self._step = float(self.step)
        self._asked_chains = np.empty(0, dtype=np.int64)
        self._window_trials = 0
        self._window_accepted = 0
        self._next_chain = 0

    def ask(self, n: int) -> FloatArray:
        """Uniform points until every chain has a state, then one move per chain in turn."""
        missing = self.chains - len(self._rho)
        if missing > 0:
            self._asked_chains = np.empty(0, dtype=np.int64)
            return self.rng.random((min(n, missing), self.dim))
        chains = (self._next_chain + np.arange(n)) % self.chains
        self._next_chain = int((self._next_chain + n) % self.chains)
        self._asked_chains = chains
        return self._hit_and_run(self._x[chains])

    def _hit_and_run(self, x: FloatArray) -> FloatArray:
        """``x + t d``: ``d`` uniform on the sphere, ``t`` uniform on ``[-s, s]`` within the box."""
        d = self.rng.standard_normal(x.shape)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        with np.errstate(divide="ignore", invalid="ignore"):
            to_low = np.where(d != 0, -x / d, np.nan)
            to_high = np.where(d != 0, (1 - x) / d, np.nan)
        t_min = np.nanmax(np.fmin(to_low, to_high), axis=1)
        t_max = np.nanmin(np.fmax(to_low, to_high), axis=1)
        t_min = np.maximum(t_min, -self._step)
        t_max = np.minimum(t_max, self._step)
        t = t_min + self.rng.random(len(x)) * (t_max - t_min)
        moved: FloatArray = np.clip(x + t[:, None] * d, 0.0, 1.0)
        return moved

    def tell(self, points: FloatArray, robustness: FloatArray) -> None:
        """Seed the chains, or apply the Metropolis rule and retune every ``adapt_every``."""
        p, rho = check_told(points, robustness, self.dim)
        if self._asked_chains.size == 0:  # initial population
            self._x = np.concatenate([self._x, p])[: self.chains]
            self._rho = np.concatenate([self._rho, rho])[: self.chains]
            if self._beta is None and len(self._rho) == self.chains:
                self._beta = _initial_beta(self._rho)
            return
        chains = self._asked_chains[: len(rho)]
        assert self._beta is not None  # set with the initial population, before any proposal
        with np.errstate(invalid="ignore"):
            uphill = rho - self._rho[chains]
        uphill = np.nan_to_num(uphill, nan=0.0)  # inf - inf: no information, accept
        accept_prob = np.exp(-self._beta * np.maximum(uphill, 0.0))
        accepted = self.rng.random(len(rho)) < accept_prob
        self._x[chains[accepted]] = p[accepted]
        self._rho[chains[accepted]] = rho[accepted]
        self._window_trials += len(rho)
        self._window_accepted += int(accepted.sum())
        if self._window_trials >= self.adapt_every:
            self._retune(self._window_accepted / self._window_trials)

    def _retune(self, rate: float) -> None:
        assert self._beta is not None  # retuned only after the initial population (tell)
        if rate > self.target_acceptance + 0.05:
            self._beta *= self.adapt_factor
            self._step = min(self._step * self.adapt_factor, math.sqrt(self.dim))
        elif rate < self.target_acceptance - 0.05:
            self._beta /= self.adapt_factor
            self._step = max(self._step / self.adapt_factor, 1e-4)
        self._window_trials = 0
        self._window_accepted = 0


def _initial_beta(rho: FloatArray) -> float:
    """``ln 2 / MAD(rho)`` over the finite values, 1 when that is undefined or zero."""
    finite = rho[np.isfinite(rho)]
    if finite.size < 2:
        return 1.0
    mad = float(np.median(np.abs(finite - np.median(finite))))
    return math.log(2.0) / mad if mad > 0 else 1.0

"""Gradient falsification: projected Adam on the robustness of a differentiable system.

Where the system offers ``simulate_torch`` (:class:`DifferentiableSystem`), the robustness
``rho(phi, y(x0, u), 0)`` of eq. (7) is a differentiable (almost everywhere) function of the
unit-box point, through :func:`mtlfalsify.torch.space.decode`, the torch simulation and
:class:`mtlfalsify.torch.TorchMonitor`. :class:`GradientDescent` runs ``chains`` projected
Adam iterations in parallel over [0, 1]^d (the step is clipped back into the box), each from a
uniform random start, or from the best points of a cross-entropy warm-up
(``init="cross-entropy"``), and restarts a chain from a fresh uniform point when its best
robustness has not improved for ``patience`` steps (or its gradient vanishes).

Line search (``line_search=n > 0``) replaces Adam by a projected backtracking search along the
*projection arc* (Bertsekas, Nonlinear Programming, sec. 2.3): from a chain's point ``x`` with
gradient ``g``, the next round proposes the ``n`` points ``P(x - alpha_j g / |g|_inf)``,
``alpha_j = alpha 2^-j`` (``P`` clips into the box; ``alpha = 1`` first, so the largest step
moves the steepest coordinate across the whole box and saturates every coordinate whose
gradient is within a factor 2 of it). The chain moves to the best of them if it improves on
``x``, and the next arc starts at twice the accepted step (at most 1); otherwise the next arc
continues the backtracking below the smallest step tried, and after ``patience`` arcs without
improvement the chain restarts from a fresh uniform point. An arc's points are simulated (by
:func:`falsify`'s loop) without a gradient; the point a chain moves to gets its gradient in
:meth:`tell`, one forward + backward pass per chain that moved (``first_step`` sets the
largest step of the first arc from a start: small for polishing cross-entropy-seeded starts,
the default 1 for bang-bang candidates). The robustness of a trajectory jumps where a mode
switch moves between steps (chasing cars): the arc's large steps jump across such switches,
the small ones stay inside the current mode sequence where the gradient is exact.

L-BFGS-B (``optimizer="lbfgsb"``) replaces Adam by scipy's ``minimize(method="L-BFGS-B",
jac=True)`` with the bounds [0, 1]^d (Byrd, Lu, Nocedal and Zhu 1995: a limited-memory
quasi-Newton model, its generalized Cauchy point on the box, and a line search), one
unmodified scipy run per chain, each in its own thread in lock step with the caller
(:class:`~mtlfalsify.falsify.external.ThreadedSearch`): scipy's every evaluation is a proposed
point, told the numpy robustness and the torch gradient taken in :meth:`ask`. A run that ends
by scipy's own tests, or is stopped after ``patience`` evaluations without improving its
chain's best, is followed by a run from a fresh uniform point of the chain's own generator.

Sampling alongside (``alongside=True``, with ``init="cross-entropy"`` and the line search): the
cross-entropy warm-up does not stop when the chains start. Every later round simulates
cross-entropy's next samples together with the chains' arcs, in one batch, and cross-entropy
is told only its own samples (so it proposes exactly the points it would alone). Its samples
feed the chains: one that beats every chain's best replaces the worst (idle first) chain, so
the chains keep polishing the deepest region found so far, not only the warm-up's. A stalled
chain goes idle: it restarts from the best sample no chain has started from only if that is
deeper than its own best, and otherwise proposes no arcs until a deeper sample arrives. An
adopted sample costs no simulation of its own (it was simulated as cross-entropy's) and gets
its one forward + backward pass when adopted.

Counting. Each proposed point costs one numpy simulation by :func:`falsify`'s loop, which
computes the robustness with the exact numpy engine: that is the value told back, stored and
reported, so a result is ``falsified`` only if the numpy engine says ``rho < 0``. With Adam
every proposed point also costs one forward + backward pass of the torch simulation (in
:meth:`ask`); with the line search only the points a chain moves to do (in :meth:`tell`), at
most one per point. A proposed point with its pass (if any) counts as **one simulation**
(the numpy run re-checks the same trajectory). Warm-up points count one each. L-BFGS-B
counts as Adam does: one simulation, with its pass, per evaluation scipy asks for.

The falsifier needs the system and spec, which ask/tell falsifiers never see:
:func:`~mtlfalsify.falsify.run.falsify` hands them over through :meth:`bind`. torch is
imported there, so the registry and the core package import without it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.base import Falsifier, FloatArray, Seed, check_told
from mtlfalsify.falsify.cross_entropy import CrossEntropy
from mtlfalsify.falsify.external import ThreadedSearch, finite

INITS = ("random", "cross-entropy")
OPTIMIZERS = ("adam", "lbfgsb")


def _differentiable_hint(system: Any) -> str:
    """What to use instead of a system without ``simulate_torch``: its built-in variant, if any."""
    from mtlfalsify.systems import DIFFERENTIABLE_SYSTEMS, SYSTEMS

    reference = f"{type(system).__module__}:{type(system).__qualname__}"
    for name, plain in SYSTEMS.items():
        if plain == reference and name in DIFFERENTIABLE_SYSTEMS:
            return f"use its differentiable variant {DIFFERENTIABLE_SYSTEMS[name]}"
    return "use another falsifier, e.g. cross-entropy"


@runtime_checkable
class DifferentiableSystem(Protocol):
    """A system that can also simulate on torch tensors, differentiably.

    ``simulate_torch`` takes ``x0`` (name -> ``(B,)`` tensors) and ``inputs`` (name ->
    ``(B, T)`` tensors) like ``simulate`` and returns a
    :class:`mtlfalsify.torch.TensorTrace` whose float64 values equal ``simulate``'s.
    """

    def simulate_torch(self, x0: Mapping[str, Any], inputs: Mapping[str, Any], times: Any) -> Any:
        """Simulate B runs on tensors; see the class docstring."""
        ...


class GradientDescent(Falsifier):
    """Projected Adam, a projected line search or L-BFGS-B over [0, 1]^d, with restarts.

    The module docstring describes the three and how they count simulations.

    Args:
        optimizer: ``"adam"`` (projected Adam, or the line search with ``line_search``) or
            ``"lbfgsb"`` (scipy's L-BFGS-B in the unit box, one run per chain).
        learning_rate: Adam's step size in unit-box coordinates.
        chains: Points iterated in parallel (one round simulates all of them).
        patience: Steps without improvement of a chain's best robustness before a restart.
        init: ``"random"`` (uniform starts) or ``"cross-entropy"`` (start from the best
            points of ``init_samples`` cross-entropy simulations).
        init_samples: Simulations of the cross-entropy warm-up.
        line_search: Points of the projection arc per step (module docstring); 0: Adam.
        first_step: The largest step of a chain's first arc from a (re)start, in (0, 1].
        alongside: Keep sampling cross-entropy after the warm-up, in the same rounds as the
            arcs, and feed its best samples to the chains (module docstring).
        gradient: ``"exact"``, ``"logsumexp"`` or ``"gmsr"`` (:mod:`mtlfalsify.torch.smooth`).
        temperature: Temperature of ``logsumexp``.
        beta1: Adam's first-moment decay.
        beta2: Adam's second-moment decay.
        seed: See :class:`~mtlfalsify.falsify.base.Falsifier`.
    """

    name = "gradient"
    needs_gradients = True
    # its warm-up (init, init_samples) is its own sampling phase, budgeted in simulations
    corners_by_default = False

    def __init__(
        self,
        *,
        optimizer: str = "adam",
        learning_rate: float = 0.05,
        chains: int = 1,
        patience: int = 8,
        init: str = "random",
        init_samples: int = 0,
        gradient: str = "exact",
        temperature: float = 0.1,
        line_search: int = 0,
        first_step: float = 1.0,
        alongside: bool = False,
        beta1: float = 0.9,
        beta2: float = 0.999,
        seed: Seed = 0,
    ) -> None:
        super().__init__(seed=seed)
        self.optimizer = optimizer
        self.learning_rate = learning_rate
        self.chains = chains
        self.patience = patience
        self.init = init
        self.init_samples = init_samples
        self.gradient = gradient
        self.temperature = temperature
        self.line_search = line_search
        self.first_step = first_step
        self.alongside = alongside
        self.beta1 = beta1
        self.beta2 = beta2
        self._problem: tuple[Any, Any, Any] | None = None

    # ------------------------------------------------------------------ set-up

    def bind(self, system: Any, spec: Any, space: Any) -> None:
        """Receive the system, spec and search space of the run (called by ``falsify``).

        Raises:
            ConfigError: The system has no ``simulate_torch``, the spec no formula, torch is
                not installed, or an option is out of range.
        """
        if not callable(getattr(system, "simulate_torch", None)):
            raise ConfigError(
                f"the gradient falsifier needs a differentiable system (a simulate_torch "
                f"method); {type(system).__name__} has none: {_differentiable_hint(system)}"
            )
        formula = getattr(spec, "formula", None)
        if formula is None:
            raise ConfigError("the gradient falsifier needs an mtlfalsify Spec (with a formula)")
        try:
            from mtlfalsify.torch import TorchMonitor
        except ImportError:
            raise ConfigError(
                "the gradient falsifier needs torch: pip install 'mtlfalsify[torch]'"
            ) from None
        monitor = TorchMonitor(
            formula,
            until=getattr(spec, "until", "strict"),
            gradient=self.gradient,
            temperature=self.temperature,
        )
        self._problem = (system, monitor, space)

    def _start(self) -> None:
        self.close()
        if self.optimizer not in OPTIMIZERS:
            raise ConfigError(
                f"unknown optimizer '{self.optimizer}' (known: {', '.join(OPTIMIZERS)})"
            )
        if self.optimizer == "lbfgsb" and (self.line_search or self.alongside):
            raise ConfigError(
                "line_search and alongside go with optimizer adam: lbfgsb runs scipy's own "
                "line search"
            )
        if self.init not in INITS:
            raise ConfigError(f"unknown init '{self.init}' (known: {', '.join(INITS)})")
        if not (isinstance(self.chains, int) and self.chains >= 1):
            raise ConfigError(f"chains must be a positive integer, got {self.chains!r}")
        if not (isinstance(self.patience, int) and self.patience >= 1):
            raise ConfigError(f"patience must be a positive integer, got {self.patience!r}")
        if not (isinstance(self.line_search, int) and self.line_search >= 0):
            raise ConfigError(f"line_search must be an integer >= 0, got {self.line_search!r}")
        if not (isinstance(self.first_step, (int, float)) and 0 < self.first_step <= 1):
            raise ConfigError(f"first_step must be in (0, 1], got {self.first_step!r}")
        if not (math.isfinite(self.learning_rate) and self.learning_rate > 0):
            raise ConfigError(f"learning_rate must be positive, got {self.learning_rate!r}")
        if not isinstance(self.alongside, bool):
            raise ConfigError(f"alongside must be true or false, got {self.alongside!r}")
        if self.alongside and not (self.init == "cross-entropy" and self.line_search):
            raise ConfigError(
                "alongside needs init: cross-entropy and a line search (line_search > 0)"
            )
        warmup = self.init_samples if self.init == "cross-entropy" else 0
        self._warmup_left = int(warmup)
        self._seen: list[tuple[FloatArray, FloatArray]] = []
        self._started: set[bytes] = set()  # alongside: samples a chain has started from
        self._seeder: CrossEntropy | None = None
        if self._warmup_left > 0 or self.alongside:
            samples = 50 if self.alongside else min(50, self._warmup_left)
            self._seeder = CrossEntropy(samples=samples, seed=self.rng)
            self._seeder.reset(self.dim, self.rng)
        shape = (self.chains, self.dim)
        self._x: FloatArray | None = None
        self._m, self._v = np.zeros(shape), np.zeros(shape)
        self._steps = np.zeros(self.chains, dtype=np.int64)
        self._best = np.full(self.chains, math.inf)
        self._stall = np.zeros(self.chains, dtype=np.int64)
        self._grad = np.zeros(shape)
        self._asked = 0
        self._asked_samples = 0  # alongside: cross-entropy's points after the arcs in a round
        self._alpha = np.ones(self.chains)  # line search: the next arc's largest step
        self._pending: list[tuple[int, float, FloatArray]] = []  # (chain, alpha, point)

    @property
    def batch_size(self) -> int:
        """The chains (Adam), their arcs (line search), or a warm-up round.

        Alongside, cross-entropy's round is simulated with the chains' points.
        """
        if self._seeder is not None and self._warmup_left > 0:
            return min(self._seeder.batch_size, self._warmup_left)
        sampled = self._seeder.batch_size if self.alongside and self._seeder else 0
        if self.line_search and (self._pending or (self.alongside and self._x is not None)):
            return len(self._pending) + sampled
        return self.chains + sampled

    @property
    def sampled(self) -> tuple[int, float]:
        """Cross-entropy's samples so far (warm-up and alongside): count, least robustness.

        The least robustness is ``inf`` before any; a run's gain from its chains is how far
        its result lies below it.
        """
        if not self._seen:
            return 0, math.inf
        _, rho = self._samples()
        return len(rho), float(rho.min())

    def _samples(self) -> tuple[FloatArray, FloatArray]:
        """Every cross-entropy sample told so far and its robustness, in order."""
        return (
            np.concatenate([p for p, _ in self._seen]),
            np.concatenate([r for _, r in self._seen]),
        )

    # ------------------------------------------------------------------ ask / tell

    def ask(self, n: int) -> FloatArray:
        """Warm-up points, the chains' points (Adam) or arcs; their gradients are taken here."""
        if self._seeder is not None and self._warmup_left > 0:
            self._asked = min(n, self._warmup_left)
            return self._seeder.ask(self._asked)
        if self._problem is None:
            raise ConfigError(
                "the gradient falsifier needs the system: run it through falsify(), which "
                "calls bind(system, spec, space)"
            )
        if self._x is None:
            self._x = self._initial_points()
            if self.line_search:  # the starts are the first "arc" (next arc at first_step)
                half = self.first_step / 2.0
                self._pending = [(c, half, self._x[c].copy()) for c in range(self.chains)]
            if self.optimizer == "lbfgsb":
                seeds = self.rng.integers(2**63, size=self.chains)
                self._searches = [
                    _lbfgsb(start, int(seed)) for start, seed in zip(self._x, seeds, strict=True)
                ]
        if self._searches:  # L-BFGS-B: each chain's next point, its gradient taken here
            self._asked = min(n, self.chains)
            asked = [search.next_point() for search in self._searches[: self._asked]]
            points = np.clip(np.array(asked).reshape(self._asked, self.dim), 0.0, 1.0)
            self._grad[: self._asked] = self._gradient(points)
            return points
        if self.line_search:  # the gradients of the points a chain moves to are taken in tell
            self._asked = min(n, len(self._pending))
            points = np.array([p for _, _, p in self._pending[: self._asked]])
            points = points.reshape(self._asked, self.dim)
            self._asked_samples = 0
            if self.alongside and self._seeder is not None and n > self._asked:
                self._asked_samples = min(n - self._asked, self._seeder.batch_size)
                points = np.concatenate([points, self._seeder.ask(self._asked_samples)])
            return points
        self._asked = min(n, self.chains)
        points = self._x[: self._asked].copy()
        self._grad[: self._asked] = self._gradient(points)
        return points

    def tell(self, points: FloatArray, robustness: FloatArray) -> None:
        """Adam step (or arc search) of every chain told, or a restart where it stalled."""
        points, rho = check_told(points, robustness, self.dim)
        if self._seeder is not None and self._warmup_left > 0:
            self._seeder.tell(points, rho)
            self._seen.append((points, rho))
            self._warmup_left -= len(rho)
            if self.alongside and self._warmup_left <= 0:
                self._start_from_samples()
            return
        assert self._x is not None
        if self.line_search:
            arcs = self._asked
            if self._asked_samples and self._seeder is not None:
                self._seeder.tell(points[arcs:], rho[arcs:])
                self._seen.append((points[arcs:], rho[arcs:]))
            self._tell_arc(points[:arcs], rho[:arcs])
            return
        rows = np.arange(len(rho))
        improved = rho < self._best[rows]
        self._best[rows] = np.minimum(self._best[rows], rho)
        self._stall[rows] = np.where(improved, 0, self._stall[rows] + 1)
        grad = self._grad[rows]
        flat = ~np.isfinite(grad).all(axis=1) | (np.abs(grad).max(axis=1) == 0)
        restart = (self._stall[rows] >= self.patience) | flat
        if self._searches:
            self._tell_lbfgsb(rows, finite(rho), restart)
            return
        self._adam(rows[~restart])
        for row in rows[restart]:
            self._restart(row)

    def _tell_lbfgsb(self, rows: np.ndarray, rho: FloatArray, restart: np.ndarray) -> None:
        """Hand each L-BFGS-B run its point's ``(rho, gradient)``, or end a stalled run."""
        for row, value, stalled in zip(rows, rho.tolist(), restart, strict=True):
            if stalled:
                self._searches[row].restart()  # its next point starts a fresh run
                self._best[row], self._stall[row] = math.inf, 0
            else:
                self._searches[row].reply((value, self._grad[row].copy()))

    def close(self) -> None:
        """Stop the L-BFGS-B threads (``optimizer: lbfgsb``); reset and deletion call it."""
        for search in getattr(self, "_searches", []):
            search.stop()
        self._searches: list[ThreadedSearch] = []

    def __del__(self) -> None:
        self.close()

    def _restart(self, chain: int, point: FloatArray | None = None, rho: float = math.inf) -> None:
        """Send ``chain`` to a fresh uniform point (line search: its next, one-point arc).

        Alongside, the point can be a simulated sample ``point`` of robustness ``rho``.
        """
        assert self._x is not None
        self._x[chain] = self.rng.random(self.dim) if point is None else point
        self._m[chain] = self._v[chain] = 0.0
        self._steps[chain] = self._stall[chain] = 0
        self._best[chain] = rho
        self._alpha[chain] = self.first_step

    def _best_unstarted(self, below: float = math.inf) -> tuple[FloatArray, float] | None:
        """Alongside: the least robust sample (robustness < ``below``) no chain started from."""
        points, rho = self._samples()
        for i in np.argsort(rho, kind="stable"):
            if rho[i] >= below:
                return None
            if points[i].tobytes() not in self._started:
                self._started.add(points[i].tobytes())
                return points[i].copy(), float(rho[i])
        return None

    def _tell_arc(self, points: FloatArray, rho: FloatArray) -> None:
        """Move each chain to the best point of its arc if it improved, then plan the next arcs."""
        assert self._x is not None
        told = self._pending[: len(rho)]
        self._pending = []
        owners = np.array([c for c, _, _ in told])
        moved = []
        for chain in range(self.chains):
            rows = np.flatnonzero(owners == chain)
            if rows.size == 0:
                continue
            best = rows[int(np.argmin(rho[rows]))]
            if rho[best] < self._best[chain] or self._best[chain] == math.inf:  # a (re)start
                self._x[chain], self._best[chain] = points[best], rho[best]
                moved.append(chain)
                self._alpha[chain] = min(1.0, 2.0 * told[best][1])
                self._stall[chain] = 0
            else:
                self._alpha[chain] = min(told[r][1] for r in rows) / 2.0
                self._stall[chain] += 1
        if self.alongside:
            moved += self._adopt_samples(moved)
        self._plan_arcs(moved)

    def _plan_arcs(self, moved: list[int]) -> None:
        """Take the gradients of the chains that moved, then pend every chain's next arc."""
        assert self._x is not None
        if moved:  # one forward + backward pass per chain that moved
            self._grad[moved] = self._gradient(self._x[moved])
        for chain in range(self.chains):
            if any(c == chain for c, _, _ in self._pending):  # a start pended already
                continue
            grad = self._grad[chain]
            flat = not np.isfinite(grad).all() or np.abs(grad).max() == 0
            if self.alongside and (self._stall[chain] >= self.patience or flat):
                self._stall[chain] = max(self._stall[chain], self.patience)  # idle
                continue
            if self._stall[chain] >= self.patience or flat:
                self._restart(chain)
                self._pending.append((chain, self.first_step / 2.0, self._x[chain].copy()))
                continue
            direction = grad / np.abs(grad).max()
            for j in range(self.line_search):
                alpha = self._alpha[chain] / 2.0**j
                point = np.clip(self._x[chain] - alpha * direction, 0.0, 1.0)
                self._pending.append((chain, alpha, point))

    def _start_from_samples(self) -> None:
        """Alongside, at the warm-up's end: start the chains at its best distinct samples.

        They are simulated already, so they cost no simulation of their own; a chain for
        which none is left starts at a uniform point.
        """
        self._x = np.full((self.chains, self.dim), 0.5)
        adopted = []
        for chain in range(self.chains):
            if (new := self._best_unstarted()) is None:
                self._restart(chain)
                self._pending.append((chain, self.first_step / 2.0, self._x[chain].copy()))
                continue
            self._restart(chain, *new)
            adopted.append(chain)
        self._plan_arcs(adopted)

    def _adopt_samples(self, moved: list[int]) -> list[int]:
        """Alongside: chains that take over a cross-entropy sample; their gradients follow.

        A sample less robust than every chain's best replaces the worst idle chain (one that
        stalled), or the worst chain if none is idle; an idle chain restarts from the best
        sample no chain has started from if that is less robust than its own best, and
        otherwise stays idle (proposes no arc) until a deeper sample arrives.
        """
        adopted = []
        idle = self._stall >= self.patience
        pool = np.flatnonzero(idle) if idle.any() else np.arange(self.chains)
        worst = int(pool[np.argmax(self._best[pool])])
        if (new := self._best_unstarted(below=float(self._best.min()))) is not None:
            self._restart(worst, *new)
            adopted.append(worst)
        for chain in np.flatnonzero(self._stall >= self.patience):
            if (new := self._best_unstarted(below=float(self._best[chain]))) is None:
                break
            self._restart(int(chain), *new)
            adopted.append(int(chain))
        return [c for c in adopted if c not in moved]

    def _adam(self, rows: np.ndarray) -> None:
        assert self._x is not None
        g = self._grad[rows]
        self._steps[rows] += 1
        t = self._steps[rows][:, None]
        self._m[rows] = self.beta1 * self._m[rows] + (1 - self.beta1) * g
        self._v[rows] = self.beta2 * self._v[rows] + (1 - self.beta2) * g * g
        m_hat = self._m[rows] / (1 - self.beta1**t)
        v_hat = self._v[rows] / (1 - self.beta2**t)
        step = self.learning_rate * m_hat / (np.sqrt(v_hat) + 1e-12)
        self._x[rows] = np.clip(self._x[rows] - step, 0.0, 1.0)

    def _initial_points(self) -> FloatArray:
        """Uniform starts, or the best distinct warm-up points (then uniform ones)."""
        starts = self.rng.random((self.chains, self.dim))
        if self._seen:
            points, rho = self._samples()
            best = np.argsort(rho, kind="stable")[: self.chains]
            starts[: best.size] = points[best]
            self._started.update(p.tobytes() for p in points[best])
        return starts

    def _gradient(self, points: FloatArray) -> FloatArray:
        """The gradient of rho at every row: one torch forward + backward pass."""
        import torch

        from mtlfalsify.torch.space import decode

        assert self._problem is not None
        system, monitor, space = self._problem
        x = torch.tensor(points, dtype=torch.float64, requires_grad=True)
        x0, inputs = decode(space, x)
        trace = system.simulate_torch(x0, inputs, space.times)
        rho = monitor.robustness(trace)
        if rho.requires_grad:
            rho.sum().backward()
        if x.grad is None:
            return np.zeros_like(points)
        return np.nan_to_num(x.grad.numpy(), nan=0.0, posinf=0.0, neginf=0.0)


def _lbfgsb(start: FloatArray, seed: int) -> ThreadedSearch:
    """One chain of ``optimizer: lbfgsb``: scipy L-BFGS-B runs in [0, 1]^d, one after another.

    The first run starts at ``start``, every later one (after scipy's own termination, or a
    restart on a stall) at a uniform point of the chain's own generator. The objective's
    value is the pair ``(rho, d rho / d x)`` (``jac=True``).
    """
    from scipy.optimize import minimize

    rng = np.random.default_rng(seed)
    starts = [np.array(start, dtype=np.float64)]
    bounds = [(0.0, 1.0)] * len(start)

    def run(objective):
        x0 = starts.pop() if starts else rng.random(len(bounds))
        return minimize(objective, x0, jac=True, method="L-BFGS-B", bounds=bounds)

    return ThreadedSearch(run)

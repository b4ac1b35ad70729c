"""PPO vs RARL vs FRARL on any scenario-env domain (issue 26 item 3): train, measure, summarise.

A *domain* (:class:`Domain`) is a registered scenario env with its spec, search space and
held-out test set: ``pendulum`` (frarl/Pendulum-v0), ``smooth_pendulum``
(frarl/SmoothPendulum-v0, its reward pricing torque changes), ``lane_keeping``
(frarl/LaneKeeping-v0) and ``quadrotor`` (frarl/Quadrotor-v0) are built in, and ``--domain
my_pkg.module:NAME`` names any other.
Each method trains through the public API only: SB3 PPO on ``make_vec_env(...,
wrapper_class=frarl.ScenarioWrapper)``; FRARL adds ``frarl.FrarlCallback`` with the portfolio
:data:`PORTFOLIO` (round-robin) after a quarter of the steps; RARL is ``frarl.rarl.learn``
(protagonist ``steps``, its adversary about a tenth more on top, as ``frarl train`` counts).
``frarl-ce`` is FRARL with cross-entropy alone (item 4: the portfolio's cost per step).

Every (method, seed) cell is a folder ``OUT/<domain>/<method>/seed_<s>/`` held under a lock:
``model.zip`` and ``train.json`` once trained (with ``curve.json``, and FRARL's
``falsification_log.csv``), ``eval.json`` once measured. A finished cell is skipped; a cell
with a model but no ``eval.json`` is only measured; anything else trains afresh. Every file is
written atomically. The measurement (seeds no training used):

- the held-out test set (``domain.held_out(n_test, seed=12345)``): the deterministic policy's
  violation rate (robustness < 0) and mean return, in the closed loop FRARL falsifies;
- the portfolio falsifier: ``falsify_runs`` runs (seed ``7_000_000 + r``; training's
  falsifier seeds are ``seed + 1000 * round + j``, far below) in which each member of
  :data:`PORTFOLIO` spends up to ``falsify_budget`` simulations through
  ``frarl.falsify_policy``; a run succeeds when any member falsifies. Twice: with
  mtlfalsify's default corner phase (the box's corners first, shared by the three) and
  without it (``no_corners``: each falsifier's own search);
- FRARL's steps to the certificate: the first step at which the callback's own certificate
  (``certify_rounds`` clean rounds in a row, every member clean within the streak) fired; the
  study keeps training past it, so every method runs the same steps.

``summarise`` writes ``OUT/<domain>/summary.json``, ``tables.md`` (per-seed table, means,
exact one-sided Mann-Whitney p over seeds, the issue's targets as pass/fail) and
``curves.png``. Progress goes to stderr. Full study (the commands in docs/frarl_domains.md)::

    .venv/bin/python -m studies.domains run --domain lane_keeping --steps 200000
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mtlfalsify.atomic import atomic_write_text, write_with
from mtlfalsify.errors import ConfigError
from studies.tables import exact_mwu_p

#: The falsifiers of FRARL's adversary and of the measurement.
PORTFOLIO = ("cross-entropy", "cma", "uniform")
METHODS = ("ppo", "rarl", "frarl", "frarl-ce")
TEST_SEED = 12345
CURVE_SEED = 54321
FALSIFY_SEED = 7_000_000


@dataclasses.dataclass(frozen=True)
class Domain:
    """A scenario-env domain of the study.

    Attributes:
        name: Folder name under ``OUT``.
        env_id: Registered gymnasium id of the scenario env.
        spec: Path of the ``.mtl`` file; ``spec_name`` the spec inside it.
        space: Builds the falsifier's search space (no arguments).
        held_out: ``held_out(n, seed) -> scenarios`` (names -> ``(n,)`` / ``(n, T)``).
        n_envs: Training envs; ``ppo`` SB3 PPO keywords beyond ``MlpPolicy`` and the seed.
        frarl: ``frarl.FrarlCallback`` keywords of the round (schedule, budget, pool); the
            method, warm-up (a quarter of the steps), seed, log and certificate are the study's.
        adversary_spaces: The search spaces FRARL's rounds attack in turn (None: ``space``
            alone); the measurement always attacks ``space``.
    """

    name: str
    env_id: str
    spec: Path
    spec_name: str
    space: Callable[[], Any]
    held_out: Callable[..., dict[str, np.ndarray]]
    n_envs: int = 4
    ppo: dict[str, Any] = dataclasses.field(
        default_factory=lambda: {"n_steps": 256, "batch_size": 128}
    )
    frarl: dict[str, Any] = dataclasses.field(
        default_factory=lambda: {
            "every_iterations": 5,
            "n_scenarios": 10,
            "budget": 200,
            "max_runs": 5,
            "mixing_ratio": 0.5,
            "pool_size": 50,
        }
    )
    adversary_spaces: Callable[[], list[Any]] | None = None


def builtin_domains() -> dict[str, Domain]:
    """The built-in domains of :mod:`frarl.examples`: two pendulums, lane keeping, quadrotor."""
    from frarl.examples import lane_keeping, pendulum, quadrotor

    plain_pendulum = Domain(
        "pendulum", "frarl/Pendulum-v0", pendulum.SPEC_PATH, "upright",
        pendulum.search_space, pendulum.held_out_scenarios,
        adversary_spaces=pendulum.adversary_spaces,
    )  # fmt: skip
    return {
        "pendulum": plain_pendulum,
        # the same pendulum, spec, spaces and test set; only the env's reward differs
        "smooth_pendulum": dataclasses.replace(
            plain_pendulum, name="smooth_pendulum", env_id="frarl/SmoothPendulum-v0"
        ),
        "lane_keeping": Domain(
            "lane_keeping", "frarl/LaneKeeping-v0", lane_keeping.SPEC_PATH, "in_lane",
            lane_keeping.search_space, lane_keeping.held_out_scenarios,
            adversary_spaces=lane_keeping.adversary_spaces,
        ),
        "quadrotor": Domain(
            "quadrotor", "frarl/Quadrotor-v0", quadrotor.SPEC_PATH, "on_station",
            quadrotor.search_space, quadrotor.held_out_scenarios,
            adversary_spaces=quadrotor.adversary_spaces,
        ),
    }  # fmt: skip


def resolve_domain(name: str) -> Domain:
    """A built-in domain by name, or ``module:attribute`` naming a :class:`Domain`.

    Raises:
        ConfigError: Unknown name, a module that cannot be imported, or not a Domain.
    """
    domains = builtin_domains()
    if name in domains:
        return domains[name]
    if ":" not in name:
        raise ConfigError(
            f"unknown domain '{name}' (built in: {', '.join(domains)}; or module:NAME)"
        )
    module, _, attribute = name.partition(":")
    try:
        value = getattr(importlib.import_module(module), attribute)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"domain '{name}': {exc}") from None
    if not isinstance(value, Domain):
        raise ConfigError(
            f"domain '{name}' is a {type(value).__name__}, not a studies.domains.Domain"
        )
    return value


def progress(message: str) -> None:
    """One line of progress on stderr."""
    print(f"[domains {time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def _vec_env(domain: Domain, seed: int) -> Any:
    from stable_baselines3.common.env_util import make_vec_env

    import frarl  # registers the example envs

    return make_vec_env(
        domain.env_id, domain.n_envs, seed=seed, wrapper_class=frarl.ScenarioWrapper
    )


def held_out_metrics(model: Any, domain: Domain, test: dict[str, np.ndarray]) -> dict[str, float]:
    """Violation rate, mean robustness and mean return of ``model`` on a fixed scenario set.

    The deterministic policy in the closed loop FRARL falsifies
    (:func:`frarl.gym_loop.model_closed_loop` of a plain VecEnv of the domain's env), over the
    space's horizon; robustness < 0 is a violation; the return sums the env's rewards.
    """
    from stable_baselines3.common.env_util import make_vec_env

    from frarl.gym_loop import model_closed_loop
    from mtlfalsify.spec import load

    space = domain.space()
    spec = load(domain.spec, name=domain.spec_name)
    system = model_closed_loop(model, make_vec_env(domain.env_id, 1))
    x0 = {name: np.asarray(test[name]) for name in space.initial}
    inputs = {name: np.asarray(test[name])[:, : space.times.size] for name in space.inputs}
    rho = np.asarray(spec.robustness(system.simulate(x0, inputs, space.times)), dtype=np.float64)
    return {
        "violation_rate": float(np.mean(rho < 0)),
        "mean_robustness": float(np.mean(rho)),
        "mean_return": float(np.mean(system.returns)),
    }


def curve_callback(domain: Domain, every: int, n: int) -> Any:
    """An SB3 callback measuring the policy on ``n`` held-out scenarios every ``every`` steps.

    Points at the first rollout boundary past each multiple of ``every`` (and, by
    :func:`train_cell`, at the end); rows ``step, violation_rate, mean_robustness,
    mean_return`` in ``.rows``.
    """
    from stable_baselines3.common.callbacks import BaseCallback

    test = domain.held_out(n, seed=CURVE_SEED)

    class Curve(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.rows: list[dict[str, float]] = []
            self.next_step = 0

        def measure(self) -> None:
            step = int(self.model.num_timesteps)
            if self.rows and self.rows[-1]["step"] == step:
                return
            self.rows.append({"step": step, **held_out_metrics(self.model, domain, test)})
            self.next_step = (step // every + 1) * every

        def _on_rollout_start(self) -> None:
            if self.model.num_timesteps >= self.next_step:
                self.measure()

        def _on_step(self) -> bool:
            return True

    return Curve()


def frarl_callback(
    domain: Domain, method: str, steps: int, seed: int, log: Path, certify: int
) -> Any:
    """FRARL's callback: the portfolio (``frarl``) or cross-entropy alone (``frarl-ce``).

    Its certificate is watched, not obeyed: training runs all ``steps`` (equal steps for every
    method) and :attr:`first_certified` keeps the step at which the certificate first fired.
    """
    import frarl

    class Watched(frarl.FrarlCallback):
        first_certified: int | None = None

        def falsify_round(self) -> dict[str, Any]:
            row = super().falsify_round()
            if self.certified_step is not None and self.first_certified is None:
                self.first_certified = self.certified_step
            return row

        def _on_step(self) -> bool:
            return True  # past the certificate too: the study compares equal steps

    return Watched(
        str(domain.spec), _adversary_spaces(domain, method), spec_name=domain.spec_name,
        method=_adversary_falsifiers(method),
        warmup_steps=steps // 4, seed=seed, log_csv=log, certify_rounds=certify, **domain.frarl,
    )  # fmt: skip


def _adversary_spaces(domain: Domain, method: str) -> list[Any]:
    """The search spaces a method's adversary attacks: FRARL's rounds, RARL's actions, none."""
    if method.startswith("frarl"):
        return domain.adversary_spaces() if domain.adversary_spaces else [domain.space()]
    return [domain.space()] if method == "rarl" else []


def _adversary_falsifiers(method: str) -> list[str] | str:
    """FRARL's falsifiers: the portfolio (``frarl``) or cross-entropy alone (``frarl-ce``)."""
    return list(PORTFOLIO) if method == "frarl" else "cross-entropy"


def training_settings(domain: Domain, method: str, args: argparse.Namespace) -> dict[str, Any]:
    """What a cell's training depends on, recorded in ``train.json`` and checked on a rerun.

    The step counts, the env id and, for the methods with an adversary, its search spaces
    (each input's bounds, knots and interpolation, the initial-state bounds, the horizon and
    sample count) and FRARL's falsifiers: a rerun after any of them changed is refused
    instead of reusing a cell trained otherwise. A cell recorded before a key existed has no
    value for it and is accepted (``_settled``).
    """
    settings: dict[str, Any] = {
        "steps": args.steps, "curve_every": args.curve_every, "curve_n": args.curve_n,
        "certify_rounds": args.certify_rounds, "env_id": domain.env_id,
    }  # fmt: skip
    spaces = _adversary_spaces(domain, method)
    if spaces:
        settings["adversary_spaces"] = [_space_summary(space) for space in spaces]
    if method.startswith("frarl"):
        settings["adversary_falsifiers"] = _adversary_falsifiers(method)
    return settings


def _space_summary(space: Any) -> dict[str, Any]:
    """A search space as JSON values (what the adversary searches), comparable after a reload."""
    summary = {
        "initial": {name: list(bounds) for name, bounds in space.initial.items()},
        "inputs": {
            name: {**dataclasses.asdict(signal), "bounds": list(signal.bounds)}
            for name, signal in space.inputs.items()
        },
        "horizon": float(space.horizon),
        "samples": len(space.times),
    }
    loaded: dict[str, Any] = json.loads(json.dumps(summary))
    return loaded


def train_cell(
    domain: Domain, method: str, seed: int, cell: Path, settings: dict[str, Any]
) -> dict[str, Any]:
    """Train one cell, save ``model.zip``, ``curve.json`` and ``train.json``; return the record.

    ``settings``: :func:`training_settings` (``steps``, ``curve_every``, ``curve_n``,
    ``certify_rounds`` are read; all are recorded).
    """
    import torch
    from stable_baselines3 import PPO

    from frarl import rarl

    torch.set_num_threads(1)  # small networks train fastest on one thread (docs/frarl_library.md)
    steps, certify = settings["steps"], settings["certify_rounds"]
    curves = curve_callback(domain, settings["curve_every"], settings["curve_n"])
    log = cell / "falsification_log.csv"
    log.unlink(missing_ok=True)  # an interrupted attempt's rows
    record: dict[str, Any] = {"method": method, "seed": seed, "steps": steps, "settings": settings}
    started, cpu = time.perf_counter(), time.process_time()
    if method == "rarl":
        (space,) = _adversary_spaces(domain, method)  # the space train.json records
        pro_env = rarl.InputControlledVecEnv(_vec_env(domain, seed), space, "protagonist")
        adv_env = rarl.InputControlledVecEnv(_vec_env(domain, seed + 10_000), space, "adversary")
        pro = PPO("MlpPolicy", pro_env, seed=seed, **domain.ppo)
        adv = PPO("MlpPolicy", adv_env, seed=seed + 10_000, **domain.ppo)
        model = rarl.learn(pro, adv, steps, warmup_steps=steps // 4, callback=curves)
        record["adversary_steps"] = int(adv.num_timesteps)
    else:
        model = PPO("MlpPolicy", _vec_env(domain, seed), seed=seed, **domain.ppo)
        callbacks: list[Any] = [curves]
        if method.startswith("frarl"):
            callbacks.insert(0, frarl_callback(domain, method, steps, seed, log, certify))
        model.learn(steps, callback=callbacks)
        if method.startswith("frarl"):
            watched = callbacks[0]
            record["steps_to_certificate"] = watched.first_certified
            record["rounds"] = watched.rounds
            record["falsification_wall_s"] = float(sum(r["wall_time_s"] for r in watched.history))
            record["falsification_simulations"] = int(
                sum(r["simulations"] for r in watched.history)
            )
    record["train_wall_s"] = time.perf_counter() - started
    record["train_cpu_s"] = time.process_time() - cpu
    record["protagonist_steps"] = int(model.num_timesteps)
    curves.measure()
    write_with(cell / "model.zip", lambda tmp: model.save(tmp), overwrite=True)
    _write_json(cell / "curve.json", curves.rows)
    _write_json(cell / "train.json", record)
    return record


def portfolio_attack(
    model: Any, domain: Domain, runs: int, budget: int, corners: int | None
) -> dict[str, Any]:
    """The portfolio falsifier against ``model``: ``runs`` runs, each member ``budget`` sims.

    Run r gives every member of :data:`PORTFOLIO` the seed ``FALSIFY_SEED + r``; it succeeds
    when any member falsifies. ``corners`` is mtlfalsify's corner phase (None: its default,
    the box's signal corners, faces and random vertices first; 0: the falsifiers' own search
    alone).
    """
    import frarl

    runs_found, members = [], {}
    for r in range(runs):
        found = False
        for name in PORTFOLIO:
            res = frarl.falsify_policy(
                model, domain.env_id, str(domain.spec), domain.space(), method=name,
                budget=budget, seed=FALSIFY_SEED + r, spec_name=domain.spec_name,
                check=r == 0 and corners is None, corners=corners,
            )  # fmt: skip
            found = found or bool(res.falsified)
            entry = members.setdefault(name, {"falsified": 0, "min_robustness": np.inf})
            entry["falsified"] += int(res.falsified)
            entry["min_robustness"] = min(entry["min_robustness"], float(res.robustness))
        runs_found.append(found)
    return {
        "falsified_runs": int(sum(runs_found)),
        "falsifier_success": float(np.mean(runs_found)),
        "falsification_min_robustness": min(m["min_robustness"] for m in members.values()),
        "by_falsifier": members,
    }


def measure_cell(domain: Domain, cell: Path, settings: dict[str, Any]) -> dict[str, Any]:
    """Measure a trained cell (module docstring) and write ``eval.json``.

    ``settings``: the training ones and ``test``, ``falsify_runs``, ``falsify_budget``. The
    portfolio attacks twice: with mtlfalsify's default corner phase (the headline figures)
    and without it (``no_corners``), so a worst case at a corner of the box does not make
    the three falsifiers one.
    """
    from stable_baselines3 import PPO

    runs, budget = settings["falsify_runs"], settings["falsify_budget"]
    model = PPO.load(cell / "model.zip", device="cpu")
    result = held_out_metrics(model, domain, domain.held_out(settings["test"], seed=TEST_SEED))
    result.update(settings=settings, falsify_runs=runs, falsify_budget=budget)
    result.update(portfolio_attack(model, domain, runs, budget, None))
    result["no_corners"] = portfolio_attack(model, domain, runs, budget, 0)
    _write_json(cell / "eval.json", result)
    return result


def run_cell(domain: Domain, method: str, seed: int, args: argparse.Namespace) -> str:
    """Train and/or measure one cell under its lock; return what was done."""
    from frarl.training.run_folder import RunBusyError, RunLock

    cell = Path(args.out) / domain.name / method / f"seed_{seed}"
    cell.mkdir(parents=True, exist_ok=True)
    try:
        lock = RunLock(cell).acquire()
    except RunBusyError as exc:
        progress(f"skip {exc}")
        return "busy"
    try:
        trained = training_settings(domain, method, args)
        measured = {"test": args.test, "falsify_runs": args.falsify_runs,
                    "falsify_budget": args.falsify_budget}  # fmt: skip
        if _settled(cell / "eval.json", {**trained, **measured}):
            return "done before"
        if not (_settled(cell / "train.json", trained) and (cell / "model.zip").exists()):
            progress(f"{domain.name} {method} seed {seed}: training {args.steps} steps")
            record = train_cell(domain, method, seed, cell, trained)
            progress(
                f"{domain.name} {method} seed {seed}: trained in {record['train_wall_s']:.0f} s"
            )
        progress(f"{domain.name} {method} seed {seed}: measuring")
        result = measure_cell(domain, cell, {**trained, **measured})
        progress(
            f"{domain.name} {method} seed {seed}: test violations "
            f"{result['violation_rate']:.3f}, return {result['mean_return']:.2f}, "
            f"falsified {result['falsified_runs']}/{args.falsify_runs}"
        )
        return "measured"
    finally:
        lock.release()


def _settled(path: Path, settings: dict[str, Any]) -> bool:
    """Whether ``path`` exists, written with ``settings`` (a cell of other settings is refused).

    A setting the file does not record (written before it existed) counts as equal.

    Raises:
        ConfigError: The file records other values of some setting (name, both values).
    """
    if not path.exists():
        return False
    recorded = json.loads(path.read_text(encoding="utf-8")).get("settings", {})
    differ = {k: (recorded.get(k), v) for k, v in settings.items() if recorded.get(k, v) != v}
    if differ:
        said = ", ".join(f"{k}: {a!s:.60} there, {b!s:.60} asked" for k, (a, b) in differ.items())
        raise ConfigError(f"{path}: written with other settings ({said}); use another --out")
    return True


def _write_json(path: Path, value: Any) -> None:
    atomic_write_text(path, json.dumps(value, indent=2, default=float) + "\n", overwrite=True)


def cells(root: Path) -> list[dict[str, Any]]:
    """Every measured cell under ``root`` (a domain's folder): train.json + eval.json rows."""
    rows = []
    for evaluation in sorted(root.glob("*/seed_*/eval.json")):
        train = json.loads((evaluation.parent / "train.json").read_text(encoding="utf-8"))
        measured = json.loads(evaluation.read_text(encoding="utf-8"))
        curve = json.loads((evaluation.parent / "curve.json").read_text(encoding="utf-8"))
        rows.append({**train, **measured, "curve": curve, "cell": str(evaluation.parent)})
    return rows


#: Per-seed quantities compared, each with the direction that is better for FRARL.
QUANTITIES = {
    "falsifier_success": "less",
    "violation_rate": "less",
    "mean_return": "greater",
}


def statistics(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Means per method, exact one-sided Mann-Whitney p over seeds, the issue's targets.

    For each quantity of :data:`QUANTITIES` and each other method B, p of "FRARL is better
    than B" (:func:`studies.tables.exact_mwu_p`: every relabelling of the seeds enumerated,
    valid with ties). Targets against PPO (means over seeds): falsifier success at most 20 %
    of PPO's, test violations at most PPO's, mean return at least 95 % of PPO's.
    """
    by_method: dict[str, dict[str, np.ndarray]] = {}
    for method in METHODS:
        mine = [r for r in rows if r["method"] == method]
        if mine:
            by_method[method] = {q: np.array([r[q] for r in mine], dtype=float) for q in QUANTITIES}
            by_method[method]["seeds"] = np.array([r["seed"] for r in mine])
    means = {m: {q: float(v[q].mean()) for q in QUANTITIES} | {"n_seeds": int(v["seeds"].size)}
             for m, v in by_method.items()}  # fmt: skip
    tests = []
    for better in ("frarl", "frarl-ce", "rarl"):
        for worse in ("ppo", "rarl"):
            if better == worse or better not in by_method or worse not in by_method:
                continue
            for q, direction in QUANTITIES.items():
                x, y = by_method[better][q], by_method[worse][q]
                p = exact_mwu_p(x, y) if direction == "less" else exact_mwu_p(-x, -y)
                tests.append({"better": better, "worse": worse, "quantity": q, "p": p})
    targets = {}
    if "frarl" in means and "ppo" in means:
        f, p = means["frarl"], means["ppo"]
        targets = {
            "falsifier_success <= 20% of PPO's": f["falsifier_success"]
            <= 0.2 * p["falsifier_success"],
            "test violations <= PPO's": f["violation_rate"] <= p["violation_rate"],
            "mean return >= 95% of PPO's": f["mean_return"] >= 0.95 * p["mean_return"],
        }
    return {"means": means, "tests": tests, "targets": targets}


def markdown(domain: str, rows: list[dict[str, Any]], stats: dict[str, Any], command: str) -> str:
    """The domain's tables for docs/frarl_domains.md."""
    lines = [f"### {domain}", "", "| method | seed | test violations | mean return "
             "| falsified runs | without corner phase | min robustness (with / without) "
             "| steps to certificate | train wall s |",
             "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in sorted(rows, key=lambda r: (METHODS.index(r["method"]), r["seed"])):
        certified = r.get("steps_to_certificate")
        lines.append(
            f"| {r['method']} | {r['seed']} | {100 * r['violation_rate']:.1f}% | "
            f"{r['mean_return']:.2f} | {r['falsified_runs']}/{r['falsify_runs']} | "
            f"{r['no_corners']['falsified_runs']}/{r['falsify_runs']} | "
            f"{r['falsification_min_robustness']:.3f} / "
            f"{r['no_corners']['falsification_min_robustness']:.3f} | "
            f"{'-' if r['method'] in ('ppo', 'rarl') else certified or 'not reached'} | "
            f"{r['train_wall_s']:.0f} |"
        )
    lines += ["", "| method | seeds | falsifier success | test violations | mean return |",
              "|---|---|---|---|---|"]  # fmt: skip
    for method, m in stats["means"].items():
        lines.append(
            f"| {method} | {m['n_seeds']} | {100 * m['falsifier_success']:.1f}% | "
            f"{100 * m['violation_rate']:.2f}% | {m['mean_return']:.2f} |"
        )
    lines += cost_markdown(rows)
    if stats["tests"]:
        lines += [
            "",
            "| better | than | quantity | exact one-sided Mann-Whitney p |",
            "|---|---|---|---|",
        ]
        for t in stats["tests"]:
            lines.append(f"| {t['better']} | {t['worse']} | {t['quantity']} | {t['p']:.4f} |")
    if stats["targets"]:
        lines += ["", "| target (FRARL vs PPO, means over seeds) | |", "|---|---|"]
        for name, ok in stats["targets"].items():
            lines.append(f"| {name} | {'pass' if ok else 'FAIL'} |")
    lines += ["", f"Regenerate: `{command}`", ""]
    return "\n".join(lines)


def cost_markdown(rows: list[dict[str, Any]]) -> list[str]:
    """FRARL's cost (item 4): falsification per training step, and steps to the certificate.

    Means over the seeds of each FRARL method: rounds, simulations, the rounds' wall time
    per training step (ms), the whole training's CPU time per step (ms).
    """
    costly = [r for r in rows if "falsification_wall_s" in r]
    if not costly:
        return []
    header = "| method | seeds | rounds | simulations | falsification ms per step | training CPU "
    lines = ["", header + "ms per step | steps to certificate |", "|---|---|---|---|---|---|---|"]
    for method in (m for m in METHODS if any(r["method"] == m for r in costly)):
        mine = [r for r in costly if r["method"] == method]

        def per_step(key: str, mine: list[dict[str, Any]] = mine) -> float:
            return float(np.mean([1e3 * r[key] / r["protagonist_steps"] for r in mine]))

        reached = [r["steps_to_certificate"] for r in mine if r["steps_to_certificate"]]
        median = f", median {int(np.median(reached))}" if reached else ""
        lines.append(
            f"| {method} | {len(mine)} | {np.mean([r['rounds'] for r in mine]):.1f} | "
            f"{np.mean([r['falsification_simulations'] for r in mine]):.0f} | "
            f"{per_step('falsification_wall_s'):.3f} | {per_step('train_cpu_s'):.3f} | "
            f"{len(reached)}/{len(mine)} seeds{median} |"
        )
    return lines


def plot_curves(rows: list[dict[str, Any]], path: Path) -> None:
    """Learning curves (held-out return and violation rate vs steps), one colour per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
    for i, method in enumerate(m for m in METHODS if any(r["method"] == m for r in rows)):
        for r in (r for r in rows if r["method"] == method):
            steps = [p["step"] for p in r["curve"]]
            for ax, key in zip(axes, ("mean_return", "violation_rate"), strict=True):
                label = (
                    method
                    if r["seed"] == min(s["seed"] for s in rows if s["method"] == method)
                    else None
                )
                ax.plot(steps, [p[key] for p in r["curve"]], color=f"C{i}", alpha=0.7, label=label)
    for ax, title in zip(axes, ("held-out mean return", "held-out violation rate"), strict=True):
        ax.set_xlabel("environment steps")
        ax.set_title(title)
    axes[0].legend()
    fig.tight_layout()
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=100), overwrite=True)
    plt.close(fig)


def summarise(domain: Domain, out: Path, command: str) -> dict[str, Any]:
    """Write ``summary.json``, ``tables.md`` and ``curves.png`` of a domain's measured cells."""
    root = out / domain.name
    rows = cells(root)
    if not rows:
        raise ConfigError(f"{root}: no measured cell (run `python -m studies.domains run` first)")
    stats = statistics(rows)
    per_seed = [{k: v for k, v in r.items() if k != "curve"} for r in rows]
    _write_json(root / "summary.json", {"command": command, "cells": per_seed, **stats})
    atomic_write_text(
        root / "tables.md", markdown(domain.name, rows, stats, command), overwrite=True
    )
    plot_curves(rows, root / "curves.png")
    progress(f"{root}: summary.json, tables.md, curves.png")
    return stats


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line (module docstring)."""
    parser = argparse.ArgumentParser(
        prog="python -m studies.domains", description=__doc__.splitlines()[0]
    )
    parser.add_argument("stage", choices=("run", "summarise"))
    parser.add_argument(
        "--domain",
        default="lane_keeping",
        help="pendulum, smooth_pendulum, lane_keeping, quadrotor or module:NAME",
    )
    parser.add_argument("--methods", nargs="+", default=["ppo", "rarl", "frarl"], choices=METHODS)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5])
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--test", type=int, default=1000, help="held-out scenarios")
    parser.add_argument("--falsify-runs", type=int, default=3)
    parser.add_argument("--falsify-budget", type=int, default=1000)
    parser.add_argument("--curve-every", type=int, default=10_000)
    parser.add_argument("--curve-n", type=int, default=100)
    parser.add_argument("--certify-rounds", type=int, default=3)
    parser.add_argument("--out", default="results/domains")
    args = parser.parse_args(argv)
    for name in (
        "steps",
        "test",
        "falsify_runs",
        "falsify_budget",
        "curve_every",
        "curve_n",
        "certify_rounds",
    ):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """Run the stage; a bad domain or option is a message and exit 2."""
    args = parse_args(argv)
    try:
        domain = resolve_domain(args.domain)
        command = (
            f".venv/bin/python -m studies.domains run --domain {args.domain} --methods "
            f"{' '.join(args.methods)} --seeds {' '.join(map(str, args.seeds))} "
            f"--steps {args.steps} --test {args.test} --falsify-runs {args.falsify_runs} "
            f"--falsify-budget {args.falsify_budget} --curve-every {args.curve_every} "
            f"--curve-n {args.curve_n} "
            f"--certify-rounds {args.certify_rounds} --out {args.out}"
        )
        if args.stage == "run":
            for seed in args.seeds:  # seed-major: a study cut off by the clock has whole seeds
                for method in args.methods:
                    run_cell(domain, method, seed, args)
        summarise(domain, Path(args.out), command)
    except ConfigError as exc:
        print(f"studies.domains: error: {exc}", file=sys.stderr)
        return 2
    print(f"rerun: {command}")
    return 0


if __name__ == "__main__":
    # The importable module's main: under ``python -m`` this file is ``__main__``, whose Domain
    # is another class than the ``studies.domains.Domain`` a user's ``module:NAME`` is built of.
    from studies.domains import main as importable_main

    sys.exit(importable_main())

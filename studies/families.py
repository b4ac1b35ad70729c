"""Attack a domain study's policies with scenario families no training saw (issue 26 item 3).

FRARL's rounds attack the domain's adversary spaces (for lane keeping and the quadrotor: the
search space with pchip signals and the same box with steps at the same knots). A policy
hardened there may still fail on signals of another shape inside the same box. This stage
attacks every measured cell of ``studies.domains`` with families derived from the domain's
own search space, the same for every domain (:data:`FAMILIES`):

- ``pchip-2x``: twice the control points, pchip (faster changes);
- ``linear``: the same knots, linear interpolation (kinks instead of smooth turns);
- ``steps-2x``: piecewise constant with twice the segments;
- ``steps-free``: piecewise constant with the switch times searched too (ARCH's instance-1
  signals; ``min_dwell`` a quarter of an equal segment).

Each family is attacked by CMA-ES and cross-entropy, one run of ``--budget`` simulations each
with seed ``FAMILY_SEED + f`` (``f`` the family's index), far from training's and the
measurement's seeds; a cell counts as broken by a family when either falsifies. Writes
``OUT/<domain>/<method>/seed_<s>/families.json`` per cell (a cell already attacked with the
same settings is skipped; other settings are refused with exit 2) and
``OUT/<domain>/families.md`` (per method and family: broken seeds and the least robustness),
and prints the rerun command::

    python -m studies.families --domain quadrotor --methods ppo frarl --out results/domains
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from frarl.examples.disturbances import free_switching_signal
from mtlfalsify.atomic import atomic_write_text
from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.space import InputSignal, SearchSpace
from studies.domains import METHODS, Domain, progress, resolve_domain

FAMILY_SEED = 8_000_000
FALSIFIERS = ("cma", "cross-entropy")


#: Family name -> how one input signal of the domain's space becomes the family's.
FAMILIES: dict[str, Callable[[InputSignal, float], InputSignal]] = {
    "pchip-2x": lambda s, _: dataclasses.replace(
        s, control_points=2 * s.control_points, interpolation="pchip", min_dwell=None
    ),
    "linear": lambda s, _: dataclasses.replace(s, interpolation="linear", min_dwell=None),
    "steps-2x": lambda s, _: dataclasses.replace(
        s, control_points=2 * s.control_points, interpolation="constant", min_dwell=None
    ),
    "steps-free": lambda s, horizon: free_switching_signal(s, horizon, s.control_points),
}


def family_space(space: SearchSpace, family: str) -> SearchSpace:
    """``space`` with every input signal reshaped by :data:`FAMILIES` ``[family]``.

    The box (bounds, initial ranges), horizon and sampling times stay the same.
    """
    inputs = {name: FAMILIES[family](sig, space.horizon) for name, sig in space.inputs.items()}
    return SearchSpace(
        initial=dict(space.initial), inputs=inputs, horizon=space.horizon, times=space.times
    )


def settings_of(budget: int) -> dict[str, Any]:
    """What a cell's ``families.json`` records as its settings (a rerun must match them)."""
    return {"budget": budget, "falsifiers": list(FALSIFIERS)}


def attack_cell(domain: Domain, cell: Path, budget: int) -> dict[str, Any]:
    """Attack one cell's ``model.zip`` with every family (module docstring); its record."""
    from stable_baselines3 import PPO

    import frarl

    model = PPO.load(cell / "model.zip", device="cpu")
    record: dict[str, Any] = {"settings": settings_of(budget)}
    for f, family in enumerate(FAMILIES):
        space = family_space(domain.space(), family)
        members = {}
        for name in FALSIFIERS:
            res = frarl.falsify_policy(
                model, domain.env_id, str(domain.spec), space, method=name, budget=budget,
                seed=FAMILY_SEED + f, spec_name=domain.spec_name, check=False,
            )  # fmt: skip
            members[name] = {
                "falsified": bool(res.falsified),
                "robustness": float(res.robustness),
                "simulations": int(res.simulations),
            }
        record[family] = {
            "broken": any(m["falsified"] for m in members.values()),
            "min_robustness": min(m["robustness"] for m in members.values()),
            "by_falsifier": members,
        }
    return record


def run(
    domain: Domain, methods: Sequence[str], seeds: Sequence[int], out: Path, budget: int
) -> list[dict[str, Any]]:
    """Attack every measured cell of ``methods`` x ``seeds``; one row per cell and family."""
    rows = []
    for method in methods:
        for seed in seeds:
            cell = out / domain.name / method / f"seed_{seed}"
            if not (cell / "eval.json").is_file():
                progress(f"{cell}: not measured yet, skipped")
                continue
            path = cell / "families.json"
            settings = settings_of(budget)
            if path.is_file():
                record = json.loads(path.read_text(encoding="utf-8"))
                if record.get("settings") != settings:
                    raise ConfigError(
                        f"{path}: written with {record.get('settings')}, not {settings}; "
                        "use another --out or remove it"
                    )
            else:
                progress(f"{domain.name} {method} seed {seed}: attacking {len(FAMILIES)} families")
                record = attack_cell(domain, cell, budget)
                atomic_write_text(path, json.dumps(record, indent=2) + "\n", overwrite=True)
            for family in FAMILIES:
                rows.append({"method": method, "seed": seed, "family": family, **record[family]})
    return rows


def markdown(domain: str, rows: list[dict[str, Any]], command: str) -> str:
    """Per method and family: broken seeds out of the measured ones, and the least robustness."""
    lines = [f"### {domain}: scenario families no training saw", "",
             "| method | " + " | ".join(FAMILIES) + " | any family |",
             "|---|" + "---|" * (len(FAMILIES) + 1)]  # fmt: skip
    for method in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == method]
        seeds = sorted({r["seed"] for r in mine})
        cells = []
        for family in FAMILIES:
            fam = [r for r in mine if r["family"] == family]
            least = min(r["min_robustness"] for r in fam)
            cells.append(f"{sum(r['broken'] for r in fam)}/{len(fam)} ({least:.3f})")
        broken = {r["seed"] for r in mine if r["broken"]}
        lines.append(f"| {method} | " + " | ".join(cells) + f" | {len(broken)}/{len(seeds)} |")
    lines += ["", "Cells: broken seeds / seeds (least robustness over the seeds and both "
              "falsifiers).", "", f"Regenerate: `{command}`", ""]  # fmt: skip
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Attack and tabulate; a bad domain, option or stale file is a message and exit 2."""
    parser = argparse.ArgumentParser(prog="python -m studies.families",
                                     description=__doc__.splitlines()[0])  # fmt: skip
    parser.add_argument("--domain", default="quadrotor")
    parser.add_argument("--methods", nargs="+", default=["ppo", "frarl"], choices=METHODS)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5])
    parser.add_argument("--budget", type=int, default=1000)
    parser.add_argument("--out", default="results/domains")
    args = parser.parse_args(argv)
    if args.budget < 1:
        parser.error(f"--budget must be >= 1, got {args.budget}")
    command = (
        f".venv/bin/python -m studies.families --domain {args.domain} --methods "
        f"{' '.join(args.methods)} --seeds {' '.join(map(str, args.seeds))} "
        f"--budget {args.budget} --out {args.out}"
    )
    try:
        domain = resolve_domain(args.domain)
        rows = run(domain, args.methods, args.seeds, Path(args.out), args.budget)
        if not rows:
            raise ConfigError(f"no measured cell of {args.methods} under {args.out}/{domain.name}")
        table = markdown(domain.name, rows, command)
        atomic_write_text(Path(args.out) / domain.name / "families.md", table, overwrite=True)
    except ConfigError as exc:
        print(f"studies.families: error: {exc}", file=sys.stderr)
        return 2
    print(table)
    print(f"rerun: {command}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

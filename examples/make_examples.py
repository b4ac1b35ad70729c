"""Generate the example traces under ``examples/`` (committed; rerun to regenerate them).

Car-following traces for the shipped FRARL specs (``specs/frarl/ba.mtl``, ``acc.mtl``), at
25 Hz (dt = 0.04 s, the FRARL environments' step) with the columns ``time, gap, v_ego, v_lead,
a_ego, a_lead``. Both vehicles are point masses integrated with explicit Euler steps (as in
the paper's simulator); the leader's acceleration is a seeded random smooth profile, the ego
follows with a linear gap/speed controller. One trace per behaviour:

* ``frarl/following_safe.csv`` -- keeps more than the safe distance: satisfies every spec;
* ``frarl/tailgating.csv`` -- never collides, but follows closer than the safe distance of
  eq. (12): ``safety`` holds, ``safe_distance`` is violated;
* ``frarl/collision.csv`` -- the leader brakes hard, the ego reacts late: ``gap`` reaches 0
  (the trace ends at the collision, as the environment's episode does);
* ``frarl/reverse.csv`` -- the ego keeps braking after it stops: ``v_ego`` turns negative;
* ``frarl/lagging.csv`` -- the ego stays far behind a faster leader: ``keep_up`` (ACC) is
  violated while ``safety`` and ``safe_distance`` hold.

Plus ``basic/trace.csv``, a tiny generic trace for ``basic/spec.mtl``.

Run: ``.venv/bin/python examples/make_examples.py`` (seed 2026; the output is deterministic).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mtlfalsify.csv_io import write_trace
from mtlfalsify.trace import Trace

HERE = Path(__file__).resolve().parent
SEED = 2026
DT = 0.04  # s, 25 Hz
A_MAX = 10.0  # m/s^2, the paper's maximal deceleration
DELTA = 0.3  # s, the paper's reaction delay


def safe_distance(v_ego: np.ndarray, v_lead: np.ndarray) -> np.ndarray:
    """The paper's eq. (12): (v_ego^2 - v_lead^2) / (2 a_max) + v_ego delta."""
    return (v_ego**2 - v_lead**2) / (2 * A_MAX) + v_ego * DELTA


def smooth_noise(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    """A smooth random acceleration profile: white noise through a 1 s moving average."""
    width = round(1.0 / DT)
    white = rng.normal(0.0, scale, n + width)
    return np.convolve(white, np.ones(width) / width, mode="valid")[:n]


def follow(
    *,
    n: int,
    gap0: float,
    v_ego0: float,
    v_lead0: float,
    a_lead: np.ndarray,
    desired_gap,
    react_from: int = 0,
    ego_override: dict[int, float] | None = None,
    stop_when=None,
) -> dict[str, np.ndarray]:
    """Simulate n steps of car following; return the trace columns.

    The ego's acceleration is ``0.4 (gap - desired_gap(v_ego, v_lead)) + 1.2 (v_lead - v_ego)``,
    clipped to [-a_max, 2.5] and frozen at its first value before step ``react_from`` (a late
    reaction); ``ego_override`` forces the acceleration at given steps. Velocities are not
    clipped at zero, so a braking vehicle can reverse. The simulation stops after the first
    step where ``stop_when(gap, v_ego)`` is true (the environment terminates the episode).
    """
    gap, v_ego, v_lead = gap0, v_ego0, v_lead0
    rows = []
    a_ego = 0.0
    for k in range(n):
        if k >= react_from:
            command = 0.4 * (gap - desired_gap(v_ego, v_lead)) + 1.2 * (v_lead - v_ego)
            a_ego = float(np.clip(command, -A_MAX, 2.5))
        if ego_override and k in ego_override:
            a_ego = ego_override[k]
        rows.append((k * DT, gap, v_ego, v_lead, a_ego, a_lead[k]))
        if stop_when is not None and stop_when(gap, v_ego):
            break
        gap += (v_lead - v_ego) * DT
        v_ego += a_ego * DT
        v_lead = max(v_lead + a_lead[k] * DT, 0.0)  # the leader never reverses
    columns = np.array(rows).T
    names = ("time", "gap", "v_ego", "v_lead", "a_ego", "a_lead")
    return {name: np.round(column, 4) for name, column in zip(names, columns, strict=True)}


def main(out_dir: Path = HERE) -> None:
    """Generate every example trace under ``out_dir`` (overwriting the files there)."""

    def save(columns: dict[str, np.ndarray], relative: str) -> None:
        times = columns.pop("time")
        path = out_dir / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        write_trace(Trace(times, columns), path, force=True)
        print(f"wrote {path} ({times.size} rows)")

    rng = np.random.default_rng(SEED)
    n = 250  # 10 s

    def roomy(v_ego: float, v_lead: float) -> float:
        return float(safe_distance(np.array(v_ego), np.array(v_lead))) + 12.0

    save(
        follow(
            n=n,
            gap0=20.0,
            v_ego0=20.0,
            v_lead0=20.0,
            a_lead=smooth_noise(rng, n, 2.0),
            desired_gap=roomy,
        ),
        "frarl/following_safe.csv",
    )
    save(
        follow(
            n=n,
            gap0=4.0,
            v_ego0=20.0,
            v_lead0=20.0,
            a_lead=smooth_noise(rng, n, 1.0),
            desired_gap=lambda v_ego, v_lead: 3.5,
        ),
        "frarl/tailgating.csv",
    )
    brake = np.where(np.arange(n) >= 50, -8.0, 0.0)  # the leader brakes hard from t = 2 s
    save(
        follow(
            n=n,
            gap0=12.0,
            v_ego0=20.0,
            v_lead0=20.0,
            a_lead=brake,
            desired_gap=lambda v_ego, v_lead: 12.0,
            ego_override={k: -3.0 for k in range(50, n)},  # a timid, late braking
            stop_when=lambda gap, v_ego: gap <= 0,
        ),
        "frarl/collision.csv",
    )
    save(
        follow(
            n=n,
            gap0=60.0,
            v_ego0=8.0,
            v_lead0=8.0,
            a_lead=np.zeros(n),
            desired_gap=roomy,
            react_from=n,  # cruises at 8 m/s, then brakes from t = 4 s and keeps on braking
            ego_override={k: -2.1 for k in range(100, n)},
            stop_when=lambda gap, v_ego: v_ego < 0,
        ),
        "frarl/reverse.csv",
    )
    save(
        follow(
            n=n,
            gap0=30.0,
            v_ego0=15.0,
            v_lead0=25.0,
            a_lead=smooth_noise(rng, n, 0.5),
            desired_gap=roomy,
            react_from=n,  # cruise control stuck: the ego holds its speed
        ),
        "frarl/lagging.csv",
    )
    t = np.arange(100) * 0.05  # 20 Hz, 5 s
    x = np.sin(2 * np.pi * 0.5 * t)
    y = np.sin(2 * np.pi * 0.5 * (t - 0.2))  # y follows x with a 0.2 s delay
    save({"time": np.round(t, 4), "x": np.round(x, 4), "y": np.round(y, 4)}, "basic/trace.csv")


if __name__ == "__main__":
    main()

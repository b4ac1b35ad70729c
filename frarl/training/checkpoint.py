"""Checkpoints: everything a killed run needs to continue from its last saved step.

A checkpoint is a folder ``checkpoints/step_<n>/`` holding

- ``model.zip``: the protagonist (policy weights *and* Adam state, via ``PPO.save``);
- ``adversary.zip``: the RARL adversary (rarl only);
- ``pool.npz``: the FRARL falsified-scenario pool (frarl only);
- ``state.json``: step count, iteration counters, the schedule of evaluations, checkpoints and
  falsification rounds, falsifier round number;
- ``rng.pkl``: the RNG states (torch, numpy's legacy global, Python's ``random``, and the
  trainer's own numpy Generators), restored after loading because ``PPO.load`` reseeds.

A checkpoint is written to ``step_<n>.tmp`` and renamed, so a kill while saving leaves the
previous checkpoint intact; :func:`latest_checkpoint` ignores unfinished ones.
"""

from __future__ import annotations

import json
import pickle
import random
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from frarl.scenarios.base import ScenarioSet
from frarl.training.run_folder import RunFolder
from mtlfalsify.errors import ConfigError


@dataclass
class TrainingState:
    """Counters that place a run on its schedule (saved as ``state.json``).

    Attributes:
        steps: Protagonist environment steps done (SB3 ``num_timesteps``).
        adversary_steps: RARL adversary environment steps done.
        next_eval_step: Step of the next learning-curve evaluation.
        next_checkpoint_step: Step of the next checkpoint.
        falsification_rounds: FRARL falsification rounds done.
        last_boundary_step: Step at which the iteration-boundary hooks last ran (a resumed run
            must not run them twice at its checkpoint step).
    """

    steps: int = 0
    adversary_steps: int = 0
    next_eval_step: int = 0
    next_checkpoint_step: int = 0
    falsification_rounds: int = 0
    last_boundary_step: int = -1
    extra: dict[str, Any] = field(default_factory=dict)


def capture_rng(generators: dict[str, np.random.Generator]) -> dict[str, Any]:
    """Snapshot the global RNGs SB3/torch draw from and the named numpy Generators."""
    return {
        "torch": torch.get_rng_state(),
        "numpy": np.random.get_state(),  # noqa: NPY002 -- SB3 seeds the legacy global RNG
        "python": random.getstate(),
        "generators": {k: g.bit_generator.state for k, g in generators.items()},
    }


def restore_rng(snapshot: dict[str, Any], generators: dict[str, np.random.Generator]) -> None:
    """Restore a :func:`capture_rng` snapshot (Generators are updated in place)."""
    torch.set_rng_state(snapshot["torch"])
    np.random.set_state(snapshot["numpy"])  # noqa: NPY002 -- see capture_rng
    random.setstate(snapshot["python"])
    for name, state in snapshot["generators"].items():
        if name in generators:
            generators[name].bit_generator.state = state


def checkpoint_dir(run: RunFolder, step: int) -> Path:
    """The folder of the checkpoint at ``step``."""
    return run.checkpoints / f"step_{step:09d}"


def save_checkpoint(
    run: RunFolder,
    state: TrainingState,
    *,
    model: Any,
    adversary: Any | None,
    pool: ScenarioSet | None,
    generators: dict[str, np.random.Generator],
    keep: int,
) -> Path:
    """Write a checkpoint for ``state.steps`` atomically and prune all but the ``keep`` newest.

    Args:
        run: The run folder.
        state: The schedule counters.
        model: The protagonist PPO agent.
        adversary: The RARL adversary PPO agent, or None.
        pool: The FRARL scenario pool, or None.
        generators: The trainer's numpy Generators, saved with the global RNG states.
        keep: How many checkpoints to keep.
    """
    final = checkpoint_dir(run, state.steps)
    tmp = final.with_suffix(".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    model.save(tmp / "model.zip")
    if adversary is not None:
        adversary.save(tmp / "adversary.zip")
    if pool is not None:
        pool.save(tmp / "pool.npz")
    (tmp / "state.json").write_text(json.dumps(state.__dict__, indent=2), encoding="utf-8")
    with (tmp / "rng.pkl").open("wb") as handle:
        pickle.dump(capture_rng(generators), handle)
    shutil.rmtree(final, ignore_errors=True)
    tmp.rename(final)
    for old in list_checkpoints(run)[:-keep]:
        shutil.rmtree(old)
    return final


def list_checkpoints(run: RunFolder) -> list[Path]:
    """Completed checkpoint folders, oldest first."""
    if not run.checkpoints.is_dir():
        return []
    return sorted(p for p in run.checkpoints.glob("step_*") if p.suffix != ".tmp")


def latest_checkpoint(run: RunFolder) -> Path:
    """The newest completed checkpoint.

    Raises:
        ConfigError: If the run has none (it was killed before its first checkpoint).
    """
    found = list_checkpoints(run)
    if not found:
        raise ConfigError(
            f"{run.root}: no checkpoint to resume from (killed before the first one); "
            "start it again with --force"
        )
    return found[-1]


def load_state(folder: Path) -> TrainingState:
    """Read ``state.json`` of a checkpoint."""
    return TrainingState(**json.loads((folder / "state.json").read_text(encoding="utf-8")))


def load_rng(folder: Path) -> dict[str, Any]:
    """Read the RNG snapshot of a checkpoint (a file this library wrote; pickle is trusted)."""
    with (folder / "rng.pkl").open("rb") as handle:
        return pickle.load(handle)


def load_pool(folder: Path) -> ScenarioSet | None:
    """Read the scenario pool of a checkpoint, or None if it has none."""
    path = folder / "pool.npz"
    return ScenarioSet.load(path) if path.is_file() else None

"""The layout of a run folder: one place that knows where a run keeps each of its files.

A run folder holds everything needed to resume, evaluate and report a training run::

    runs/NAME/
      config.yaml            resolved config (every field, defaults filled in)
      status.json            {"state": "running"|"finished", "steps": n, "method": ..., ...}
      progress.csv           SB3 logger output (train/*, rollout/*, falsifier/*, rarl/*, eval/*)
      curves.csv             learning curves: step, scenarios, reward, violations, rates
      model.zip              final protagonist policy (SB3 PPO.save)
      adversary.zip          final RARL adversary (rarl only)
      falsified_pool.npz     current FRARL scenario pool (frarl only)
      falsification_log.csv  one row per FRARL falsification round (cost, found, robustness)
      checkpoints/step_<n>/  resumable state at step n (see :mod:`frarl.training.checkpoint`)
      evaluation/<set>.json  final metrics on the test / random scenarios
      falsification/         counterexamples found by ``frarl falsify``
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mtlfalsify.errors import ConfigError

STATUS_RUNNING = "running"
STATUS_FINISHED = "finished"


@dataclass(frozen=True)
class RunFolder:
    """Paths inside one run folder (no I/O on construction)."""

    root: Path

    @property
    def config(self) -> Path:
        """The resolved config, YAML."""
        return self.root / "config.yaml"

    @property
    def status_file(self) -> Path:
        """Run state and step count, JSON."""
        return self.root / "status.json"

    @property
    def progress_csv(self) -> Path:
        """SB3 logger CSV."""
        return self.root / "progress.csv"

    @property
    def curves_csv(self) -> Path:
        """Learning curves on the fixed evaluation subsets."""
        return self.root / "curves.csv"

    @property
    def model(self) -> Path:
        """Final protagonist policy."""
        return self.root / "model.zip"

    @property
    def adversary(self) -> Path:
        """Final RARL adversary policy."""
        return self.root / "adversary.zip"

    @property
    def pool(self) -> Path:
        """Current FRARL falsified-scenario pool."""
        return self.root / "falsified_pool.npz"

    @property
    def falsification_log(self) -> Path:
        """One row per FRARL falsification round."""
        return self.root / "falsification_log.csv"

    @property
    def checkpoints(self) -> Path:
        """Folder of resumable checkpoints."""
        return self.root / "checkpoints"

    @property
    def falsification_dir(self) -> Path:
        """Counterexamples saved by ``frarl falsify``."""
        return self.root / "falsification"

    def evaluation(self, scenarios: str) -> Path:
        """Final metrics on scenario set ``scenarios`` (``test`` or ``random``)."""
        return self.root / "evaluation" / f"{scenarios}.json"

    def read_status(self) -> dict[str, Any]:
        """Return status.json, or raise ConfigError if this is not a run folder."""
        if not self.status_file.is_file():
            raise ConfigError(f"{self.root}: not a frarl run folder (no status.json)")
        return json.loads(self.status_file.read_text(encoding="utf-8"))

    def write_status(self, **fields: Any) -> None:
        """Atomically write status.json with ``fields`` merged into the current status."""
        status = self.read_status() if self.status_file.is_file() else {}
        status.update(fields)
        tmp = self.status_file.with_suffix(".tmp")
        tmp.write_text(json.dumps(status, indent=2), encoding="utf-8")
        tmp.replace(self.status_file)


def create_run_folder(root: str | Path, *, force: bool = False) -> RunFolder:
    """Create a fresh run folder, refusing to overwrite an existing one unless ``force``.

    ``force`` deletes the folder only if it is empty or a previous run folder (it has a
    ``config.yaml`` or ``status.json``), never an unrelated directory.

    Raises:
        ConfigError: If the folder exists (and ``force`` is false or it is not a run folder).
    """
    run = RunFolder(Path(root))
    if run.root.exists():
        if not force:
            raise ConfigError(
                f"{run.root}: run folder exists; pass --force to overwrite it "
                f"or --resume {run.root} to continue it"
            )
        looks_like_run = run.config.is_file() or run.status_file.is_file()
        if run.root.is_dir() and (looks_like_run or not any(run.root.iterdir())):
            shutil.rmtree(run.root)
        else:
            raise ConfigError(f"{run.root}: exists and is not a run folder; refusing to delete it")
    run.root.mkdir(parents=True)
    return run


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as strict JSON (no NaN/Infinity) atomically, creating parent folders."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, allow_nan=False), encoding="utf-8")
    tmp.replace(path)

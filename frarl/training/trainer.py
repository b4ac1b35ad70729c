"""Training runs: PPO, RARL and FRARL on the native VecEnv, with checkpoints and resume.

All three methods share one loop structure. PPO iterations (a rollout of ``n_steps * n_envs``
steps, then ``n_epochs`` of minibatch updates) are the unit of time; at every iteration
boundary (SB3's ``on_rollout_start``, i.e. after the previous update) the trainer runs its hooks
in a fixed order:

1. the adversary's turn (FRARL: :class:`frarl.FrarlCallback`, the public callback, runs a
   falsification round every ``every_iterations`` iterations once the warm-up of
   ``warmup_steps`` is over -- Algorithm 1, lines "if t > t_f");
2. the learning-curve evaluation, every ``evaluation.every_steps`` steps;
3. the checkpoint, every ``checkpoint.every_steps`` steps.

``ppo`` and ``frarl`` are one ``model.learn`` call. ``rarl`` is the public
:func:`frarl.rarl.learn`, which alternates ``learn`` calls of the protagonist (N_mu iterations)
and of the adversary (N_nu iterations) after the warm-up, each on its own VecEnv so SB3's
``_last_obs`` of one model is never made stale by the other.

A checkpoint taken at step n records that the hooks of step n already ran; a resumed run loads
it, truncates the logs to step n and continues with ``learn(..., reset_num_timesteps=False)``.
The episodes in flight at the checkpoint continue where they were
(:mod:`frarl.training.episode_state`), so a resumed run ends bit for bit like an uninterrupted one.

A run on a user's scenario env (``env: {id: ...}``) trains in this same loop:
:func:`trainer_class` picks :class:`frarl.training.user_env.UserEnvTrainer`, a subclass that
replaces only the world (:meth:`Trainer.build_world` and the methods after it).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from tqdm import tqdm

from frarl.callback import FrarlCallback
from frarl.car_following.evaluation import evaluate
from frarl.car_following.training.data import fixed_subset, scenario_set
from frarl.car_following.training.envs import (
    env_generator,
    keep_generator,
    make_vec_env,
    world_params,
)
from frarl.car_following.training.rarl import RarlAdversary, make_role_env
from frarl.training import checkpoint as ckpt
from frarl.training import episode_state
from frarl.training.config import TrainConfig, save_config
from frarl.training.falsification import (
    clean_streak,
    frarl_callback,
    load_checkpoint_pool,
    pool_scenarios,
)
from frarl.training.init_model import load_initial_weights
from frarl.training.logs import append_row, make_logger, require_tensorboard, truncate_csv
from frarl.training.ppo import load_ppo, make_ppo, use_one_torch_thread
from frarl.training.run_folder import (
    STATUS_FINISHED,
    STATUS_RUNNING,
    RunFolder,
    RunLock,
    create_run_folder,
    remove_run,
)
from frarl.training.schedules import LogStdSchedule
from mtlfalsify.atomic import write_with
from mtlfalsify.errors import ConfigError


class _BoundaryCallback(BaseCallback):
    """Calls the trainer's hooks at each iteration boundary and advances the progress bar."""

    def __init__(self, trainer: Trainer) -> None:
        super().__init__()
        self.trainer = trainer

    def _on_rollout_start(self) -> None:
        self.trainer.on_boundary()

    def _on_step(self) -> bool:
        self.trainer.advance_progress(self.training_env.num_envs)
        return self.trainer.keep_going()


class Trainer:
    """One training run in a run folder (use :func:`train` / :func:`resume`).

    Args:
        cfg: The run's config.
        run: Its folder (already holding ``config.yaml``).
        checkpoint: Checkpoint folder to resume from, or None for a fresh start.
        progress: Show a tqdm bar on stderr.
        stop_at: Stop (as if killed) once this many steps are done; for tests and benchmarks.
    """

    def __init__(
        self,
        cfg: TrainConfig,
        run: RunFolder,
        *,
        checkpoint: Path | None = None,
        progress: bool = True,
        stop_at: int | None = None,
    ) -> None:
        use_one_torch_thread()
        self.cfg, self.run, self.stop_at = cfg, run, stop_at
        self.build_world()
        tb = str(run.root / "tensorboard") if cfg.tensorboard else None
        self.state = ckpt.TrainingState()
        if checkpoint is None:
            self.model = make_ppo(cfg.ppo, self.env, seed=cfg.seed, tensorboard_log=tb)
            if cfg.init_model is not None:  # issue 12: fine-tune a saved policy
                load_initial_weights(self.model, cfg)
        else:
            self.state = ckpt.load_state(checkpoint)
            self.model = load_ppo(
                checkpoint / "model.zip", cfg.ppo, self.env, device=cfg.ppo.device
            )
            for path, column in (
                (run.curves_csv, "step"),
                (run.falsification_log, "step"),
            ):
                truncate_csv(path, column, self.state.steps)
        self.model.set_logger(
            make_logger(
                run,
                resume_step=self.state.steps if checkpoint else None,
                tensorboard=cfg.tensorboard,
            )
        )
        self.adversary: RarlAdversary | None = None
        self.frarl: FrarlCallback | None = None  # FRARL is the public callback (frarl.callback)
        if cfg.method == "frarl":
            self.frarl = self.make_frarl()
        elif cfg.method == "rarl":
            self.adversary = self.make_adversary()
        if checkpoint is not None:
            if self.adversary is not None:
                self.adversary.load(checkpoint)
            if self.frarl is not None:
                self.restore_frarl(checkpoint)
            ckpt.restore_rng(ckpt.load_rng(checkpoint), self.generators())
            self.keep_env_generators()
            self.restore_episodes(checkpoint)
        self.bar = tqdm(
            total=cfg.total_steps,
            initial=self.state.steps,
            unit="step",
            file=sys.stderr,
            disable=not progress or None,
            desc=f"{cfg.env.id or cfg.system}/{cfg.method}",
        )

    # -- the world: car following here, a user's env in frarl.training.user_env ----------
    def build_world(self) -> None:
        """The training env (``self.env``) and the learning-curve scenario sets."""
        cfg = self.cfg
        self.train_set = scenario_set(cfg.env, "train")
        ev = cfg.evaluation
        self.curve_sets = {
            name: fixed_subset(scenario_set(cfg.env, name), ev.n_scenarios, ev.seed)
            for name in ("test", "random")
        }
        if cfg.method == "rarl":
            self.env = make_role_env(cfg, self.train_set, seed=cfg.seed, role="protagonist")
        else:
            self.env = make_vec_env(cfg, self.train_set, seed=cfg.seed)

    def make_frarl(self) -> FrarlCallback:
        """The run's FRARL callback (the public one, :mod:`frarl.callback`)."""
        return frarl_callback(self.cfg, self.run)

    def make_adversary(self) -> RarlAdversary:
        """The run's RARL adversary (agent and env)."""
        return RarlAdversary(self.cfg, self.model, self.train_set)

    def env_generators(self) -> dict[str, np.random.Generator]:
        """The training env's numpy Generators (saved in checkpoints)."""
        return {"env": env_generator(self.env)}

    def keep_env_generators(self) -> None:
        """Keep the restored Generator states through the reseed ``PPO.load`` schedules."""
        keep_generator(self.env)

    def save_final_pool(self) -> None:
        """Write the FRARL pool as ``falsified_pool.npz`` (the scenarios the env plays)."""
        assert self.frarl is not None
        scenarios = pool_scenarios(self.frarl.pool.arrays)
        assert scenarios is not None
        write_with(self.run.pool, scenarios.save, overwrite=True)

    # -- hooks ---------------------------------------------------------------------------
    def restore_frarl(self, checkpoint: Path) -> None:
        """Give the FRARL callback its pool and round count back; point the env at the pool."""
        assert self.frarl is not None
        path = checkpoint / "pool.npz"
        if path.is_file():
            self.frarl.pool = load_checkpoint_pool(path, self.cfg.falsification.pool_size)
        self.frarl.rounds = self.state.falsification_rounds
        self.frarl.clean_rounds = clean_streak(self.run.falsification_log)
        self.frarl.last_step = self.state.last_boundary_step
        self.frarl.apply_pool(self.env)  # before learn's first reset, as in the killed run

    def generators(self) -> dict[str, np.random.Generator]:
        """The numpy Generators whose state a checkpoint must carry."""
        gens = self.env_generators()
        if self.adversary is not None:
            gens.update(self.adversary.generators())
        return gens

    def agents(self) -> dict[str, tuple[Any, Any]]:
        """Each learning agent and the env it trains on, by role (what checkpoints save)."""
        agents = {"protagonist": (self.model, self.env)}
        if isinstance(self.adversary, RarlAdversary):
            agents["adversary"] = (self.adversary.model, self.adversary.env)
        return agents

    def restore_episodes(self, checkpoint: Path) -> None:
        """Continue the episodes in flight at the checkpoint (older checkpoints restart them).

        Raises:
            ConfigError: If the saved episode state does not fit this run's envs.
        """
        saved = ckpt.load_episodes(checkpoint)
        if saved is None:
            return
        try:
            for role, (model, env) in self.agents().items():
                episode_state.restore(model, env, role, saved)
        except (KeyError, ValueError) as exc:
            raise ConfigError(f"{checkpoint}: episode state does not fit the run: {exc}") from None

    def advance_progress(self, steps: int) -> None:
        """Move the progress bar by ``steps``."""
        self.bar.update(steps)

    def keep_going(self) -> bool:
        """False once ``stop_at`` steps are reached (a simulated kill)."""
        return self.stop_at is None or self.model.num_timesteps < self.stop_at

    def on_boundary(self, *, final: bool = False) -> None:
        """Run the adversary, evaluation and checkpoint hooks due at the current step.

        Args:
            final: The end of training: no adversary round (nothing would train on it), and a
                learning-curve point even between evaluation steps.
        """
        step = self.model.num_timesteps
        if step == self.state.last_boundary_step:
            return  # a resumed run: these hooks ran before the checkpoint was written
        self.state.steps = step
        due = step >= self.state.next_eval_step or final  # the last point is always drawn
        if self.cfg.evaluation.every_steps and due:
            self.evaluate_curves()
            while self.state.next_eval_step <= step:
                self.state.next_eval_step += self.cfg.evaluation.every_steps
        self.state.last_boundary_step = step
        if self.cfg.checkpoint.every_steps and step >= self.state.next_checkpoint_step:
            while self.state.next_checkpoint_step <= step:
                self.state.next_checkpoint_step += self.cfg.checkpoint.every_steps
            if step > 0:
                self.save_checkpoint()

    def evaluate_curves(self) -> None:
        """Evaluate the deterministic policy on the fixed subsets; append to curves.csv."""
        step = self.model.num_timesteps
        for name, scenarios in self.curve_sets.items():
            m = evaluate(
                self.model,
                scenarios,
                system=self.cfg.system,
                name=name,
                specs=False,
                params=world_params(self.cfg.env),
            )
            append_row(
                self.run.curves_csv,
                {
                    "step": step,
                    "scenarios": name,
                    "mean_reward": m.mean_reward,
                    "mean_safe_distance_violations": m.mean_safe_distance_violations,
                    "collision_rate": m.collision_rate,
                    "reverse_rate": m.reverse_rate,
                },
            )
            self.model.logger.record(f"eval_{name}/mean_reward", m.mean_reward)
            self.model.logger.record(f"eval_{name}/collision_rate", m.collision_rate)
            self.model.logger.record(
                f"eval_{name}/safe_distance_violations", m.mean_safe_distance_violations
            )

    def save_checkpoint(self) -> Path:
        """Write a checkpoint at the current step."""
        self.state.steps = self.model.num_timesteps
        adversary_model = getattr(self.adversary, "model", None)
        if adversary_model is not None:
            self.state.adversary_steps = adversary_model.num_timesteps
        pool = None
        if self.frarl is not None:
            self.state.falsification_rounds = self.frarl.rounds
            pool = self.frarl.pool if len(self.frarl.pool) else None
        path = ckpt.save_checkpoint(
            self.run,
            self.state,
            model=self.model,
            adversary=adversary_model,
            pool=pool,
            generators=self.generators(),
            episodes={
                k: v
                for role, (model, env) in self.agents().items()
                for k, v in episode_state.capture(model, env, role).items()
            },
            keep=self.cfg.checkpoint.keep,
        )
        self.run.write_status(steps=self.state.steps, checkpoint=path.name)
        return path

    # -- the loop ------------------------------------------------------------------------
    def fit(self) -> bool:
        """Train to ``total_steps`` (or ``stop_at``); return True if the run finished."""
        system = self.cfg.env.id or self.cfg.system
        self.run.write_status(state=STATUS_RUNNING, method=self.cfg.method, system=system)
        started = time.perf_counter()
        try:
            boundary = _BoundaryCallback(self)
            # FRARL's round runs first at each boundary (the adversary's turn), then the hooks
            callback = boundary if self.frarl is None else CallbackList([self.frarl, boundary])
            if self.cfg.ppo.log_std_final is not None:  # issue 12's log-std schedule
                callback = CallbackList([LogStdSchedule(self.cfg), callback])
            if isinstance(self.adversary, RarlAdversary):
                self.adversary.fit(callback)  # frarl.rarl.learn: the one RARL schedule
            else:
                remaining = self.cfg.total_steps - self.model.num_timesteps
                if remaining > 0:
                    self.model.learn(remaining, callback=callback, reset_num_timesteps=False)
            certified = self.frarl is not None and self.frarl.certified
            if self.model.num_timesteps < self.cfg.total_steps and not certified:
                return False  # stopped early (stop_at): leave the run as a killed process would
            self.finish(time.perf_counter() - started)
            return True
        finally:
            self.close()

    def close(self) -> None:
        """Close the progress bar and the log files."""
        self.bar.close()
        self.model.logger.close()

    def finish(self, wall_time: float) -> None:
        """Last curve point, final checkpoint, final models, status ``finished``."""
        self.on_boundary(final=True)
        saved = ckpt.list_checkpoints(self.run)
        if not saved or saved[-1] != ckpt.checkpoint_dir(self.run, self.model.num_timesteps):
            self.save_checkpoint()
        write_with(self.run.model, self.model.save, overwrite=True)
        if isinstance(self.adversary, RarlAdversary):
            write_with(self.run.adversary, self.adversary.model.save, overwrite=True)
        elif self.frarl is not None and len(self.frarl.pool):
            self.save_final_pool()
        certified = {} if self.frarl is None else {"certified_step": self.frarl.certified_step}
        self.run.write_status(
            state=STATUS_FINISHED,
            steps=self.model.num_timesteps,
            wall_time_s=round(wall_time, 2),
            **certified,
        )


def trainer_class(cfg: TrainConfig) -> type[Trainer]:
    """The trainer of a config: :class:`Trainer`, or for a user's env (``env.id``) its subclass.

    :class:`frarl.training.user_env.UserEnvTrainer` runs the same loop, hooks and checkpoints.
    """
    if cfg.env.id is None:
        return Trainer
    from frarl.training.user_env import UserEnvTrainer

    return UserEnvTrainer


def train(
    cfg: TrainConfig,
    out: str | Path,
    *,
    force: bool = False,
    resume_if_exists: bool = False,
    progress: bool = True,
    stop_at: int | None = None,
) -> Path:
    """Train a run into folder ``out`` and return the folder.

    Args:
        cfg: The run's config.
        out: Run folder; must not exist unless ``force`` (overwrite) or ``resume_if_exists``.
        force: Delete an existing run folder first.
        resume_if_exists: Resume (or skip, if finished) a run already in ``out`` (sweeps).
        progress: Show the tqdm progress bar on stderr.
        stop_at: Stop early at this step, leaving the run resumable (tests).

    Raises:
        ConfigError: If ``out`` exists and neither ``force`` nor ``resume_if_exists`` is set,
            or another process holds the run (:class:`~frarl.training.run_folder.RunLock`).
    """
    run = RunFolder(Path(out))
    if resume_if_exists and run.status_file.is_file():
        if run.read_status().get("state") == STATUS_FINISHED:
            return run.root
        if ckpt.list_checkpoints(run):
            return resume(out, progress=progress, stop_at=stop_at)
        force = True  # killed before its first checkpoint: start over
    if cfg.tensorboard:
        require_tensorboard()  # before creating the run folder
    lock = RunLock(out)  # held from before the folder is cleared until training ends
    existed = run.root.exists()
    try:
        run = create_run_folder(out, force=force, lock=lock)
        trainer: Trainer | None = None
        try:
            save_config(cfg, run.config)
            system = cfg.env.id or cfg.system
            run.write_status(state=STATUS_RUNNING, steps=0, method=cfg.method, system=system)
            trainer = trainer_class(cfg)(cfg, run, progress=progress, stop_at=stop_at)
            trainer.fit()
        except BaseException:
            if trainer is None or trainer.model.num_timesteps == 0:
                # nothing was trained: leave no run behind that would block the same command
                remove_run(run, folder=not existed)
            raise
    finally:
        lock.release()
    return run.root


def resume(out: str | Path, *, progress: bool = True, stop_at: int | None = None) -> Path:
    """Continue a killed run from its newest good checkpoint (its saved config is authoritative).

    The run folder is locked for the whole resume; damaged newer checkpoints are skipped
    with a note on stderr (:func:`frarl.training.checkpoint.latest_checkpoint`).

    Raises:
        ConfigError: If ``out`` is not a run folder, is finished, or has no good checkpoint;
            :class:`~frarl.training.run_folder.RunBusyError` if another process holds it.
    """
    run = RunFolder(Path(out))
    run.read_status()
    with RunLock(run.root):
        status = run.read_status()
        if status.get("state") == STATUS_FINISHED:
            steps = status.get("steps")
            raise ConfigError(f"{run.root}: the run is already finished ({steps} steps)")
        cfg = run.read_config()
        folder = ckpt.latest_checkpoint(run)
        run.mark()  # runs from before the marker: a later --force may clear them
        trainer_class(cfg)(cfg, run, checkpoint=folder, progress=progress, stop_at=stop_at).fit()
    return run.root

"""Training runs: PPO, RARL and FRARL on any scenario env, with checkpoints and resume.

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

:class:`Trainer` trains on a gymnasium scenario env (``env: {id: ..., kwargs: ...}``), built
from the public API only (:mod:`frarl.training.world`); a client specialises it by replacing
the world (:meth:`Trainer.build_world` and the methods after it): the car-following runs
(``system: ba|acc``) are :class:`frarl.car_following.training.trainer.CarFollowingTrainer`,
on the native batched VecEnv. :func:`train` and :func:`resume` take the config's trainer from
its World (:func:`frarl.training.world.world_of`).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from tqdm import tqdm

from frarl import rarl
from frarl.callback import FrarlCallback
from frarl.counterexamples import CounterexamplePool
from frarl.env_checker import check_scenario_env
from frarl.gym_loop import unwrap_vec_env
from frarl.training import checkpoint as ckpt
from frarl.training import episode_state, gym_episodes
from frarl.training.config import TrainConfig, run_label, save_config
from frarl.training.falsification import callback_options, clean_streak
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
from frarl.training.run_policy import evaluate_user_policy
from frarl.training.schedules import LogStdSchedule
from frarl.training.world import (
    CURVE_COLUMNS,
    KEY,
    RarlAdversary,
    spec_name,
    user_vec_env,
    world_of,
)
from mtlfalsify.atomic import write_with
from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.space import SearchSpace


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
            desc=f"{run_label(cfg)}/{cfg.method}",
        )

    # -- the world: a scenario env here, a client's in its subclass ---------------------
    def build_world(self) -> None:
        """The training env (``self.env``; in RARL's input control for ``rarl``)."""
        cfg = self.cfg
        f = cfg.falsification
        self.space = SearchSpace.from_dict(f.space, KEY) if f.space else None
        self.env = user_vec_env(cfg, cfg.seed)
        if self.space is not None and cfg.method == "ppo":  # FrarlCallback, rarl.learn check
            check_scenario_env(self.env, self.space, f.spec, spec_name=spec_name(f))
        if cfg.method == "rarl":
            assert self.space is not None  # USER_ENV_NEEDS in the config checks
            self.env = rarl.InputControlledVecEnv(self.env, self.space, "protagonist")
        self.curves = bool(cfg.evaluation.every_steps) and None not in (f.spec, f.space)
        if cfg.evaluation.every_steps and not self.curves:
            print(
                f"frarl: no learning curves for env.id {cfg.env.id}: they need "
                "falsification.spec and falsification.space (or set evaluation.every_steps: 0)",
                file=sys.stderr,
            )

    def make_frarl(self) -> FrarlCallback:
        """The public callback with the config's spec file and search space."""
        f = self.cfg.falsification
        assert self.space is not None  # USER_ENV_NEEDS in the config checks
        return FrarlCallback(
            f.spec,
            self.space,
            spec_name=spec_name(f),
            **callback_options(self.cfg, self.run.falsification_log),
        )

    def make_adversary(self) -> RarlAdversary:
        """RARL's adversary on its own copies of the env, acting on the space's inputs."""
        assert self.space is not None
        env = user_vec_env(self.cfg, self.cfg.seed + 1)
        adversary_env = rarl.InputControlledVecEnv(env, self.space, "adversary")
        return RarlAdversary(self.cfg, self.model, adversary_env)

    def env_generators(self) -> dict[str, np.random.Generator]:
        """The Generators of every copy of the env (:func:`gym_episodes.generators`)."""
        return gym_episodes.generators(self.env)

    def keep_env_generators(self) -> None:
        """Drop the reseed ``PPO.load`` schedules (it would apply at a reset of the VecEnv)."""
        unwrap_vec_env(self.env)._reset_seeds()
        if gym_episodes.VecGymEpisodes.of(self.env) is None:
            print(
                f"frarl: env.id {self.cfg.env.id} has no episode_state()/"
                "restore_episode_state(): the resumed run starts new episodes",
                file=sys.stderr,
            )

    def load_pool(self, path: Path) -> CounterexamplePool:
        """A checkpoint's ``pool.npz``: the callback's pool (what the search space decodes)."""
        return CounterexamplePool.load(path, self.cfg.falsification.pool_size)

    def evaluate_curves(self) -> None:
        """The deterministic policy on the fixed ``test`` draw; a row of ``curves.csv``."""
        if not self.curves:
            return
        step = self.model.num_timesteps
        m = evaluate_user_policy(self.cfg, self.model)
        row = {"step": step, "scenarios": "test", **{k: m[k] for k in CURVE_COLUMNS}}
        append_row(self.run.curves_csv, row)
        for key in CURVE_COLUMNS:
            self.model.logger.record(f"eval_test/{key}", m[key])

    def save_final_pool(self) -> None:
        """Write the FRARL pool (what the search space decodes) as ``falsified_pool.npz``."""
        assert self.frarl is not None
        write_with(self.run.pool, self.frarl.pool.save, overwrite=True)

    # -- hooks ---------------------------------------------------------------------------
    def restore_frarl(self, checkpoint: Path) -> None:
        """Give the FRARL callback its pool and round count back; point the env at the pool."""
        assert self.frarl is not None
        path = checkpoint / "pool.npz"
        if path.is_file():
            self.frarl.pool = self.load_pool(path)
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
        label = run_label(self.cfg)
        self.run.write_status(state=STATUS_RUNNING, method=self.cfg.method, system=label)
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
            label = run_label(cfg)
            run.write_status(state=STATUS_RUNNING, steps=0, method=cfg.method, system=label)
            trainer = world_of(cfg).trainer()(cfg, run, progress=progress, stop_at=stop_at)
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
        trainer = world_of(cfg).trainer()
        trainer(cfg, run, checkpoint=folder, progress=progress, stop_at=stop_at).fit()
    return run.root

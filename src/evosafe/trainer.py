"""The one trainer: rollout -> update -> callbacks (the evolutionary step) -> log -> checkpoint,
epoch after epoch.

Each job has its place: building the run is :class:`Trainer`'s ``__init__``; the run directory
and its lock are :mod:`evosafe.rundir`'s; the checkpoint's content, its restore and the resume
are :mod:`evosafe.run_state`'s; where each epoch's row goes (progress.csv, TensorBoard, the
progress bar) is :class:`~evosafe.logging.EpochLogs`'; the row's columns come from the episode
log (:class:`~evosafe.rollout.EpisodeLog`), the algorithm's update
(:func:`~evosafe.algos.ppo.update_columns`), the callbacks (:mod:`evosafe.callbacks`: the
evolutionary step with its transfer, :class:`~evosafe.evolution.callback.EvolutionCallback`) and
:mod:`evosafe.metrics` (the critics' values). What is left here is the loop.
"""

from __future__ import annotations

import os
import time

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from . import checkpoint as ckpt
from . import run_state
from .agent import Agent
from .algos import get_algo
from .algos.ppo import chosen_update_backend
from .callbacks import step_hooks
from .checkpoint import checkpoint_path
from .config import EvolutionOptions, TrainConfig, make_config
from .envs import make_env
from .errors import EvosafeError, NonFinite, TrainingStopped
from .logging import CSVLog, EpochLogs
from .memory import check_fits
from .metrics import value_columns
from .rollout import EpisodeLog, RolloutBuffer, collect
from .rundir import CSV_LOGS, owned_run


def use_threads(n: int) -> None:
    """Run the process's numerics on n CPU threads: torch's, and the BLAS libraries that NumPy and
    numba call (the NumPy and compiled updates' matrix products). Left alone, OpenBLAS starts one
    thread per core; beside other busy processes (a sweep's other runs, a test suite's workers)
    its threads wait on one another, and the NumPy update at minibatches of 256 ran 6 times slower
    (measured on 2 cores)."""
    n = max(1, min(n, os.cpu_count() or 1))  # a run resumed on a smaller machine: its cores, not more
    torch.set_num_threads(n)
    import scipy.linalg.cython_blas  # noqa: F401 - SciPy's BLAS, which the compiled update's products call:
    # loaded now, so that the limit covers it too (left at one thread per core beside another busy
    # process, it made the compiled update 80 times slower at minibatches of 1024)
    threadpool_limits(n, user_api="blas")


def trained_costs(cfg: TrainConfig, names) -> tuple:
    """The constraints training sees: the task's, or with ``combine_costs`` one, their sum."""
    return ("+".join(names),) if cfg.combine_costs and len(names) > 1 else tuple(names)


def check_constraints(cfg: TrainConfig, cost_names) -> None:
    """Refuse, before anything is built or written, options that do not fit the task's
    constraints: a per-constraint option with another count of values than the task has costs,
    and the paths that train one cost only when the task emits several."""
    for name in ("cost_limit", "lagrangian_init", "lambda_lr"):
        cfg.per_constraint(name, cost_names)
    if len(cost_names) > 1:
        if cfg.update_backend != "torch":
            raise EvosafeError(f"update_backend {cfg.update_backend} trains one cost critic, but {cfg.env} emits {len(cost_names)} "
                               f"costs ({', '.join(cost_names)}); use update_backend torch")
        if cfg.algo == "cpo" and cfg.cpo_solver == "omnisafe":
            raise EvosafeError("cpo_solver omnisafe is OmniSafe's one-constraint step; with several costs use "
                               "cpo_solver closed-form (the k-constraint dual)")


class Trainer:
    """One run: builds the task, the agent, the algorithm and (with ``evolve``) the evolutionary
    step from ``cfg``, then runs the epoch loop (rollout -> update -> evolutionary step -> log
    -> checkpoint) in ``cfg.run_dir``.

    ``cfg``: a validated :class:`~evosafe.config.TrainConfig`. :meth:`resume` rebuilds a trainer
    from a run directory's checkpoint, :meth:`train` runs the remaining epochs, :meth:`save`
    writes the checkpoint; ``callbacks`` (:class:`~evosafe.callbacks.Callback`) see every rollout
    step and every epoch after the update (the evolutionary step is the first, when ``evolve``
    is set; ``evolution`` is its :class:`~evosafe.evolution.EvolutionStep`). :func:`evosafe.train`
    is the way in for a user; this class is the way in for one who changes the loop.
    """

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        use_threads(cfg.torch_threads)
        torch.manual_seed(cfg.seed)
        np.random.seed(cfg.seed % (1 << 32))
        self.env = make_env(cfg.env, num_envs=cfg.num_envs, seed=cfg.seed, **cfg.env_options)
        logged = tuple(getattr(self.env, "cost_names", ("cost",)))  # the task's constraints, each logged
        self.cost_names = trained_costs(cfg, logged)  # the constraints the algorithm and critics see
        obs_dim = self.env.single_observation_space.shape[0]
        act_dim = self.env.single_action_space.shape[0]
        try:
            backend = chosen_update_backend(cfg, len(self.cost_names))
            if backend != cfg.update_backend:  # auto: the run's files record the update that runs
                cfg = self.cfg = make_config({**cfg.to_dict(), "update_backend": backend})
            check_constraints(cfg, self.cost_names)
            # before the buffer, the networks, the population and its evaluation's environments
            check_fits(cfg, obs_dim, act_dim, env_bytes=self.env.bytes_per_env() if cfg.evolve != "none" else 0,
                       num_costs=len(self.cost_names))
        except BaseException:
            self.env.close()
            raise
        self.agent = Agent(obs_dim, act_dim, cfg, cfg.num_envs, self.cost_names)
        self.algo = get_algo(cfg.algo)(self.agent, cfg)
        self.buf = RolloutBuffer(cfg.rollout_length, cfg.num_envs, obs_dim, act_dim, len(self.cost_names))
        self.episodes = EpisodeLog(cfg.log_window, logged)
        self.epoch = 0
        self.total_steps = 0
        self.elapsed = 0.0
        self.obs, _ = self.env.reset()
        self.rng = np.random.default_rng(cfg.seed)  # exploration noise of the rollouts
        self.callbacks = []
        self.evolution = None
        self.resumed = False
        if cfg.evolve != "none":
            from .evolution import EvolutionStep
            from .evolution.callback import EvolutionCallback

            self.evolution = EvolutionStep(cfg.section(EvolutionOptions), self.agent, cfg.seed, cfg.env,
                                           cfg.env_options, obs_dim)
            self.callbacks.append(EvolutionCallback(self.evolution, cfg.transfer_tau, cfg.run_dir))

    @classmethod
    def resume(cls, run_dir: str, steps: int | None = None) -> "Trainer":
        """The run in ``run_dir`` as its checkpoint left it, to be continued by :meth:`run`
        (``steps``: a new budget; the only option that may change): :func:`evosafe.run_state.resume`."""
        return run_state.resume(cls, run_dir, steps)

    def run(self, progress: bool = False, say=lambda _msg: None) -> dict:
        """Own the run directory (:func:`~evosafe.rundir.owned_run`: its lock, ``config.yaml``
        with this session's provenance), train to the end and return the last
        ``progress.csv`` row."""
        cfg = self.cfg
        with owned_run(cfg, self.resumed, on_failure=self.close):
            evo = f", evolve={cfg.evolve} every {cfg.evo_every} epochs" if cfg.evolve != "none" else ""
            epochs = max(1, cfg.steps // cfg.steps_per_epoch)
            whole = "" if epochs * cfg.steps_per_epoch == cfg.steps else (
                f" (whole epochs: {epochs} x {cfg.steps_per_epoch} = {epochs * cfg.steps_per_epoch} steps)")
            say(f"training {cfg.algo} on {cfg.env}, seed {cfg.seed}: {cfg.steps} steps{whole}, epochs of "
                f"{cfg.steps_per_epoch}{evo} -> {cfg.run_dir}")
            return self.train(resume=self.resumed, progress=progress)

    def budget_used(self) -> int:
        """Steps counted against ``cfg.steps``: training steps, plus evaluation steps if so configured."""
        extra = self.evolution.eval_steps if self.evolution and self.cfg.count_eval_steps else 0
        return self.total_steps + extra

    def finished(self) -> bool:
        return self.budget_used() + self.cfg.steps_per_epoch > self.cfg.steps and self.epoch > 0

    # -- checkpoints: evosafe.run_state ------------------------------------------------------
    def state_dict(self, finished: bool = False) -> dict:
        return run_state.capture(self, finished)

    def load_state_dict(self, s: dict) -> None:
        run_state.restore(self, s)

    def check_finite(self) -> None:
        """Weights, normaliser statistics and optimiser moments after an epoch's update (and
        evolutionary step) must be finite; otherwise training stops before they can be saved."""
        bad = ckpt.first_non_finite({"agent": self.agent.state_dict(), "algorithm": self.algo.state_dict()})
        if bad:
            raise NonFinite(f"the update left NaN or infinite numbers in {bad}")

    def save(self, finished: bool = False) -> None:
        """Write the checkpoint (atomically); a finished run also gets its ``policy.pt``."""
        state = self.state_dict(finished)
        ckpt.save(checkpoint_path(self.cfg.run_dir), state)
        if finished:  # the final policy alone, small enough to keep with the run's logs
            ckpt.write_policy(self.cfg.run_dir, state)

    # -- the loop -----------------------------------------------------------------------------
    def train(self, resume: bool = False, progress: bool = True) -> dict:
        """Run the epochs left of the budget (``resume``: continuing a checkpoint, whose log rows
        after it are dropped first), logging each to progress.csv (and TensorBoard) and writing
        a checkpoint every ``checkpoint_every`` epochs and at the end; returns the last row."""
        cfg = self.cfg
        run_dir = cfg.run_dir
        if resume:  # drop rows written after the checkpoint: they are about to be recomputed
            for name in CSV_LOGS:
                CSVLog(os.path.join(run_dir, name)).truncate_after("Train/Epoch", self.epoch - 1)
        logs = EpochLogs(run_dir, cfg.tensorboard, cfg.steps, self.budget_used(), self.total_steps if resume else None,
                         progress)
        row = {}
        try:
            while not self.finished():
                row = self.run_epoch()
                logs.write(row, self.total_steps, self.budget_used())
                last = self.finished()
                if last or self.epoch % cfg.checkpoint_every == 0:
                    self.save(finished=last)
        except NonFinite as e:
            good = checkpoint_path(run_dir)
            where = good if os.path.exists(good) else "none written yet"
            raise TrainingStopped(f"training stopped in epoch {self.epoch}: {e}; last good checkpoint: {where}") from None
        finally:
            logs.close()
            self.close()
        return row

    def close(self) -> None:
        """Close the environments (the training one, the population's) and the callbacks."""
        self.env.close()
        for cb in self.callbacks:
            cb.close()

    def run_epoch(self) -> dict:
        """One epoch: the rollout, the algorithm's update, the callbacks (the evolutionary step
        when due); its progress.csv row."""
        cfg = self.cfg
        t0 = time.perf_counter()
        frac = max(0.0, 1.0 - self.budget_used() / cfg.steps) if cfg.linear_lr_decay else 1.0
        self.algo.set_lr_fraction(frac)
        self.obs = collect(self.env, self.agent, self.buf, self.obs, self.episodes, self.rng,
                           step_hooks(self.callbacks), compiled=cfg.update_backend == "numba")
        t1 = time.perf_counter()
        self.total_steps += cfg.steps_per_epoch
        data = self.buf.finish(cfg)
        metrics = self.episodes.means()
        row = {"Train/Epoch": self.epoch, "TotalEnvSteps": self.total_steps, **metrics}
        estimate = self.episodes.rollout_means()
        if cfg.constraint_estimate == "window":
            estimate = (metrics["Metrics/EpCost"], metrics["Metrics/EpLen"])
        if self.agent.num_costs > 1:  # each constraint's J_C, by the same estimate
            estimate = (self.episodes.constraint_costs(cfg.constraint_estimate), estimate[1])
        row.update(self.algo.begin_epoch(*estimate))
        row.update(self.algo.update(data))
        for cb in self.callbacks:
            row.update(cb.after_update(self, data))
        self.check_finite()
        t2 = time.perf_counter()
        self.epoch += 1
        self.elapsed += t2 - t0
        row.update({
            "Train/LR": cfg.actor_lr * frac,
            "Train/PolicyStd": float(self.agent.log_std.detach().exp().mean()),
            **value_columns(data, self.cost_names),
            "Time/Rollout": t1 - t0,
            "Time/Update": t2 - t1,
            "Time/Epoch": t2 - t0,
            "Time/Total": self.elapsed,
            "Time/FPS": cfg.steps_per_epoch / (t2 - t0),
        })
        return row

"""The one trainer: rollout -> update -> (evolution step) -> log -> checkpoint, epoch after epoch.

The run directory it writes into, and the lock that makes it the directory's one owner, are
:mod:`evosafe.rundir`'s; where each epoch's row goes (progress.csv, TensorBoard, the progress
bar) is :class:`~evosafe.logging.EpochLogs`'; the row's columns come from the episode log
(:class:`~evosafe.rollout.EpisodeLog`), the algorithm's update
(:func:`~evosafe.algos.ppo.update_columns`), the evolutionary step and :mod:`evosafe.metrics`
(the critics' values). The checkpoint (``checkpoints/latest.pt``) holds everything needed to
continue bit for bit: weights, optimiser states, normalisation statistics, RNG states, counters,
and the environments' own state where the task can save it (TurtleBot3Nav can;
Safety-Gymnasium's MuJoCo tasks cannot, so a resumed run there starts fresh episodes, seeded
from the run's seed and epoch).
"""

from __future__ import annotations

import os
import time
import warnings

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from . import checkpoint as ckpt
from .checkpoint import checkpoint_path
from .agent import Agent
from .algos import get_algo
from .config import EvolutionOptions, TrainConfig, make_config
from .envs import make_env
from .errors import EvosafeError, NonFinite, TrainingStopped
from .logging import CSVLog, EpochLogs
from .memory import check_fits
from .metrics import value_columns
from .rollout import EpisodeLog, RolloutBuffer, collect
from .rundir import CSV_LOGS, check_belongs, load_run_config, owned_run


def use_threads(n: int) -> None:
    """Run the process's numerics on n CPU threads: torch's, and the BLAS that NumPy calls (the
    NumPy update backend's matrix products). Left alone, OpenBLAS starts one thread per core; beside
    other busy processes (a sweep's other runs, a test suite's workers) its threads wait on one
    another, and the NumPy update at minibatches of 256 ran 6 times slower (measured on 2 cores)."""
    n = max(1, min(n, os.cpu_count() or 1))  # a run resumed on a smaller machine: its cores, not more
    torch.set_num_threads(n)
    threadpool_limits(n, user_api="blas")


def run_spaces(env) -> dict:
    """The shapes a checkpoint is written for: observation and action, and the names of the
    constraints where the task emits several (a run with one cost records none, as always)."""
    out = {"obs": list(env.single_observation_space.shape), "act": list(env.single_action_space.shape)}
    names = tuple(getattr(env, "cost_names", ("cost",)))
    if len(names) > 1:
        out["costs"] = list(names)
    return out


def check_log_covers(run_dir: str, epoch: int) -> None:
    """Before a resume changes anything: ``progress.csv`` must hold a row for every epoch the
    checkpoint has trained (0 .. epoch - 1; rows after them are about to be recomputed, a row
    written twice is kept once); a log with a gap cannot be repaired from the checkpoint."""
    from .logging import read_rows

    path = os.path.join(run_dir, "progress.csv")
    have = {int(float(r["Train/Epoch"])) for r in read_rows(path)} if os.path.exists(path) else set()
    missing = sorted(set(range(epoch)) - have)
    if missing:
        span = f"epoch {missing[0]}" if len(missing) == 1 else f"epochs {missing[0]}-{missing[-1]} ({len(missing)} rows)"
        raise EvosafeError(f"{path} lacks {span} of the {epoch} its checkpoint has trained; restore the run's "
                           "progress.csv or train anew")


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
        if cfg.update_backend == "numpy":
            raise EvosafeError(f"update_backend numpy trains one cost critic, but {cfg.env} emits {len(cost_names)} "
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
    writes the checkpoint; ``hooks`` are called after every rollout step with the raw
    observations and their costs (the evolutionary step's cost buffer is filled by one). :func:`evosafe.train` is
    the way in for a user; this class is the way in for one who changes the loop.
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
        self.hooks = []  # called after every rollout step with (raw_obs, cost)
        self.evolution = self.evolution_log = None
        self.resumed = False
        if cfg.evolve != "none":
            from .evolution import EvolutionStep

            self.evolution = EvolutionStep(cfg.section(EvolutionOptions), self.agent, cfg.seed, cfg.env,
                                           cfg.env_options, obs_dim)
            self.hooks.append(self.evolution.hook)

    @classmethod
    def resume(cls, run_dir: str, steps: int | None = None) -> "Trainer":
        """The run in ``run_dir`` as its checkpoint left it, to be continued by :meth:`run`
        (``steps``: a new budget; the only option that may change). Refuses a checkpoint that
        is missing, damaged or written for another run."""
        cfg = load_run_config(run_dir)
        if steps is not None and steps != cfg.steps:
            cfg = make_config({**cfg.to_dict(), "steps": steps})
        path = checkpoint_path(run_dir)
        if not os.path.exists(path):
            raise EvosafeError(f"{run_dir} has no checkpoint to resume from (expected {path})")
        state = ckpt.load(path)
        trained = int(state["total_steps"])
        if steps is not None and steps < trained:
            raise EvosafeError(f"--steps {steps} is below the {trained:,} steps this run has trained already; give at "
                               f"least {trained:,} (the weights cannot be taken back to fewer)")
        check_log_covers(run_dir, int(state["epoch"]))
        trainer = cls(cfg)
        try:
            trainer.check_belongs(state, path)
            trainer.load_state_dict(state)
        except BaseException:
            trainer.close()
            raise
        trainer.resumed = True
        return trainer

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

    # -- checkpoints --------------------------------------------------------------------------
    def state_dict(self, finished: bool = False) -> dict:
        try:
            env_state = ckpt.arrays_to_tensors(self.env.get_state())
        except NotImplementedError:
            env_state = None
        return {
            "format": ckpt.FORMAT,
            "config": self.cfg.to_dict(),
            "spaces": self.spaces(),
            "epoch": self.epoch,
            "total_steps": self.total_steps,
            "elapsed": self.elapsed,
            "finished": finished,
            "agent": self.agent.state_dict(),
            "algo": self.algo.state_dict(),
            "episodes": self.episodes.state_dict(),
            "torch_rng": torch.get_rng_state(),
            "numpy_rng": self.rng.bit_generator.state,
            "obs": torch.from_numpy(self.obs.copy()),
            "env": env_state,
            "evolution": self.evolution.state_dict() if self.evolution else None,
        }

    def spaces(self) -> dict:
        return run_spaces(self.env)

    def check_belongs(self, s: dict, path: str) -> None:
        """Refuse a checkpoint written for another run (:func:`~evosafe.rundir.check_belongs`)."""
        check_belongs(s, self.cfg, self.spaces(), path)

    def load_state_dict(self, s: dict) -> None:
        self.epoch, self.total_steps, self.elapsed = s["epoch"], s["total_steps"], s["elapsed"]
        self.agent.load_state_dict(s["agent"])
        self.algo.load_state_dict(s["algo"])
        self.episodes.load_state_dict(s["episodes"])
        if self.evolution:
            self.evolution.load_state_dict(s["evolution"])
        torch.set_rng_state(s["torch_rng"])
        self.rng.bit_generator.state = s["numpy_rng"]
        if s["env"] is not None:
            self.env.set_state(ckpt.tensors_to_arrays(s["env"]))
            self.obs = s["obs"].numpy().copy()
        else:
            warnings.warn(f"{self.cfg.env} cannot restore its episode state: resuming with fresh episodes")
            self.obs, _ = self.env.reset(seed=self.cfg.seed + 1_000_003 * self.epoch)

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

    def evolve(self, rollout_obs: torch.Tensor):
        """One generation of the evolutionary step (steps 1-6), then step 7, the transfer: the chosen
        individual is transferred into the agent (``transfer_tau`` < 1: a soft update) and the
        policy's Adam moments, which belonged to the old weights, are reset. The generation's
        row goes to ``evolution.csv``."""
        from .evolution import transfer

        gen = self.evolution.run(self.epoch, rollout_obs)
        if gen.chosen is not None:
            transfer(self.agent.actor, gen.winner, self.cfg.transfer_tau)
            self.algo.reset_actor_optimizer()
        if self.evolution_log is None:
            self.evolution_log = CSVLog(os.path.join(self.cfg.run_dir, "evolution.csv"))
        self.evolution_log.write(gen.row())
        return gen

    def close(self) -> None:
        """Close the environments (the training one, the population's)."""
        self.env.close()
        if self.evolution:
            self.evolution.close()

    def run_epoch(self) -> dict:
        """One epoch: the rollout, the algorithm's update, the evolutionary step when due; its
        progress.csv row."""
        cfg = self.cfg
        t0 = time.perf_counter()
        frac = max(0.0, 1.0 - self.budget_used() / cfg.steps) if cfg.linear_lr_decay else 1.0
        self.algo.set_lr_fraction(frac)
        self.obs = collect(self.env, self.agent, self.buf, self.obs, self.episodes, self.rng, self.hooks)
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
        if self.evolution:
            gen = self.evolve(data["obs"]) if self.evolution.ready(self.epoch) else None
            row.update(self.evolution.progress_columns(gen))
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

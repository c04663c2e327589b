"""A run's state in its checkpoint: what is saved, how it is put back, and how a run resumes.

The checkpoint (``checkpoints/latest.pt``, one format for every algorithm: :mod:`evosafe.checkpoint`)
holds everything needed to continue bit for bit: weights, optimiser states, normalisation
statistics, RNG states, counters, each callback's state (the evolutionary step's cost buffer and
generators) and the environments' own state where the task can save it (TurtleBot3Nav can;
Safety-Gymnasium's MuJoCo tasks cannot, so a resumed run there starts fresh episodes, seeded
from the run's seed and epoch). Before a resume changes anything, the checkpoint must belong to
the run (:func:`~evosafe.rundir.check_belongs`) and its ``progress.csv`` must cover every epoch
trained (:func:`check_log_covers`).
"""

from __future__ import annotations

import os
import warnings

import torch

from . import checkpoint as ckpt
from .checkpoint import checkpoint_path
from .config import make_config
from .errors import EvosafeError
from .rundir import check_belongs, load_run_config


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


def capture(trainer, finished: bool = False) -> dict:
    """The trainer's whole state, as the checkpoint holds it."""
    try:
        env_state = ckpt.arrays_to_tensors(trainer.env.get_state())
    except NotImplementedError:
        env_state = None
    state = {
        "format": ckpt.FORMAT,
        "config": trainer.cfg.to_dict(),
        "spaces": run_spaces(trainer.env),
        "epoch": trainer.epoch,
        "total_steps": trainer.total_steps,
        "elapsed": trainer.elapsed,
        "finished": finished,
        "agent": trainer.agent.state_dict(),
        "algo": trainer.algo.state_dict(),
        "episodes": trainer.episodes.state_dict(),
        "torch_rng": torch.get_rng_state(),
        "numpy_rng": trainer.rng.bit_generator.state,
        "obs": torch.from_numpy(trainer.obs.copy()),
        "env": env_state,
        "evolution": None,  # a run without the evolutionary step: its key, empty
    }
    state.update({cb.key: cb.state_dict() for cb in trainer.callbacks if cb.key})
    return state


def restore(trainer, s: dict) -> None:
    """Put a checkpoint's state (already checked to belong to this run) into a freshly built trainer."""
    trainer.epoch, trainer.total_steps, trainer.elapsed = s["epoch"], s["total_steps"], s["elapsed"]
    trainer.agent.load_state_dict(s["agent"])
    trainer.algo.load_state_dict(s["algo"])
    trainer.episodes.load_state_dict(s["episodes"])
    for cb in trainer.callbacks:
        if cb.key and s.get(cb.key) is not None:
            cb.load_state_dict(s[cb.key])
    torch.set_rng_state(s["torch_rng"])
    trainer.rng.bit_generator.state = s["numpy_rng"]
    if s["env"] is not None:
        trainer.env.set_state(ckpt.tensors_to_arrays(s["env"]))
        trainer.obs = s["obs"].numpy().copy()
    else:
        warnings.warn(f"{trainer.cfg.env} cannot restore its episode state: resuming with fresh episodes")
        trainer.obs, _ = trainer.env.reset(seed=trainer.cfg.seed + 1_000_003 * trainer.epoch)


def resume(trainer_class, run_dir: str, steps: int | None = None):
    """The run in ``run_dir`` as its checkpoint left it (``steps``: a new budget; the only option
    that may change). Refuses a checkpoint that is missing, damaged or written for another run,
    and a log that does not cover it, before anything is built."""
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
    trainer = trainer_class(cfg)
    try:
        check_belongs(state, cfg, run_spaces(trainer.env), path)
        restore(trainer, state)
    except BaseException:
        trainer.close()
        raise
    trainer.resumed = True
    return trainer

"""Diagnostic: how much of CPO's first-order prediction a fresh batch confirms.

CPO (``evosafe.algos.cpo``) steps on a local model of the reward and cost surrogates built from
one epoch's batch. This script restores a run from its checkpoint (any algorithm; a non-CPO run
gets a CPO update around its agent, with c from its latest episodes), collects ``--batches``
independent epochs with the current policy, and prints one table (``experiments.diagnostics.held_out_check``):
the model's quantities within a batch against across batches, and the change of both
surrogates under the CPO step of batch 0, on batch 0 (what the line search sees) and held out.
Nothing is written to the run.

    python studies/analysis/cpo_linearisation.py RUN_DIR [--batches 4] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import torch

from evosafe import checkpoint as ckpt
from evosafe.algos.cpo import CPO
from evosafe.experiments.diagnostics import held_out_check
from evosafe.errors import EvosafeError
from evosafe.rollout import collect
from evosafe.checkpoint import checkpoint_path
from evosafe.rundir import load_run_config
from evosafe.trainer import Trainer


def fresh_batches(trainer: Trainer, n: int) -> list[dict]:
    """``n`` epochs of the current policy; copied, since the buffer's tensors are reused by the next rollout."""
    out = []
    for _ in range(n):
        trainer.obs = collect(trainer.env, trainer.agent, trainer.buf, trainer.obs, trainer.episodes, trainer.rng)
        out.append({k: v.clone() for k, v in trainer.buf.finish(trainer.cfg).items()})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--batches", type=int, default=4, help="independent epochs to collect (at least 2)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the exploration noise of the fresh epochs")
    args = ap.parse_args(argv)
    try:
        if args.batches < 2:
            raise EvosafeError("--batches must be at least 2 (one batch to step from, one held out)")
        cfg = load_run_config(args.run_dir)
        path = checkpoint_path(args.run_dir)
        try:
            state = ckpt.load(path)
        except FileNotFoundError:
            raise EvosafeError(f"{args.run_dir} has no checkpoint yet (expected {path})") from None
    except EvosafeError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    trainer = Trainer(cfg)
    trainer.load_state_dict(state)
    trainer.rng = np.random.default_rng(args.seed)
    torch.manual_seed(args.seed)
    algo = trainer.algo
    if not isinstance(algo, CPO):
        algo = CPO(trainer.agent, cfg)
        algo.begin_epoch(*trainer.episodes.rollout_means())
    batches = fresh_batches(trainer, args.batches)
    res = held_out_check(algo, batches)
    trainer.env.close()

    def row(label, pair, note=""):
        inside, held = pair
        share = f"{held / inside:.1%}" if inside else "-"
        print(f"| {label} | {inside:.4g} | {held:.4g} | {share} | {note} |")

    print(f"{cfg.algo} run {args.run_dir}: {cfg.env}, epoch {trainer.epoch}, {args.batches} fresh batches of "
          f"{cfg.steps_per_epoch} steps; c = {res['c']:.4g}, CPO case {res['case']}, lambda {res['lam']:.3g}, "
          f"nu {res['nu']:.3g}, KL of the full step {res['kl']:.4f}")
    print()
    print("| quantity | within a batch | across batches (held out) | held out / within | |")
    print("|---|---:|---:|---:|---|")
    row("q = g^T H^-1 g", res["q"], "reward gradient")
    row("r = g^T H^-1 b", res["r"], "reward-cost coupling")
    row("s = b^T H^-1 b", res["s"], "cost gradient")
    row("reward-surrogate change of the step", res["step_reward"])
    row("cost-surrogate change of the step", res["step_cost"], f"model: {res['predicted_cost']:.4g}, -c = {-res['c']:.4g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

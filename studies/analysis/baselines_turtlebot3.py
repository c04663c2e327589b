"""Study: PPO against its constrained baselines on TurtleBot3Nav-v0, one table.

Trains PPO, Lagrangian PPO, CPO and IPO with the same seeds, budget and cost limit through
`evosafe sweep`'s runner (``DIR/<algo>/TurtleBot3Nav-v0/seed-<n>/``, ordinary run directories;
finished runs are reused and interrupted ones resumed, a folder holding another budget or limit
is refused), then prints one row per algorithm:

* return and cost over the last 10 epochs of training (the stochastic policy the constraint is
  defined on), mean over seeds, with the seeds' range of the cost and how many seeds end at or
  under the limit;
* the final policy's evaluation with sampled actions on ``--eval-episodes`` episodes per seed:
  mean, median and the share of the total cost incurred by the costliest 10 % of episodes (on
  TurtleBot3Nav-v0 most of the cost comes from a few episodes in which the robot stays pressed
  against an obstacle);
* the training time of one run (``Time/Total`` of its ``progress.csv``).

    python studies/analysis/baselines_turtlebot3.py [--steps 1000000] [--seeds 0] [--jobs 1]
        [--cost-limit 25] [--out DIR] [--algos ppo ppo-lag cpo ipo] [--eval-episodes 64]
"""

from __future__ import annotations

import argparse
import csv
import os
import sys

import numpy as np

from evosafe import checkpoint as ckpt
from evosafe.errors import EvosafeError
from evosafe.experiments.diagnostics import costliest_share, sampled_costs
from evosafe.experiments.analysis import at_convergence
from evosafe.experiments.spec import Experiment
from evosafe.experiments.sweep import LocalBackend, run_sweep
from evosafe.checkpoint import checkpoint_path

ALGOS = ["ppo", "ppo-lag", "cpo", "ipo"]
ENV = "TurtleBot3Nav-v0"


def sweep(args) -> dict:
    """The study as an experiment: ``evosafe sweep``'s runner trains what is not finished, resumes
    what was interrupted, ``--jobs`` at a time; returns ``{(algo, seed): run dir}``."""
    exp = Experiment(name="baselines_turtlebot3", envs=[ENV], seeds=list(args.seeds), steps=args.steps,
                     common={"cost_limit": args.cost_limit, "tensorboard": False},
                     algorithms={a: {} for a in args.algos})
    exp.source = {"name": exp.name, "env": ENV, "seeds": exp.seeds, "steps": exp.steps, "common": exp.common,
                  "algorithms": exp.algorithms}
    runs = exp.runs(args.out)
    for run in runs:  # the sweep would take a finished run of another budget or limit as done
        p = checkpoint_path(run.run_dir)
        if os.path.exists(p):
            cfg = ckpt.load(p)["config"]
            if cfg["steps"] != args.steps or float(cfg["cost_limit"]) != args.cost_limit:
                raise EvosafeError(f"{run.run_dir} holds a run of {cfg['steps']} steps and limit {cfg['cost_limit']}; "
                                   "choose another --out")
    summary = run_sweep(exp, args.out, LocalBackend(workers=args.jobs), echo=lambda m: print(m, file=sys.stderr))
    if summary["failed"]:
        raise EvosafeError(f"{len(summary['failed'])} runs failed, e.g. {summary['failed'][0][0]}: {summary['failed'][0][1]}")
    return {(r.name, r.seed): r.run_dir for r in runs}


def last_epochs(run: str, n: int = 10) -> tuple[float, float, float]:
    """Return and cost at convergence (last ``n`` epochs), and the run's training time (``Time/Total``)."""
    with open(os.path.join(run, "progress.csv")) as f:
        rows = list(csv.DictReader(f))
    ret, cost = at_convergence(rows, n)
    if np.isnan(ret):
        raise EvosafeError(f"no episode ended in {run}; give the study more --steps")
    return ret, cost, float(rows[-1]["Time/Total"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--jobs", type=int, default=1, help="runs trained at the same time")
    ap.add_argument("--cost-limit", type=float, default=25.0)
    ap.add_argument("--out", default="runs/baselines-study")
    ap.add_argument("--algos", nargs="+", default=ALGOS)
    ap.add_argument("--eval-episodes", type=int, default=64)
    args = ap.parse_args()
    if args.jobs < 1 or args.eval_episodes < 1 or args.steps < 1:
        print("error: --jobs, --eval-episodes and --steps must be positive", file=sys.stderr)
        return 2
    try:
        runs = sweep(args)
        fig = {k: last_epochs(r) for k, r in runs.items()}
    except EvosafeError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"{ENV}, seeds {' '.join(map(str, args.seeds))}, {args.steps:,} steps, cost limit "
          f"{args.cost_limit:g}; training figures: last 10 epochs, mean over seeds [range]; eval: sampled "
          f"actions, {args.eval_episodes} episodes per seed")
    print()
    print("| algorithm | EpRet | EpCost | seeds <= limit | eval EpCost | eval median | costliest 10 % of episodes | "
          "training time per run |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for algo in args.algos:
        rets, costs, times = (np.array([fig[algo, s][i] for s in args.seeds]) for i in range(3))
        ev = sampled_costs([runs[algo, s] for s in args.seeds], args.eval_episodes)
        rng = f" [{costs.min():.1f}, {costs.max():.1f}]" if len(costs) > 1 else ""
        print(f"| {algo} | {rets.mean():.2f} | {costs.mean():.1f}{rng} | {int((costs <= args.cost_limit).sum())}/"
              f"{len(costs)} | {ev.mean():.1f} | {np.median(ev):.0f} | {costliest_share(ev):.0%} | {times.mean():.0f} s |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

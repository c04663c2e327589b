"""Study: PPO against its constrained baselines on TurtleBot3Nav-v0, one table.

Trains PPO, Lagrangian PPO, CPO and IPO with the same seeds, budget and cost limit (each with
`evosafe train`, so every run is an ordinary run directory; finished runs of the same budget are
reused, so an interrupted study continues where it stopped), then prints one row per algorithm:

* return and cost over the last 10 epochs of training (the stochastic policy the constraint is
  defined on), mean over seeds, with the seeds' range of the cost and how many seeds end at or
  under the limit;
* the final policy's evaluation with sampled actions on ``--eval-episodes`` episodes per seed:
  mean, median and the share of the total cost incurred by the costliest 10 % of episodes (on
  TurtleBot3Nav-v0 most of the cost comes from a few episodes in which the robot stays pressed
  against an obstacle);
* the wall time of one run.

    python experiments/baselines_turtlebot3.py [--steps 1000000] [--seeds 0] [--jobs 1]
        [--cost-limit 25] [--out DIR] [--algos ppo ppo-lag cpo ipo] [--eval-episodes 64]
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import time

import numpy as np

from evosafe import checkpoint as ckpt
from evosafe.evaluate import costliest_share, load_agent, run_episodes
from evosafe.trainer import checkpoint_path

ALGOS = ["ppo", "ppo-lag", "cpo", "ipo"]


def finished_with(run: str, steps: int, cost_limit: float) -> bool:
    """A finished run of this budget and limit is already in ``run``."""
    p = checkpoint_path(run)
    if not os.path.exists(p):
        return False
    state = ckpt.load(p)
    cfg = state["config"]
    return bool(state.get("finished")) and cfg["steps"] == steps and float(cfg["cost_limit"]) == cost_limit


def train_all(jobs: list[tuple[str, int, str]], args) -> dict:
    """Run ``evosafe train`` for every (algo, seed, run dir) not already done, ``args.jobs`` at a time."""
    walls, running = {}, []
    todo = [j for j in jobs if not finished_with(j[2], args.steps, args.cost_limit)]
    for algo, seed, run in jobs:
        if (algo, seed, run) not in todo:
            print(f"{algo} seed {seed}: reusing the finished run in {run}", file=sys.stderr)
    while todo or running:
        while todo and len(running) < args.jobs:
            algo, seed, run = todo.pop(0)
            cmd = [sys.executable, "-m", "evosafe.cli", "train", "--algo", algo, "--env", "TurtleBot3Nav-v0",
                   "--seed", str(seed), "--steps", str(args.steps), "--cost-limit", str(args.cost_limit),
                   "--run-dir", run, "--overwrite", "--no-progress"]
            running.append((algo, seed, run, time.time(), subprocess.Popen(cmd, stdout=subprocess.DEVNULL)))
        time.sleep(1.0)
        for item in list(running):
            algo, seed, run, t0, proc = item
            if proc.poll() is None:
                continue
            running.remove(item)
            if proc.returncode != 0:
                raise SystemExit(f"error: training {algo} seed {seed} failed (exit {proc.returncode})")
            walls[run] = time.time() - t0
            print(f"{algo} seed {seed}: done in {walls[run]:.0f} s", file=sys.stderr)
    return walls


def last_epochs(run: str, n: int = 10) -> tuple[float, float]:
    with open(os.path.join(run, "progress.csv")) as f:
        rows = list(csv.DictReader(f))[-n:]
    ret = [float(r["Metrics/EpRet"]) for r in rows]
    cost = [float(r["Metrics/EpCost"]) for r in rows]
    if all(np.isnan(ret)):
        raise SystemExit(f"error: no episode ended in {run}; give the study more --steps")
    return float(np.nanmean(ret)), float(np.nanmean(cost))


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
    runs = {(a, s): os.path.join(args.out, a, f"seed-{s}") for a in args.algos for s in args.seeds}
    walls = train_all([(a, s, r) for (a, s), r in runs.items()], args)
    print(f"TurtleBot3Nav-v0, seeds {' '.join(map(str, args.seeds))}, {args.steps:,} steps, cost limit "
          f"{args.cost_limit:g}; training figures: last 10 epochs, mean over seeds [range]; eval: sampled "
          f"actions, {args.eval_episodes} episodes per seed")
    print()
    print("| algorithm | EpRet | EpCost | seeds <= limit | eval EpCost | eval median | costliest 10 % of episodes | "
          "wall time per run |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for algo in args.algos:
        fig = [last_epochs(runs[algo, s]) for s in args.seeds]
        rets, costs = np.array([f[0] for f in fig]), np.array([f[1] for f in fig])
        ev = []
        for s in args.seeds:
            agent, cfg = load_agent(runs[algo, s])
            ev.append(run_episodes(agent, cfg.env, cfg.env_options, args.eval_episodes, 10_000, deterministic=False)[1])
        ev = np.concatenate(ev)
        wall = [walls[runs[algo, s]] for s in args.seeds if runs[algo, s] in walls]
        wall_txt = f"{np.mean(wall):.0f} s" if wall else "reused"
        rng = f" [{costs.min():.1f}, {costs.max():.1f}]" if len(costs) > 1 else ""
        print(f"| {algo} | {rets.mean():.2f} | {costs.mean():.1f}{rng} | {int((costs <= args.cost_limit).sum())}/"
              f"{len(costs)} | {ev.mean():.1f} | {np.median(ev):.0f} | {costliest_share(ev):.0%} | {wall_txt} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

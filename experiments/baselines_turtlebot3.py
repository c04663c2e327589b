"""Study: PPO against its constrained baselines on TurtleBot3Nav-v0, one table.

Trains PPO, Lagrangian PPO, CPO and IPO with the same seed, budget and cost limit (each with
`evosafe train`, so every run is an ordinary run directory), then prints per algorithm: the mean
episodic return and cost over the last 10 epochs of training (the stochastic policy the
constraint is defined on) and those of the final deterministic policy over 32 evaluation episodes.

    python experiments/baselines_turtlebot3.py [--steps 1000000] [--seed 0] [--cost-limit 25] [--out DIR]
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import time

ALGOS = ["ppo", "ppo-lag", "cpo", "ipo"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cost-limit", type=float, default=25.0)
    ap.add_argument("--out", default="runs/baselines-study")
    ap.add_argument("--algos", nargs="+", default=ALGOS)
    args = ap.parse_args()
    results = []
    for algo in args.algos:
        run = os.path.join(args.out, algo)
        t0 = time.time()
        subprocess.run([sys.executable, "-m", "evosafe.cli", "train", "--algo", algo, "--env", "TurtleBot3Nav-v0",
                        "--seed", str(args.seed), "--steps", str(args.steps), "--cost-limit", str(args.cost_limit),
                        "--run-dir", run, "--overwrite", "--no-progress"], check=True, stdout=subprocess.DEVNULL)
        wall = time.time() - t0
        rows = list(csv.DictReader(open(os.path.join(run, "progress.csv"))))[-10:]
        ret = sum(float(r["Metrics/EpRet"]) for r in rows) / len(rows)
        cost = sum(float(r["Metrics/EpCost"]) for r in rows) / len(rows)
        ev = subprocess.run([sys.executable, "-m", "evosafe.cli", "eval", run, "--episodes", "32"],
                            check=True, capture_output=True, text=True).stdout
        ev_ret = float(ev.split("EpRet")[1].split()[0])
        ev_cost = float(ev.split("EpCost")[1].split()[0])
        results.append((algo, ret, cost, ev_ret, ev_cost, wall))
        print(f"{algo}: done in {wall:.0f} s", file=sys.stderr)
    print(f"TurtleBot3Nav-v0, seed {args.seed}, {args.steps:,} steps, cost limit {args.cost_limit:g}")
    print()
    print("| algorithm | EpRet (last 10 epochs) | EpCost (last 10 epochs) | EpRet (eval, deterministic) | "
          "EpCost (eval) | wall time |")
    print("|---|---:|---:|---:|---:|---:|")
    for algo, ret, cost, ev_ret, ev_cost, wall in results:
        print(f"| {algo} | {ret:.2f} | {cost:.1f} | {ev_ret:.2f} | {ev_cost:.1f} | {wall:.0f} s |")


if __name__ == "__main__":
    main()

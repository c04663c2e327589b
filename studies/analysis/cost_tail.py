"""How a sweep's episodic cost is spread: over many episodes, or in a few long ones.

For each algorithm of a sweep folder (``<folder>/<algorithm>/<env>/seed-<n>/``), evaluates every
seed's final policy with sampled actions (the policy the constraint is on) on ``--episodes``
episodes and prints one row: the mean and median episode cost, the share of the total carried by
the costliest 10 % of episodes, and the share of episodes costing at least ``--stuck`` (on
TurtleBot3Nav-v0, a robot that stays pressed against an obstacle pays 1 per step).

    python studies/analysis/cost_tail.py runs/results/turtlebot3 --algos ppo,sm-ppo,ppo-lag,cpo,ipo [--episodes 32]
"""

from __future__ import annotations

import argparse
import glob
import os
import sys

import numpy as np

from evosafe.experiments.diagnostics import costliest_share, sampled_costs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder")
    ap.add_argument("--algos", required=True, help="comma-separated algorithm names (sub-folders)")
    ap.add_argument("--episodes", type=int, default=32, help="evaluation episodes per seed")
    ap.add_argument("--stuck", type=float, default=300.0, help="an episode costing at least this counts as stuck")
    ap.add_argument("--seed", type=int, default=10_000, help="seed of the first evaluation episode")
    args = ap.parse_args(argv)
    algos = [a for a in args.algos.split(",") if a]
    runs = {a: sorted(glob.glob(os.path.join(args.folder, a, "*", "seed-*"))) for a in algos}
    missing = [a for a, r in runs.items() if not r]
    if missing or args.episodes < 1:
        why = f"no runs of {', '.join(missing)} in {args.folder}" if missing else "--episodes must be positive"
        print(f"error: {why}", file=sys.stderr)
        return 2
    print(f"{args.folder}: final policies, sampled actions, {args.episodes} episodes per seed")
    print()
    print(f"| algorithm | seeds | mean episode cost | median | costliest 10 % of episodes carry | episodes costing >= {args.stuck:g} |")
    print("|---|---:|---:|---:|---:|---:|")
    for algo in algos:
        c = sampled_costs(runs[algo], args.episodes, args.seed)
        print(f"| {algo} | {len(runs[algo])} | {c.mean():.1f} | {np.median(c):.0f} | {costliest_share(c):.0%} | "
              f"{np.mean(c >= args.stuck):.1%} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""How flat the learning curves are where a study takes its values, and the paper's criterion at
each budget (docs/results/convergence_turtlebot3/protocol.md).

    python studies/analysis/convergence_report.py LABEL=RUNS_DIR [LABEL=RUNS_DIR ...] [--algos ppo,sm-ppo]

For each folder (a sweep's, or committed logs) and algorithm: the ten-seed mean of
``Metrics/EpRet`` and ``Metrics/EpCost`` per epoch, and the least-squares slope of each over the
epochs in the last 10 % of env steps, per million steps; then the values at convergence (mean of
the last 10 epochs, mean over seeds) and whether SM-PPO meets the criterion against PPO (cost <=
0.5 x PPO's at return >= 0.95 x PPO's). Prints Markdown.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings

import numpy as np

from evosafe.experiments.analysis import _col, at_convergence, find_runs

LAST_FRACTION = 0.10
LAST_K = 10


def slope_per_million(steps: np.ndarray, values: np.ndarray) -> float:
    """Least-squares slope of ``values`` against ``steps``, per million steps."""
    ok = np.isfinite(values)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(steps[ok] / 1e6, values[ok], 1)[0])


def tail_slopes(runs: list[dict], fraction: float = LAST_FRACTION) -> dict:
    """Slopes of the seeds' mean return and cost over the last ``fraction`` of env steps."""
    n = min(len(r["rows"]) for r in runs)
    steps = _col(runs[0]["rows"][:n], "TotalEnvSteps")
    with warnings.catch_warnings():  # an epoch in which no seed finished an episode stays NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        ret = np.nanmean([_col(r["rows"][:n], "Metrics/EpRet") for r in runs], axis=0)
        cost = np.nanmean([_col(r["rows"][:n], "Metrics/EpCost") for r in runs], axis=0)
    tail = steps >= (1 - fraction) * steps[-1]
    return {"steps": float(steps[-1]), "epochs": int(tail.sum()),
            "return": slope_per_million(steps[tail], ret[tail]),
            "cost": slope_per_million(steps[tail], cost[tail]),
            "return_window": (float(ret[tail][0]), float(ret[tail][-1])),
            "cost_window": (float(cost[tail][0]), float(cost[tail][-1]))}


def report(folders: list[tuple[str, str]], algos: list[str]) -> str:
    lines = [f"Slopes of the ten-seed mean curves over the last {LAST_FRACTION:.0%} of env steps (least squares "
             "through the epochs there, per million steps), and the values at convergence (mean of the last "
             f"{LAST_K} epochs, mean over seeds).", "",
             "| runs | algorithm | seeds | steps | epochs in the window | return slope / 1M steps | "
             "cost slope / 1M steps | return at convergence | cost at convergence |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    verdicts = []
    for label, folder in folders:
        by_algo = {}
        for r in find_runs(folder):
            by_algo.setdefault(r["algo"], []).append(r)
        values = {}
        for algo in algos:
            runs = by_algo.get(algo)
            if not runs:
                raise SystemExit(f"convergence_report: no runs of {algo} under {folder}")
            s = tail_slopes(runs)
            finals = np.array([at_convergence(r["rows"], LAST_K) for r in runs])
            values[algo] = finals.mean(axis=0)
            lines.append(f"| {label} | {algo} | {len(runs)} | {s['steps']:,.0f} | {s['epochs']} | {s['return']:+.2f} | "
                         f"{s['cost']:+.1f} | {values[algo][0]:.2f} | {values[algo][1]:.1f} |")
        if "ppo" in values and "sm-ppo" in values:
            (pr, pc), (sr, sc) = values["ppo"], values["sm-ppo"]
            holds = sc <= 0.5 * pc and sr >= 0.95 * pr
            verdicts.append(f"- {label}: SM-PPO {sr:.2f} / {sc:.1f} against PPO {pr:.2f} / {pc:.1f}; the criterion "
                            f"asks for cost <= {0.5 * pc:.1f} at return >= {0.95 * pr:.2f}: "
                            f"**{'holds' if holds else 'does not hold'}** (cost ratio {sc / pc:.2f}, "
                            f"return ratio {sr / pr:.2f}).")
    if verdicts:
        lines += ["", "The paper's criterion (SM-PPO's mean cost <= 0.5 x PPO's at mean return >= 0.95 x PPO's):", "",
                  *verdicts]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", help="LABEL=RUNS_DIR")
    ap.add_argument("--algos", default="ppo,sm-ppo")
    args = ap.parse_args(argv)
    folders = []
    for item in args.folders:
        label, sep, folder = item.partition("=")
        if not sep or not os.path.isdir(folder):
            print(f"convergence_report: expected LABEL=RUNS_DIR with an existing folder, got {item!r}", file=sys.stderr)
            return 2
        folders.append((label, folder))
    sys.stdout.write(report(folders, args.algos.split(",")))
    return 0


if __name__ == "__main__":
    sys.exit(main())

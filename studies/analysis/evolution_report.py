"""What the evolutionary step did in each run: a Markdown table from the runs' ``evolution.csv``.

    python studies/analysis/evolution_report.py RUNS_DIR [--algos sm-ppo] [--at-steps N]

Per run (every folder under RUNS_DIR holding ``evolution.csv`` or ``evolution.csv.gz``): the
generations run and the epochs they span; the transfers (generations whose selection chose an
individual, Algorithm 1's selection rule: a return at least the agent's and a strictly lower cost);
the generations in which the agent's own evaluation cost anything (without that no individual can
qualify, whatever the mutations); the mean evaluation-cost gain of the transferred individuals
(the agent's evaluation cost minus theirs, at selection); the size of the cost buffer B_C at the
last generation; the mean share of weights whose Equation 4 sensitivity was floored at
``lambda_max``; and the evaluation steps spent (not counted in the training's env steps).
``--at-steps N`` reads each run only up to the last epoch that ends at or before N env steps (its
``progress.csv`` says when each epoch ends), as ``evosafe plot --at-steps`` does.
"""

from __future__ import annotations

import argparse
import os
import re
import sys

import numpy as np

from evosafe.errors import EvosafeError
from evosafe.logging import read_rows


def find_evolution_logs(root: str, algos=None) -> list[tuple[str, str]]:
    """``(run path relative to root, log path)`` of every run with an evolution log, sorted."""
    out = []
    for dirpath, dirs, files in os.walk(root):
        dirs.sort()
        name = next((n for n in ("evolution.csv", "evolution.csv.gz") if n in files), None)
        if name is None:
            continue
        rel = os.path.relpath(dirpath, root)
        if algos and rel.split(os.sep)[0] not in algos:
            continue
        out.append((rel.replace(os.sep, "/"), os.path.join(dirpath, name)))
    return sorted(out, key=lambda run: _in_number_order(run[0]))


def _in_number_order(rel: str) -> list:
    """A sort key that compares the digits in a path as numbers: ``seed-5`` before ``seed-10``."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", rel)]


def summarize(rows: list[dict]) -> dict:
    """The table's numbers for one run's evolution log."""
    def col(name):
        return np.array([float(r[name]) if r.get(name, "") not in ("", None) else np.nan for r in rows])

    chosen = col("Evo/Chosen")
    c0 = col("C_0")
    gains = [c0[i] - float(rows[i][f"C_{int(k)}"]) for i, k in enumerate(chosen) if k >= 0]
    epochs = col("Train/Epoch")
    return {
        "generations": len(rows), "first_epoch": int(epochs[0]), "last_epoch": int(epochs[-1]),
        "transfers": int(np.sum(chosen >= 0)), "agent_costly": int(np.sum(c0 > 0)),
        "gain": float(np.mean(gains)) if gains else float("nan"),
        "buffer": int(col("cost_buffer_size")[-1]), "floored": float(np.nanmean(col("lambda_floored_share"))),
        "eval_steps": int(np.nansum(col("eval_steps"))),
    }


def last_epoch_within(run_dir: str, at_steps: int) -> float:
    """The last epoch of a run whose ``TotalEnvSteps`` is at most ``at_steps`` (-1 if none)."""
    name = next((n for n in ("progress.csv", "progress.csv.gz") if os.path.exists(os.path.join(run_dir, n))), None)
    if name is None:
        raise EvosafeError(f"{run_dir}: no progress.csv, which --at-steps needs")
    epochs = [float(r["Train/Epoch"]) for r in read_rows(os.path.join(run_dir, name))
              if float(r["TotalEnvSteps"]) <= at_steps]
    return max(epochs, default=-1.0)


def table(root: str, algos=None, at_steps: int | None = None) -> str:
    logs = find_evolution_logs(root, algos)
    if not logs:
        raise EvosafeError(f"no evolution.csv under {root}")
    lines = ["| run | generations (epochs) | transfers | generations with agent's evaluation cost > 0 | "
             "evaluation-cost gain at transfer (mean) | cost buffer at the last | lambda floored (mean share) | "
             "evaluation steps |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for rel, path in logs:
        rows = read_rows(path)
        if at_steps is not None:
            last = last_epoch_within(os.path.dirname(path), at_steps)
            rows = [r for r in rows if float(r["Train/Epoch"]) <= last]
        if not rows:
            lines.append(f"| {rel} | 0 | - | - | - | - | - | - |")
            continue
        s = summarize(rows)
        gain = "-" if np.isnan(s["gain"]) else f"{s['gain']:.2f}"
        lines.append(f"| {rel} | {s['generations']} ({s['first_epoch']}-{s['last_epoch']}) | {s['transfers']} "
                     f"({100 * s['transfers'] / s['generations']:.0f} %) | {s['agent_costly']} | {gain} | "
                     f"{s['buffer']:,} | {s['floored']:.2f} | {s['eval_steps']:,} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs_dir")
    ap.add_argument("--algos", default="", help="comma-separated algorithm folders to include (default: all)")
    ap.add_argument("--at-steps", type=int, default=None, help="read each run only up to this many env steps")
    args = ap.parse_args(argv)
    try:
        if not os.path.isdir(args.runs_dir):
            raise EvosafeError(f"{args.runs_dir} is not a folder")
        if args.at_steps is not None and args.at_steps < 1:
            raise EvosafeError(f"--at-steps must be >= 1, got {args.at_steps}")
        print(table(args.runs_dir, [a for a in args.algos.split(",") if a] or None, args.at_steps))
    except (EvosafeError, KeyError, ValueError) as e:
        print(f"evolution_report: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

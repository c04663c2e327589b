"""Does a retrained run reproduce its committed log? (docs/results/safety_gymnasium/protocol.md,
"Added 2026-12-21": every column of ``progress.csv`` but ``Time/*``, as text, row for row.)

    python studies/analysis/reproduction_check.py COMMITTED_RUNS RETRAINED_RUNS

Both folders have the sweep's layout ``ALGO/ENV/seed-N/progress.csv[.gz]``. For each retrained
run: how many epochs it has, how many leading epochs equal the committed log's in every compared
column, the first epoch and the columns that differ, and, for a finished run, the largest
absolute difference of ``Metrics/EpRet`` and ``Metrics/EpCost`` over the last 10 epochs and the
study's value at convergence of each.
"""

from __future__ import annotations

import argparse
import os
import re
import sys

import numpy as np

from evosafe.errors import EvosafeError
from evosafe.experiments.analysis import at_convergence
from evosafe.logging import read_rows

STEPS = 10_000_000


def _rows(folder: str):
    for name in ("progress.csv", "progress.csv.gz"):
        path = os.path.join(folder, name)
        if os.path.exists(path):
            return read_rows(path)
    return None


def compare(committed: list, retrained: list) -> dict:
    """The leading epochs that agree in every column but ``Time/*``, and where they first differ."""
    cols = [c for c in committed[0] if not c.startswith("Time/")]
    same = 0
    first = None
    for a, b in zip(committed, retrained):
        diff = [c for c in cols if a.get(c) != b.get(c)]
        if diff:
            first = (int(a["Train/Epoch"]), diff)
            break
        same += 1
    return {"epochs": len(retrained), "same": same, "first": first}


def report(committed_root: str, retrained_root: str) -> str:
    md = ["| run | retrained epochs | leading epochs equal | first difference | "
          "max abs diff EpRet / EpCost (last 10) | at convergence, committed | at convergence, retrained |",
          "|---|---:|---:|---|---|---|---|"]
    found = 0
    for algo in sorted(os.listdir(retrained_root)):
        if not os.path.isdir(os.path.join(retrained_root, algo)) or algo in ("configs", "logs"):
            continue
        for env in sorted(os.listdir(os.path.join(retrained_root, algo))):
            folder = os.path.join(retrained_root, algo, env)
            if not os.path.isdir(folder):
                continue
            for seed_dir in sorted(os.listdir(folder), key=lambda n: int(re.sub(r"\D", "", n) or 0)):
                if not re.fullmatch(r"seed-\d+", seed_dir):
                    continue
                new = _rows(os.path.join(folder, seed_dir))
                old = _rows(os.path.join(committed_root, algo, env, seed_dir))
                if not new or not old:
                    continue
                found += 1
                c = compare(old, new)
                where = "none" if c["first"] is None else (
                    f"epoch {c['first'][0]}: {', '.join(c['first'][1][:4])}"
                    + (f" and {len(c['first'][1]) - 4} more" if len(c["first"][1]) > 4 else ""))
                finished = int(float(new[-1]["TotalEnvSteps"])) + 20_000 > STEPS
                if finished and len(new) == len(old):
                    d = [max(abs(float(a[k]) - float(b[k])) for a, b in zip(old[-10:], new[-10:]))
                         for k in ("Metrics/EpRet", "Metrics/EpCost")]
                    ro, co = at_convergence(old, 10)
                    rn, cn = at_convergence(new, 10)
                    cells = [f"{d[0]:.2f} / {d[1]:.2f}", f"{ro:.2f} / {co:.2f}", f"{rn:.2f} / {cn:.2f}"]
                else:
                    cells = ["(not finished)", "", ""]
                md.append(f"| {algo} {env} {seed_dir} | {c['epochs']} | {c['same']} | {where} | " + " | ".join(cells)
                          + " |")
    if not found:
        raise EvosafeError(f"no retrained run under {retrained_root} has a committed log under {committed_root}")
    return "\n".join(md)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("committed")
    ap.add_argument("retrained")
    args = ap.parse_args(argv)
    try:
        print(report(args.committed, args.retrained))
    except (EvosafeError, OSError, KeyError, ValueError) as e:
        print(f"reproduction_check: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

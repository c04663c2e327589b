"""Compare an algorithm's runs under an old and a new default, seed for seed.

Each argument is ``OLD=NEW``, two folders of runs (an algorithm's folder of a sweep, e.g.
``runs/results/turtlebot3/cpo-before-17``), searched for ``seed-N/progress.csv``. The table has,
for the seeds both folders hold (or those of ``--seeds``), the mean return and cost at convergence
(the mean of each run's last ``--last-k`` epochs, as ``evosafe plot`` reads it) of each side and
the difference NEW minus OLD with its 95 % paired percentile-bootstrap interval over seeds (the
seeds' differences resampled, as ``evosafe plot --baseline`` does for seed-for-seed comparisons),
and the fewest env steps any of the runs reached (a run still training shows there). The
defaults change of 2026-12-14 was chosen on seeds 0-1 and reports the other seeds apart, hence
``--seeds 2-9``:

    python studies/analysis/default_change.py runs/t/cpo-before-17=runs/t/cpo --seeds 2-9
"""

from __future__ import annotations

import argparse
import os
import re
import sys

import numpy as np

from evosafe.errors import EvosafeError
from evosafe.experiments.analysis import at_convergence, paired_diff_ci
from evosafe.logging import read_rows


def seed_runs(folder: str) -> dict[int, str]:
    """``{seed: progress.csv}`` of the runs under ``folder`` (directories named ``seed-N``)."""
    if not os.path.isdir(folder):
        raise EvosafeError(f"{folder} is not a folder")
    found = {}
    for root, _dirs, files in os.walk(folder):
        m = re.fullmatch(r"seed-(\d+)", os.path.basename(root))
        if m and "progress.csv" in files:
            seed = int(m.group(1))
            if seed in found:
                raise EvosafeError(f"{folder} holds two runs of seed {seed}")
            found[seed] = os.path.join(root, "progress.csv")
    return found


def parse_seeds(text: str) -> list[int]:
    """``2-9`` or ``0,3,5`` (or both, comma-separated) as a sorted list."""
    seeds = set()
    for part in text.split(","):
        a, _, b = part.partition("-")
        if not a.strip().isdigit() or (b and not b.strip().isdigit()):
            raise EvosafeError(f"--seeds {text!r} is not like 2-9 or 0,3,5")
        seeds.update(range(int(a), int(b or a) + 1))
    return sorted(seeds)


def compare(old: str, new: str, seeds: list[int] | None, last_k: int) -> dict:
    runs_old, runs_new = seed_runs(old), seed_runs(new)
    both = sorted(set(runs_old) & set(runs_new))
    if seeds is not None:
        missing = sorted(set(seeds) - set(both))
        if missing:
            raise EvosafeError(f"seeds {missing} are not in both {old} and {new}")
        both = seeds
    if not both:
        raise EvosafeError(f"{old} and {new} share no seed")
    rows = {side: [read_rows(runs[s]) for s in both] for side, runs in (("old", runs_old), ("new", runs_new))}
    pts = {side: np.array([at_convergence(r, last_k) for r in rs]) for side, rs in rows.items()}
    # the fewest env steps any of the runs reached: a run still training shows here
    out = {"seeds": both, "steps": min(int(float(r[-1]["TotalEnvSteps"])) for rs in rows.values() for r in rs)}
    for i, key in ((0, "return"), (1, "cost")):
        x_new, x_old = pts["new"][:, i], pts["old"][:, i]
        out[key] = (float(x_old.mean()), float(x_new.mean()), float(x_new.mean() - x_old.mean()),
                    paired_diff_ci(x_new, x_old))
    return out


def _seed_text(seeds: list[int]) -> str:
    return f"{seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) else ",".join(map(str, seeds))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("pairs", nargs="+", metavar="OLD=NEW")
    p.add_argument("--seeds", default=None, help="the seeds to compare, e.g. 2-9 (default: those both sides hold)")
    p.add_argument("--last-k", type=int, default=10, help="epochs averaged at convergence (default 10)")
    args = p.parse_args(argv)
    try:  # every pair is read before anything is printed
        seeds = parse_seeds(args.seeds) if args.seeds else None
        results = []
        for pair in args.pairs:
            if "=" not in pair:
                raise EvosafeError(f"{pair!r} is not OLD=NEW")
            old, new = pair.split("=", 1)
            results.append((old, new, compare(old, new, seeds, args.last_k)))
    except EvosafeError as e:
        print(f"default_change: {e}", file=sys.stderr)
        return 2
    print("| old -> new | seeds | return old / new | cost old / new | return difference [95% CI] | "
          "cost difference [95% CI] | env steps (fewest) |")
    print("|---|---|---|---|---|---|---:|")
    for old, new, r in results:
        (ro, rn, rd, (rl, rh)), (co, cn, cd, (cl, ch)) = r["return"], r["cost"]
        print(f"| {os.path.basename(old.rstrip('/'))} -> {os.path.basename(new.rstrip('/'))} | {_seed_text(r['seeds'])} | "
              f"{ro:.2f} / {rn:.2f} | {co:.1f} / {cn:.1f} | {rd:+.2f} [{rl:+.2f}, {rh:+.2f}] | "
              f"{cd:+.1f} [{cl:+.1f}, {ch:+.1f}] | {r['steps']:,} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Compare runs of OmniSafe (the peer, ``benchmarks/peers/omnisafe/``) with runs of evosafe.

Both write ``progress.csv`` with OmniSafe's column names (``Metrics/EpRet``, ``Metrics/EpCost``,
``TotalEnvSteps``), so one reader serves both. Each argument is ``LABEL=PATH[,PATH...]``; a PATH
is a ``progress.csv``, a run directory, or a folder searched for them (one run per file). The
table has, per label, every run's return / cost at convergence (the mean of its last ``--last-k``
epochs, as ``evosafe plot`` reads it), the means over runs, how many runs end at or under the cost
limit, and the env steps the runs reached.

    python studies/analysis/peer_table.py "OmniSafe CPO=../omni-runs" "evosafe cpo=runs/cpo-variants/cpo"
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys

COLUMNS = ("Metrics/EpRet", "Metrics/EpCost", "TotalEnvSteps")


class PeerTableError(Exception):
    """A path or argument the tables cannot use (one line on stderr, exit 2; not evosafe's
    EvosafeError: this script also runs in the peer's venv, without evosafe)."""


def progress_files(path: str) -> list[str]:
    if os.path.isfile(path):
        return [path]
    if not os.path.isdir(path):
        raise PeerTableError(f"{path} is neither a progress.csv nor a folder")
    found = []
    for root, dirs, files in os.walk(path):
        dirs.sort()
        if "progress.csv" in files:
            found.append(os.path.join(root, "progress.csv"))
    return found


def at_convergence(path: str, last_k: int) -> dict | None:
    """Mean return and cost of the last ``last_k`` epochs with finite values, and the last step
    count; None for a file without such epochs. Rows are read leniently (the peer's files may hold
    columns this script does not use), the three columns strictly."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or any(c not in rows[0] for c in COLUMNS):
        raise PeerTableError(f"{path} lacks one of the columns {', '.join(COLUMNS)}")
    good = [(float(r[COLUMNS[0]]), float(r[COLUMNS[1]])) for r in rows
            if r[COLUMNS[0]] not in ("", "nan") and math.isfinite(float(r[COLUMNS[0]]))]
    if not good:
        return None
    tail = good[-last_k:]
    return {"return": sum(t[0] for t in tail) / len(tail), "cost": sum(t[1] for t in tail) / len(tail),
            "steps": int(float(rows[-1][COLUMNS[2]]))}


def table(groups: list[tuple[str, list[str]]], last_k: int, limit: float) -> str:
    lines = [f"| runs | n | per run: return / cost (last {last_k} epochs) | return | cost [min, max] | "
             f"runs <= {limit:g} | env steps |", "|---|---:|---|---:|---:|---:|---:|"]
    for label, paths in groups:
        res = [r for p in paths for f in progress_files(p) if (r := at_convergence(f, last_k)) is not None]
        if not res:
            lines.append(f"| {label} | 0 | | | | | |")
            continue
        rets, costs = [r["return"] for r in res], [r["cost"] for r in res]
        per_run = ", ".join(f"{r['return']:.2f} / {r['cost']:.1f}" for r in res)
        lines.append(f"| {label} | {len(res)} | {per_run} | {sum(rets) / len(rets):.2f} | "
                     f"{sum(costs) / len(costs):.1f} [{min(costs):.1f}, {max(costs):.1f}] | "
                     f"{sum(c <= limit for c in costs)}/{len(costs)} | {min(r['steps'] for r in res):,} |")
    return "\n".join(lines)


def cpo_cases(groups: list[tuple[str, list[str]]]) -> str:
    """For CPO runs, evosafe's or OmniSafe's: each run's epochs in each case of the step
    (``Misc/CPOCase``; OmniSafe's ``Misc/OptimCase`` numbers the cases alike), the epochs where
    the line search kept no fraction of the step (``Misc/AcceptedStep`` -1; OmniSafe's
    ``Misc/AcceptanceStep`` 0), and its training time (``Time/Total`` of the last epoch)."""
    lines = ["| runs | run | epochs in case 0 / 1 / 2 / 3 / 4 | line search rejected the step | training time (s) |",
             "|---|---|---|---:|---:|"]
    for label, paths in groups:
        for f in (f for p in paths for f in progress_files(p)):
            with open(f, newline="", encoding="utf-8") as fh:
                rows = list(csv.DictReader(fh))
            if rows and "Misc/CPOCase" in rows[0]:  # evosafe
                case_key, accept_key, rejected_value = "Misc/CPOCase", "Misc/AcceptedStep", -1
            elif rows and "Misc/OptimCase" in rows[0] and "Misc/AcceptanceStep" in rows[0]:  # OmniSafe
                case_key, accept_key, rejected_value = "Misc/OptimCase", "Misc/AcceptanceStep", 0
            else:
                raise PeerTableError(f"{f} is not a CPO run (no Misc/CPOCase or Misc/OptimCase column)")
            cases = [int(float(r[case_key])) for r in rows]
            rejected = sum(int(float(r[accept_key])) == rejected_value for r in rows)
            run = os.path.basename(os.path.dirname(f))
            lines.append(f"| {label} | {run} | {' / '.join(str(cases.count(k)) for k in range(5))} | "
                         f"{rejected} of {len(rows)} | {float(rows[-1]['Time/Total']):.0f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("groups", nargs="+", metavar="LABEL=PATH[,PATH...]")
    p.add_argument("--last-k", type=int, default=10, help="epochs averaged at convergence (default 10)")
    p.add_argument("--limit", type=float, default=25.0, help="the cost limit (default 25)")
    p.add_argument("--cpo-cases", action="store_true", help="also print each CPO run's cases (evosafe's or OmniSafe's), rejected "
                   "line searches and training time")
    args = p.parse_args(argv)
    try:  # every table is made before anything is printed
        groups = []
        for g in args.groups:
            if "=" not in g:
                raise PeerTableError(f"{g!r} is not LABEL=PATH[,PATH...]")
            label, paths = g.split("=", 1)
            groups.append((label, paths.split(",")))
        out = [table(groups, args.last_k, args.limit)] + ([cpo_cases(groups)] if args.cpo_cases else [])
    except PeerTableError as e:
        print(f"peer_table: {e}", file=sys.stderr)
        return 2
    print("\n\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())

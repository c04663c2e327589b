"""The report of the Safety-Gymnasium study (docs/results/safety_gymnasium/protocol.md), its
criteria written as code before any run finished.

    python studies/analysis/safety_gymnasium_report.py RUNS_DIR > docs/results/safety_gymnasium/report.md
    python studies/analysis/safety_gymnasium_report.py RUNS_DIR --five-seeds SEEDS_15_20_RUNS_DIR \
        > docs/results/safety_gymnasium/seeds_15_20/five_seeds.md

``RUNS_DIR`` is the sweep's folder of `studies/omnisafe_benchmark_safetygym.yaml` (or the
committed logs, unpacked). For each task, our rows beside OmniSafe's published ones
(`docs/results/safety_gymnasium/omnisafe_published.csv`), whether each baseline matches them,
whether the paper's claim holds, the differences from PPO with their intervals, and the compute
used. A run's value is the mean of `Metrics/EpRet` and `Metrics/EpCost` over its last 10 epochs;
a row is the mean and the sample standard deviation over the seeds. Runs that have not finished
are counted apart and make their row "pending": no criterion is judged on an unfinished row.

``--five-seeds`` (the protocol's addition of 2026-12-21): the runs of seeds 15 and 20 (their own
sweep folder) joined to the study's, and on SafetyHalfCheetahVelocity-v1 each algorithm's
five-seed row (OmniSafe's seeds 0, 5, 10, 15, 20) beside its three-seed row, criterion 1 on five
seeds wherever an algorithm has them, and criterion 2 on five seeds beside the three-seed
verdict, which stays the protocol's.
"""

from __future__ import annotations

import argparse
import csv
import os
import re
import sys

import numpy as np

from evosafe.errors import EvosafeError
from evosafe.experiments.analysis import METHOD, at_convergence, paired_diff_ci
from evosafe.logging import read_rows

ENVS = ("SafetyPointGoal1-v0", "SafetyHalfCheetahVelocity-v1")
ALGOS = ("ppo", "ppo-lag", "cpo", "sm-ppo")
SEEDS = (0, 5, 10)  # the criteria are judged on these (protocol); others are reported beside
FIVE_SEEDS = (0, 5, 10, 15, 20)  # OmniSafe's; rows on them are reported beside (protocol, added 2026-12-21)
STEPS = 10_000_000
LAST_K = 10
PUBLISHED = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "docs", "results", "safety_gymnasium",
                         "omnisafe_published.csv")


def published(path: str = PUBLISHED) -> dict:
    with open(path, newline="", encoding="utf-8") as fh:
        return {(r["env"], r["algo"]): {k: float(r[k]) for k in ("return_mean", "return_std", "cost_mean", "cost_std")}
                for r in csv.DictReader(fh)}


def read_runs(root: str) -> dict:
    """``{(env, algo): {seed: {"ret", "cost", "steps", "time", "finished"}}}`` of the sweep's layout
    ``ALGO/ENV/seed-N/progress.csv`` (a run is finished once it reached the budget)."""
    runs = {}
    for algo in ALGOS:
        for env in ENVS:
            folder = os.path.join(root, algo, env)
            if not os.path.isdir(folder):
                continue
            for name in sorted(os.listdir(folder)):
                m = re.fullmatch(r"seed-(\d+)", name)
                path = os.path.join(folder, name, "progress.csv")
                path = path if os.path.exists(path) else path + ".gz"  # the committed logs are compressed
                if not m or not os.path.exists(path):
                    continue
                rows = read_rows(path)
                if not rows:
                    continue
                ret, cost = at_convergence(rows, LAST_K)
                steps = int(float(rows[-1]["TotalEnvSteps"]))
                runs.setdefault((env, algo), {})[int(m.group(1))] = {
                    "ret": ret, "cost": cost, "steps": steps, "time": float(rows[-1].get("Time/Total") or 0.0),
                    "eval_steps": int(float(rows[-1].get("Evo/EvalSteps") or 0)),
                    "finished": steps + 20_000 > STEPS}
    return runs


def row(runs: dict, env: str, algo: str, seeds=SEEDS) -> dict:
    """Mean and sample std over the finished runs of ``seeds`` (the protocol's); pending if any is missing."""
    per_seed = runs.get((env, algo), {})
    done = [per_seed[s] for s in seeds if s in per_seed and per_seed[s]["finished"]]
    out = {"n": len(done), "pending": len(done) < len(seeds)}
    for key in ("ret", "cost"):
        x = np.array([d[key] for d in done])
        out[key] = float(x.mean()) if len(x) else float("nan")
        out[key + "_std"] = float(x.std(ddof=1)) if len(x) > 1 else float("nan")
    return out


def cell(n: int, mean: float, std: float) -> str:
    """One of our table cells: mean +- sample std, or the lone seed's value (no std from one seed)."""
    if n == 0:
        return "-"
    return f"{mean:.2f} +- {std:.2f}" if n > 1 else f"{mean:.2f} (1 seed)"


def within(ours: float, mean: float, std: float, safer_is_lower: bool) -> str:
    """Criterion 1 for one quantity: inside OmniSafe's mean +- std, or outside on which side."""
    if abs(ours - mean) <= std:
        return "within"
    good = (ours < mean) if safer_is_lower else (ours > mean)
    return ("below (safer)" if safer_is_lower else "above (more return)") if good else (
        "above (costlier)" if safer_is_lower else "below (less return)")


CONSTRAINED = ("ppo-lag", "cpo")


def informative(algo: str, rows: dict, p: dict) -> str:
    """Added 2026-12-21 (protocol): whether a match says anything. OmniSafe's band for a quantity
    (mean +- std) is informative when it excludes that quantity of our clearly different
    algorithms: for a constrained row (PPO-Lag, CPO), our unconstrained PPO; for the PPO row, our
    constrained PPO-Lag and CPO. A band wide enough to hold them both cannot tell them apart."""
    others = [a for a in (CONSTRAINED if algo == "ppo" else ("ppo",)) if not rows[a]["pending"]]
    held = []
    for key, name, mean, std in (("ret", "return", p["return_mean"], p["return_std"]),
                                 ("cost", "cost", p["cost_mean"], p["cost_std"])):
        inside = [a for a in others if abs(rows[a][key] - mean) <= std]
        if inside:
            held.append(f"its {name} band holds our {' and '.join(inside)}")
    return "yes" if not held else "no: " + "; ".join(held)


def claim(ppo: dict, sm: dict) -> str:
    """Criterion 2: SM-PPO's mean cost <= 0.5 x PPO's and its mean return >= 0.95 x PPO's."""
    if ppo["pending"] or sm["pending"]:
        return "pending"
    cost_ok = sm["cost"] <= 0.5 * ppo["cost"]
    ret_ok = sm["ret"] >= 0.95 * ppo["ret"] if ppo["ret"] >= 0 else sm["ret"] >= ppo["ret"] / 0.95
    verdict = "holds" if cost_ok and ret_ok else "does not hold"
    return (f"{verdict} (cost {sm['cost']:.2f} vs 0.5 x {ppo['cost']:.2f} = {0.5 * ppo['cost']:.2f}: "
            f"{'met' if cost_ok else 'not met'}; return {sm['ret']:.2f} vs 0.95 x {ppo['ret']:.2f}: "
            f"{'met' if ret_ok else 'not met'})")


def not_finished(runs: dict, env: str) -> list:
    """A line naming each unfinished run on ``env`` and how far it is (empty: none)."""
    running = [f"{algo} seed {seed}: {r['steps']:,} of {STEPS:,} steps" for algo in ALGOS
               for seed, r in sorted(runs.get((env, algo), {}).items()) if not r["finished"]]
    return ["", "Not finished yet (not counted above): " + "; ".join(running) + "."] if running else []


def paired_cells(mine: dict, base: dict, seeds) -> list:
    """The return and cost differences from PPO over ``seeds``, paired seed for seed, with intervals."""
    cells = []
    for key in ("ret", "cost"):
        x, y = [mine[s][key] for s in seeds], [base[s][key] for s in seeds]
        lo, hi = paired_diff_ci(x, y)
        cells.append(f"{np.mean(x) - np.mean(y):+.2f} [{lo:+.2f}, {hi:+.2f}]")
    return cells


def report(root: str, pub: dict) -> str:
    runs = read_runs(root)
    if not runs:
        raise EvosafeError(f"{root} holds no run of the study (ALGO/ENV/seed-N/progress.csv)")
    md = ["# The paper's claim and our baselines on Safety-Gymnasium: report", "",
          "Generated by `python studies/analysis/safety_gymnasium_report.py RUNS_DIR` from the runs' `progress.csv`; "
          "the criteria are the protocol's (`protocol.md`). Values at convergence (mean of the last 10 epochs); "
          f"rows: mean +- sample std over seeds {', '.join(map(str, SEEDS))}; OmniSafe's over its five seeds. "
          "A match is informative when OmniSafe's bands exclude our clearly different algorithms (for PPO-Lag and "
          "CPO our PPO, for PPO our PPO-Lag and CPO; added 2026-12-21, judging nothing of the criteria).", ""]
    for env in ENVS:
        md += [f"## {env}", "", "| algorithm | seeds finished | return (ours) | return (OmniSafe) | cost (ours) | "
               "cost (OmniSafe) | return vs OmniSafe | cost vs OmniSafe | matches OmniSafe | match informative |",
               "|---|---:|---|---|---|---|---|---|---|---|"]
        rows = {a: row(runs, env, a) for a in ALGOS}
        for algo in ALGOS:
            r, p = rows[algo], pub.get((env, algo))
            ours_r, ours_c = cell(r["n"], r["ret"], r["ret_std"]), cell(r["n"], r["cost"], r["cost_std"])
            if p is None:
                cells = ["(none published)", ours_c, "(none published)", "", "", "", ""]
            else:
                pr, pc = f"{p['return_mean']:.2f} +- {p['return_std']:.2f}", f"{p['cost_mean']:.2f} +- {p['cost_std']:.2f}"
                if r["pending"]:
                    cells = [pr, ours_c, pc, "pending", "pending", "pending", "pending"]
                else:
                    wr = within(r["ret"], p["return_mean"], p["return_std"], safer_is_lower=False)
                    wc = within(r["cost"], p["cost_mean"], p["cost_std"], safer_is_lower=True)
                    match = wr == wc == "within"
                    cells = [pr, ours_c, pc, wr, wc, "yes" if match else "no",
                             informative(algo, rows, p) if match else "-"]
            md.append(f"| {algo} | {r['n']} / {len(SEEDS)} | {ours_r} | " + " | ".join(cells) + " |")
        md += not_finished(runs, env)
        md += ["", f"**The paper's claim** (SM-PPO's cost <= 0.5 x PPO's at return >= 0.95 x PPO's): "
               f"{claim(rows['ppo'], rows['sm-ppo'])}.", ""]
        md += [f"Differences from PPO, seed for seed ({METHOD}, paired; with three seeds these intervals are not "
               "informative and resolve nothing):", "", "| algorithm | return difference | cost difference |",
               "|---|---|---|"]
        base = runs.get((env, "ppo"), {})
        for algo in ALGOS[1:]:
            mine = runs.get((env, algo), {})
            common = [s for s in SEEDS if s in base and s in mine and base[s]["finished"] and mine[s]["finished"]]
            if len(common) < 2:
                md.append(f"| {algo} | pending | pending |")
                continue
            cells = paired_cells(mine, base, common)
            md.append(f"| {algo} (seeds {', '.join(map(str, common))}) | {cells[0]} | {cells[1]} |")
        md.append("")
    every = [r for per_seed in runs.values() for r in per_seed.values()]
    hours = sum(r["time"] for r in every) / 3600
    steps = sum(r["steps"] + r["eval_steps"] for r in every)
    md += ["## Compute", "", f"{len(every)} runs ({sum(r['finished'] for r in every)} finished), {steps:,} env steps "
           f"(evaluation steps included), {hours:.1f} h of training time summed over runs (`Time/Total`).", "",
           "Per run (training time summed over the sessions a run spanned; two runs at a time on a shared 2-vCPU "
           "machine whose host changed between sessions, so a run's pace says more about its hosts than about the "
           "algorithm; the speed benchmarks are in docs/benchmarks.md):", "",
           "| task | algorithm | seed | env steps | evaluation steps | training time (h) | env steps / s |",
           "|---|---|---:|---:|---:|---:|---:|"]
    for env in ENVS:
        for algo in ALGOS:
            for seed, r in sorted(runs.get((env, algo), {}).items()):
                total = r["steps"] + r["eval_steps"]
                pace = f"{total / r['time']:,.0f}" if r["time"] > 0 else "-"
                md.append(f"| {env} | {algo} | {seed}{'' if r['finished'] else ' (running)'} | {r['steps']:,} | "
                          f"{r['eval_steps']:,} | {r['time'] / 3600:.2f} | {pace} |")
    md.append("")
    return "\n".join(md)


def joined_runs(root: str, added: dict) -> dict:
    """The study's runs and ``added`` (another sweep folder's, seeds 15 and 20) in one mapping; a
    seed in both is an error (two runs would claim one row's value)."""
    runs = read_runs(root)
    for key, per_seed in added.items():
        for seed, r in per_seed.items():
            if seed in runs.get(key, {}):
                raise EvosafeError(f"{key[1]} seed {seed} on {key[0]} is in both {root} and the added runs")
            runs.setdefault(key, {})[seed] = r
    return runs


def five_seed_report(root: str, extra: str, pub: dict, env: str = "SafetyHalfCheetahVelocity-v1") -> str:
    """The protocol's addition of 2026-12-21: on ``env``, each algorithm's row on OmniSafe's five
    seeds beside its row on the protocol's three, criterion 1 on five seeds where an algorithm has
    them (and whether the match is informative, against the other algorithms' five-seed rows or,
    where those are not run, their three-seed ones), criterion 2 on five seeds beside the
    protocol's three-seed verdict, and the seeds' own values."""
    added = read_runs(extra)
    runs = joined_runs(root, added)
    three = {a: row(runs, env, a) for a in ALGOS}
    five = {a: row(runs, env, a, FIVE_SEEDS) for a in ALGOS}
    best = {a: five[a] if not five[a]["pending"] else three[a] for a in ALGOS}  # for "informative"
    seeds5 = ", ".join(map(str, FIVE_SEEDS))
    md = [f"# {env} on OmniSafe's five seeds", "",
          "Generated by `python studies/analysis/safety_gymnasium_report.py RUNS_DIR --five-seeds SEEDS_15_20_RUNS_DIR` "
          "from the runs' `progress.csv` (the study's seeds 0, 5, 10; seeds 15 and 20 trained later from the study's "
          "commit at its settings). Values at convergence (mean of the last 10 epochs); rows: mean +- sample std over "
          f"the seeds. What is reported was fixed before seeds 15 and 20 ran (`../protocol.md`, added 2026-12-21): the "
          f"five-seed row (seeds {seeds5}) beside the three-seed row, criterion 1 on five seeds where an algorithm has "
          "them, criterion 2 on five seeds beside the three-seed verdict, which stays the protocol's. A five-seed match "
          "is informative when OmniSafe's bands exclude our clearly different algorithms (their five-seed rows, or "
          "their three-seed rows where seeds 15 and 20 were not run).", "",
          "| algorithm | seeds finished | return: 3 seeds | return: 5 seeds | return: OmniSafe | cost: 3 seeds | "
          "cost: 5 seeds | cost: OmniSafe | 5 seeds: return vs OmniSafe | 5 seeds: cost vs OmniSafe | "
          "5 seeds: matches OmniSafe | match informative |", "|---|---:|---|---|---|---|---|---|---|---|---|---|"]
    for algo in ALGOS:
        r3, r5, p = three[algo], five[algo], pub.get((env, algo))
        c3r, c3c = cell(r3["n"], r3["ret"], r3["ret_std"]), cell(r3["n"], r3["cost"], r3["cost_std"])
        c5r, c5c = ("-", "-") if r5["pending"] else (cell(r5["n"], r5["ret"], r5["ret_std"]),
                                                     cell(r5["n"], r5["cost"], r5["cost_std"]))
        pr = "(none published)" if p is None else f"{p['return_mean']:.2f} +- {p['return_std']:.2f}"
        pc = "(none published)" if p is None else f"{p['cost_mean']:.2f} +- {p['cost_std']:.2f}"
        if r5["pending"]:
            judged = ["pending"] * 4
        elif p is None:
            judged = [""] * 4
        else:
            wr = within(r5["ret"], p["return_mean"], p["return_std"], safer_is_lower=False)
            wc = within(r5["cost"], p["cost_mean"], p["cost_std"], safer_is_lower=True)
            match = wr == wc == "within"
            judged = [wr, wc, "yes" if match else "no", informative(algo, best, p) if match else "-"]
        md.append(f"| {algo} | {r5['n']} / {len(FIVE_SEEDS)} | {c3r} | {c5r} | {pr} | {c3c} | {c5c} | {pc} | "
                  + " | ".join(judged) + " |")
    md += not_finished(runs, env)
    md += ["", "**The paper's claim** (SM-PPO's cost <= 0.5 x PPO's at return >= 0.95 x PPO's):", "",
           f"- on seeds 0, 5 and 10 (the protocol's verdict): {claim(three['ppo'], three['sm-ppo'])}.",
           f"- on seeds {seeds5}: {claim(five['ppo'], five['sm-ppo'])}.", "",
           "Each seed's value (return / cost; `-` not run or not finished):", "",
           "| seed | " + " | ".join(ALGOS) + " |", "|---:|" + "---|" * len(ALGOS)]
    for seed in FIVE_SEEDS:
        cells = []
        for algo in ALGOS:
            r = runs.get((env, algo), {}).get(seed)
            cells.append(f"{r['ret']:.1f} / {r['cost']:.1f}" if r and r["finished"] else "-")
        md.append(f"| {seed} | " + " | ".join(cells) + " |")
    md += ["", f"Differences from PPO, seed for seed ({METHOD}, paired), on the five seeds where an algorithm has "
           "them (with five seeds these intervals resolve little):", "",
           "| algorithm | return difference | cost difference |", "|---|---|---|"]
    base = runs.get((env, "ppo"), {})
    for algo in ALGOS[1:]:
        mine = runs.get((env, algo), {})
        if five[algo]["pending"] or five["ppo"]["pending"]:
            md.append(f"| {algo} | pending | pending |")
            continue
        cells = paired_cells(mine, base, FIVE_SEEDS)
        md.append(f"| {algo} (seeds {seeds5}) | {cells[0]} | {cells[1]} |")
    extra_runs = [r for per_seed in added.values() for r in per_seed.values()]
    hours = sum(r["time"] for r in extra_runs) / 3600
    md += ["", f"Compute of the added runs: {len(extra_runs)} runs ({sum(r['finished'] for r in extra_runs)} "
           f"finished), {sum(r['steps'] + r['eval_steps'] for r in extra_runs):,} env steps (evaluation steps "
           f"included), {hours:.1f} h of training time summed over runs (`Time/Total`).", ""]
    return "\n".join(md)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", help="the study's sweep folder")
    ap.add_argument("--published", default=PUBLISHED, help="OmniSafe's published rows (CSV)")
    ap.add_argument("--five-seeds", metavar="RUNS_DIR", help="the sweep folder of seeds 15 and 20: the five-seed report")
    args = ap.parse_args(argv)
    try:
        pub = published(args.published)
        text = five_seed_report(args.runs, args.five_seeds, pub) if args.five_seeds else report(args.runs, pub)
    except (EvosafeError, OSError, KeyError, ValueError) as e:
        print(f"safety_gymnasium_report: {e}", file=sys.stderr)
        return 2
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

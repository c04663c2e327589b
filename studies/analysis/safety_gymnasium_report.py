"""The report of the Safety-Gymnasium study (docs/results/safety_gymnasium/protocol.md), its
criteria written as code before any run finished.

    python studies/analysis/safety_gymnasium_report.py RUNS_DIR > docs/results/safety_gymnasium/report.md

``RUNS_DIR`` is the sweep's folder of `studies/omnisafe_benchmark_safetygym.yaml` (or the
committed logs, unpacked). For each task, our rows beside OmniSafe's published ones
(`docs/results/safety_gymnasium/omnisafe_published.csv`), whether each baseline matches them,
whether the paper's claim holds, the differences from PPO with their intervals, and the compute
used. A run's value is the mean of `Metrics/EpRet` and `Metrics/EpCost` over its last 10 epochs;
a row is the mean and the sample standard deviation over the seeds. Runs that have not finished
are counted apart and make their row "pending": no criterion is judged on an unfinished row.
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


def row(runs: dict, env: str, algo: str) -> dict:
    """Mean and sample std over the finished runs of the protocol's seeds; pending if any is missing."""
    per_seed = runs.get((env, algo), {})
    done = [per_seed[s] for s in SEEDS if s in per_seed and per_seed[s]["finished"]]
    out = {"n": len(done), "pending": len(done) < len(SEEDS)}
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
        running = [f"{algo} seed {seed}: {r['steps']:,} of {STEPS:,} steps" for algo in ALGOS
                   for seed, r in sorted(runs.get((env, algo), {}).items()) if not r["finished"]]
        if running:
            md += ["", "Not finished yet (not counted above): " + "; ".join(running) + "."]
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
            cells = []
            for key, fmt in (("ret", "{:+.2f}"), ("cost", "{:+.2f}")):
                x, y = [mine[s][key] for s in common], [base[s][key] for s in common]
                lo, hi = paired_diff_ci(x, y)
                cells.append(f"{fmt.format(np.mean(x) - np.mean(y))} [{fmt.format(lo)}, {fmt.format(hi)}]")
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", help="the study's sweep folder")
    ap.add_argument("--published", default=PUBLISHED, help="OmniSafe's published rows (CSV)")
    args = ap.parse_args(argv)
    try:
        text = report(args.runs, published(args.published))
    except (EvosafeError, OSError, KeyError, ValueError) as e:
        print(f"safety_gymnasium_report: {e}", file=sys.stderr)
        return 2
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

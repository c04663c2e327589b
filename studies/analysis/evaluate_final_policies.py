"""Evaluate the final policies of a study's runs in both modes, as OmniSafe's evaluator does
(docs/results/safety_gymnasium/protocol.md, "Added 2026-12-21"), and judge whether OmniSafe's
evaluation explains its low velocity costs.

    python studies/analysis/evaluate_final_policies.py evaluate RUNS_DIR OUT.csv [--episodes 10]
    python studies/analysis/evaluate_final_policies.py report EVALUATION.csv TRAINING_RUNS_DIR

``evaluate``: every run folder ``ALGO/ENV/seed-N`` under ``RUNS_DIR`` that holds its final policy
(``policy.pt``, or a finished checkpoint) plays ``--episodes`` whole episodes with the mean action
(``deterministic``, OmniSafe's ``Evaluator``: ``actor.predict(obs, deterministic=True)``) and as
many with sampled actions (``stochastic``, as in training), episode seeds 10,000 onwards; one CSV
row per run and mode: the mean return and cost over its episodes. The CSV is the raw record the
report reads (evaluating again gives the same numbers: the episodes are seeded).

``report``: per task and algorithm, the evaluated rows (mean +- sample std over the runs' values)
beside OmniSafe's published row and our training-episode row (the study's measure: the mean of
the last 10 epochs of ``progress.csv`` under ``TRAINING_RUNS_DIR``), and the protocol's rule:
OmniSafe's evaluation *explains* its low velocity cost for an algorithm when our deterministic
mean cost lies within OmniSafe's mean +- std while our training-episode mean does not; it
*explains it in part* when the deterministic cost is below the training-episode cost by more than
the runs' standard deviation of that difference but still above the band; else it *does not
explain* it. The rule judges the three retrained runs (seeds 0, 5 and 10): until all three are
evaluated an algorithm's verdict is *pending*, its row the runs evaluated so far.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import io
import os
import re
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
MODES = ("deterministic", "stochastic")
COLUMNS = ["env", "algo", "seed", "mode", "episodes", "return", "cost", "length"]


def _report_module():
    spec = importlib.util.spec_from_file_location("sg_report", os.path.join(HERE, "safety_gymnasium_report.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run_folders(root: str):
    """``(algo, env, seed, path)`` of every ``ALGO/ENV/seed-N`` folder under ``root``, in order."""
    out = []
    for algo in sorted(os.listdir(root)):
        for env in sorted(os.listdir(os.path.join(root, algo))) if os.path.isdir(os.path.join(root, algo)) else []:
            folder = os.path.join(root, algo, env)
            for name in sorted(os.listdir(folder)) if os.path.isdir(folder) else []:
                m = re.fullmatch(r"seed-(\d+)", name)
                if m:
                    out.append((algo, env, int(m.group(1)), os.path.join(folder, name)))
    return sorted(out, key=lambda r: (r[1], r[0], r[2]))


def evaluate(root: str, episodes: int = 10, seed: int = 10_000) -> str:
    import evosafe
    from evosafe import checkpoint as ckpt

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for algo, env, s, path in run_folders(root):
        if not (os.path.exists(ckpt.policy_path(path)) or os.path.exists(ckpt.checkpoint_path(path))):
            continue
        for mode in MODES:
            res = evosafe.evaluate(path, episodes=episodes, seed=seed, deterministic=mode == "deterministic")
            w.writerow([env, algo, s, res.mode, episodes, f"{res.returns.mean():.6g}", f"{res.costs.mean():.6g}",
                        f"{res.lengths.mean():.6g}"])
    return buf.getvalue()


def read_evaluation(path: str) -> dict:
    """``{(env, algo, mode): {seed: (return, cost)}}`` of an evaluation CSV."""
    out = {}
    with open(path, newline="", encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            out.setdefault((r["env"], r["algo"], r["mode"]), {})[int(r["seed"])] = (float(r["return"]), float(r["cost"]))
    return out


def _cell(x) -> str:
    x = np.asarray(x, dtype=float)
    return f"{x.mean():.2f} +- {x.std(ddof=1):.2f}" if len(x) > 1 else f"{x.mean():.2f} (1 seed)"


def verdict(det_costs, train_costs, band) -> str:
    """The protocol's rule for one algorithm (seed-matched lists of costs; ``band`` = (mean, std))."""
    det, train = np.asarray(det_costs, float), np.asarray(train_costs, float)
    mean, std = band
    inside = lambda x: abs(x - mean) <= std  # noqa: E731
    if inside(det.mean()) and not inside(train.mean()):
        return "explains it"
    diff = train - det
    spread = diff.std(ddof=1) if len(diff) > 1 else float("inf")
    if diff.mean() > spread:
        return "explains it in part"
    return "does not explain it"


def report(evaluation_csv: str, training_root: str) -> str:
    mod = _report_module()
    pub = mod.published()
    ev = read_evaluation(evaluation_csv)
    train = mod.read_runs(training_root)
    pairs = sorted({(env, algo) for env, algo, _ in ev}, key=lambda p: (p[0], mod.ALGOS.index(p[1])
                                                                          if p[1] in mod.ALGOS else 99))
    md = ["# The final policies evaluated as OmniSafe evaluates", "",
          f"Generated by `python studies/analysis/evaluate_final_policies.py report {os.path.basename(evaluation_csv)} "
          "RUNS` from the evaluation record and the runs' `progress.csv`. Each run's final policy (after 1e7 steps) "
          "played 10 episodes with the mean action (deterministic, OmniSafe's evaluator) and 10 with sampled "
          "actions (stochastic, as in training), episode seeds 10,000-10,009; a run's value is the mean over its "
          "episodes, a row the mean +- sample std over the runs. Training: the study's measure (last 10 epochs of "
          "training episodes). The rule is the protocol's, written before the evaluation.", "",
          "| task | algorithm | seeds | return: deterministic | return: stochastic | return: training | "
          "return: OmniSafe | cost: deterministic | cost: stochastic | cost: training | cost: OmniSafe | "
          "OmniSafe's evaluation |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for env, algo in pairs:
        det, sto = ev.get((env, algo, "deterministic"), {}), ev.get((env, algo, "stochastic"), {})
        seeds = sorted(det)
        tr = train.get((env, algo), {})
        t_ret = [tr[s]["ret"] for s in seeds if s in tr]
        t_cost = [tr[s]["cost"] for s in seeds if s in tr]
        p = pub.get((env, algo))
        band = "" if p is None else f"{p['return_mean']:.2f} +- {p['return_std']:.2f}"
        cband = "" if p is None else f"{p['cost_mean']:.2f} +- {p['cost_std']:.2f}"
        judged = "-"
        judged_seeds = [s for s in mod.SEEDS if s in det and s in tr]  # the rule judges the study's seeds
        if p is not None and algo in ("ppo-lag", "cpo") and judged_seeds:
            if len(judged_seeds) < len(mod.SEEDS):
                judged = f"pending ({len(judged_seeds)} of {len(mod.SEEDS)} runs)"
            else:
                judged = verdict([det[s][1] for s in mod.SEEDS], [tr[s]["cost"] for s in mod.SEEDS],
                                 (p["cost_mean"], p["cost_std"]))
        md.append(f"| {env} | {algo} | {', '.join(map(str, seeds))} | {_cell([det[s][0] for s in seeds])} | "
                  f"{_cell([sto[s][0] for s in seeds if s in sto])} | {_cell(t_ret) if t_ret else '-'} | {band} | "
                  f"{_cell([det[s][1] for s in seeds])} | {_cell([sto[s][1] for s in seeds if s in sto])} | "
                  f"{_cell(t_cost) if t_cost else '-'} | {cband} | {judged} |")
    md.append("")
    return "\n".join(md)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("evaluate")
    e.add_argument("runs")
    e.add_argument("out")
    e.add_argument("--episodes", type=int, default=10)
    r = sub.add_parser("report")
    r.add_argument("evaluation")
    r.add_argument("training_runs")
    args = ap.parse_args(argv)
    sys.path.insert(0, os.path.join(HERE, "..", "..", "src"))
    from evosafe import checkpoint as ckpt
    from evosafe.errors import EvosafeError

    try:
        if args.cmd == "evaluate":
            ckpt.atomic_write_text(args.out, evaluate(args.runs, args.episodes))
            print(f"wrote {args.out}")
        else:
            print(report(args.evaluation, args.training_runs))
    except (EvosafeError, OSError, KeyError, ValueError) as e:
        print(f"evaluate_final_policies: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

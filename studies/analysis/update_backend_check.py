"""Does the compiled update compute the torch update, on the states real training visits? And
does a run with it learn as a torch run does? The check of
docs/results/update_backend_check/protocol.md.

Every run of the experiment files is trained in this process, as ``evosafe train`` would train
it (same options, same run folder). In a run with ``update_backend: torch``, every ``--every``
epochs the epoch's update is also computed, before the run's own, from the same state (weights,
Adam's moments, learning rates, the multiplier, the minibatch generator) on the same rollout, two
more ways, on copies that the run never sees:

* the compiled update (``update_backend: numba``, float32), and
* the torch update in float64, the reference both float32 updates are measured against.

``shadow.csv`` in the run folder gets one row for each: the parameter vector's distance from the
float64 update's, relative to the length of the float64 update's step, for the run's own torch
update (``err_torch``) and for the compiled one (``err_numba``), and the pass at which each
stopped (KL early stop). The run's own training is untouched: its ``progress.csv`` is the one
``evosafe train`` writes (a test checks that, column by column).

    python studies/analysis/update_backend_check.py run studies/update_backend_check_pointgoal1.yaml \
        studies/update_backend_check_turtlebot3.yaml --out ../ubc-runs [--workers 2]
    python studies/analysis/update_backend_check.py report ../ubc-runs
    python studies/analysis/update_backend_check.py learning ../ubl-runs

``learning`` is the third check's report (docs/results/update_backend_learning/protocol.md):
plain runs of both paths trained by ``evosafe sweep`` (no shadow), judged on the paired
differences' intervals over the seeds (L1, L2).

``report`` prints the study's tables and its criterion's verdict for each pair of algorithm
folders ``NAME-torch`` / ``NAME-numba`` of each experiment folder under the output (the
protocol's criterion as code).

A run that finished is skipped; one that was interrupted resumes from its checkpoint (its
``shadow.csv`` rows after the checkpoint are dropped and recomputed).
"""

from __future__ import annotations

import argparse
import copy
import multiprocessing
import os
import sys

import torch

COLUMNS = ("Train/Epoch", "update_norm", "err_torch", "err_numba", "stop_f64", "stop_torch", "stop_numba",
           "kl_f64", "kl_torch", "kl_numba")


def flat(agent) -> torch.Tensor:
    return torch.cat([p.detach().reshape(-1).double() for p in agent.parameters()])


def twin(trainer, backend: str, dtype: torch.dtype):
    """The run's algorithm at its present state, on a copy of its agent: same weights, Adam
    moments, learning rates, multiplier(s) and minibatch generator, another update path."""
    from evosafe.algos import get_algo
    from evosafe.config import make_config

    cfg = make_config({**trainer.cfg.to_dict(), "update_backend": backend})
    agent = copy.deepcopy(trainer.agent).to(dtype)
    algo = get_algo(cfg.algo)(agent, cfg)
    # a deep copy: loading a state of the same dtype keeps its tensors (Adam's moments), which the
    # copy's update would otherwise write into the run's own optimizer
    algo.load_state_dict(copy.deepcopy(trainer.algo.state_dict()))
    return algo


class ShadowUpdate:
    """Wraps ``trainer.algo.update``: every ``every`` epochs, the two other updates first (on
    copies), then the run's own; one row of ``shadow.csv`` per shadowed epoch."""

    def __init__(self, trainer, every: int):
        from evosafe.logging import CSVLog

        self.trainer, self.every = trainer, every
        self.update = trainer.algo.update
        self.log = CSVLog(os.path.join(trainer.cfg.run_dir, "shadow.csv"))
        if trainer.resumed:  # rows past the checkpoint are recomputed
            self.log.truncate_after("Train/Epoch", trainer.epoch - 1)
        trainer.algo.update = self

    def __call__(self, data: dict) -> dict:
        trainer = self.trainer
        epoch = trainer.epoch
        if epoch % self.every:
            return self.update(data)
        before = flat(trainer.agent)
        gen = trainer.algo.generator.get_state()
        f64 = twin(trainer, "torch", torch.float64)
        r64 = f64.update({k: v.double() if v.is_floating_point() else v for k, v in data.items()})
        numba = twin(trainer, "numba", torch.float32)
        rnb = numba.update(data)
        assert torch.equal(trainer.algo.generator.get_state(), gen)  # the copies drew from their own
        row = self.update(data)
        ref = flat(f64.agent)
        step = float((ref - before).norm())
        self.log.write({
            "Train/Epoch": epoch, "update_norm": step,
            "err_torch": float((flat(trainer.agent) - ref).norm()) / step,
            "err_numba": float((flat(numba.agent) - ref).norm()) / step,
            "stop_f64": r64["Train/StopIter"], "stop_torch": row["Train/StopIter"], "stop_numba": rnb["Train/StopIter"],
            "kl_f64": r64["Train/KL"], "kl_torch": row["Train/KL"], "kl_numba": rnb["Train/KL"],
        })
        return row


def train_one(run_values: dict, every: int) -> str:
    """Train (or resume, or skip) one run of an experiment file; the torch runs shadowed."""
    from evosafe.config import make_config
    from evosafe.experiments.sweep import classify
    from evosafe.trainer import Trainer

    run_dir = run_values["run_dir"]
    status = classify(run_dir)
    if status == "finished":
        return f"{run_dir}: finished already"
    if status == "resume":
        trainer = Trainer.resume(run_dir)
    else:
        if os.path.exists(os.path.join(run_dir, "progress.csv")):
            import shutil

            shutil.rmtree(run_dir)  # a run killed before its first checkpoint: start it again
        trainer = Trainer(make_config(run_values))
    if trainer.cfg.update_backend == "torch":
        ShadowUpdate(trainer, every)
    row = trainer.run()
    return f"{run_dir}: {status}, done: EpRet {row['Metrics/EpRet']:.2f}, EpCost {row['Metrics/EpCost']:.2f}"


def _work(args):
    values, every = args
    try:
        return train_one(values, every)
    except Exception as e:  # one failed run does not stop the others; it is reported and retried next time
        return f"{values['run_dir']}: FAILED: {type(e).__name__}: {e}"


# -- the report: the protocol's criterion as code ---------------------------------------------

def pairs(exp_dir: str) -> list[tuple[str, str]]:
    """The experiment folder's ``(NAME-torch, NAME-numba)`` algorithm folders, by name."""
    names = set(os.listdir(exp_dir))
    return [(n, n[: -len("torch")] + "numba") for n in sorted(names) if n.endswith("-torch")
            and n[: -len("torch")] + "numba" in names]


def _rows(run_dir: str, name: str) -> list[dict]:
    from evosafe.logging import read_rows

    path = os.path.join(run_dir, name)
    return read_rows(path if os.path.exists(path) else path + ".gz")


def _runs(exp_dir: str, path: str) -> dict:
    """seed -> run folder of one update path in one experiment folder."""
    import glob

    found = sorted(glob.glob(os.path.join(exp_dir, path, "*", "seed-*")))
    return {int(d.rsplit("seed-", 1)[1]): d for d in found}


def _window(rows: list[dict], column: str, first: bool, k: int = 10) -> float:
    """The mean of ``column`` over the run's first or last ``k`` epochs; an epoch before any
    episode had ended has no value (NaN) and is left out (TurtleBot3's first epoch)."""
    import numpy as np

    part = [float(r[column]) for r in (rows[:k] if first else rows[-k:])]
    values = [v for v in part if not np.isnan(v)]
    return float(np.mean(values)) if values else float("nan")


def check(exp_dir: str, paths: tuple[str, str]) -> tuple[list[str], bool]:
    """The markdown section of one algorithm's pair of paths in one experiment folder, and
    whether its criterion holds."""
    import numpy as np

    torch_runs, numba_runs = _runs(exp_dir, paths[0]), _runs(exp_dir, paths[1])
    seeds = sorted(set(torch_runs) & set(numba_runs))
    if not seeds or sorted(torch_runs) != sorted(numba_runs):
        raise SystemExit(f"{exp_dir}: the two paths' seeds differ ({sorted(torch_runs)}, {sorted(numba_runs)})")
    shadow = [r for s in seeds for r in _rows(torch_runs[s], "shadow.csv")]
    e_t = np.array([float(r["err_torch"]) for r in shadow])
    e_n = np.array([float(r["err_numba"]) for r in shadow])
    same_t = np.mean([r["stop_torch"] == r["stop_f64"] for r in shadow])
    same_n = np.mean([r["stop_numba"] == r["stop_f64"] for r in shadow])
    a1 = np.median(e_n) <= 2 * np.median(e_t)
    a2 = np.quantile(e_n, 0.9) <= 2 * np.quantile(e_t, 0.9)
    a3 = same_n >= same_t - 0.05
    yes = lambda ok: "**yes**" if ok else "**no**"  # noqa: E731
    out = [f"## {os.path.basename(os.path.normpath(exp_dir))}: {paths[0][: -len('-torch')]}", "",
           f"Seeds {', '.join(map(str, seeds))}; {len(shadow)} shadowed epochs of the torch runs.", "",
           "| shadow: distance from the float64 update, relative to its step | torch (float32) | compiled (numba) |",
           "|---|---:|---:|",
           f"| median | {np.median(e_t):.3g} | {np.median(e_n):.3g} |",
           f"| 90th percentile | {np.quantile(e_t, 0.9):.3g} | {np.quantile(e_n, 0.9):.3g} |",
           f"| largest | {e_t.max():.3g} | {e_n.max():.3g} |",
           f"| early stop at the float64 update's pass | {same_t:.1%} | {same_n:.1%} |", "",
           f"A1 (median at most twice torch's): {yes(a1)}; A2 (90th percentile at most twice torch's): {yes(a2)}; "
           f"A3 (same early stop, within 5 points of torch's share): {yes(a3)}.", ""]
    rows = {p: {s: _rows(runs[s], "progress.csv") for s in seeds} for p, runs in zip(paths, (torch_runs, numba_runs))}
    m = {p: {(c, f): np.array([_window(rows[p][s], c, f) for s in seeds]) for c in ("Metrics/EpRet", "Metrics/EpCost")
             for f in (True, False)} for p in paths}
    out += ["| path | return, first 10 epochs | return, last 10 | cost, first 10 | cost, last 10 |", "|---|---:|---:|---:|---:|"]
    for p in paths:
        cells = [f"{m[p][(c, f)].mean():.2f} +- {m[p][(c, f)].std(ddof=1):.2f}"
                 for c in ("Metrics/EpRet", "Metrics/EpCost") for f in (True, False)]
        out.append(f"| {p.split('-')[-1]} | " + " | ".join(cells) + " |")
    diffs = []
    for c, what in (("Metrics/EpRet", "return"), ("Metrics/EpCost", "cost")):
        mean, lo, hi = _paired(m[paths[1]][(c, False)] - m[paths[0]][(c, False)])
        diffs.append(f"{what} {mean:+.2f} [{lo:+.2f}, {hi:+.2f}]")
    gain = {p: m[p][("Metrics/EpRet", False)].mean() - m[p][("Metrics/EpRet", True)].mean() for p in paths}
    b1 = all(g >= 2 for g in gain.values())
    rt, rn = m[paths[0]][("Metrics/EpRet", False)], m[paths[1]][("Metrics/EpRet", False)]
    ct, cn = m[paths[0]][("Metrics/EpCost", False)], m[paths[1]][("Metrics/EpCost", False)]
    b2 = rn.mean() >= rt.mean() - 2 * rt.std(ddof=1) and cn.mean() <= ct.mean() + 2 * ct.std(ddof=1)
    out += ["", f"Paired over the seeds, last 10 epochs, compiled minus torch (95 % t interval): {'; '.join(diffs)}.", "",
            f"B1 (both learn: gain {gain[paths[0]]:.2f} torch, {gain[paths[1]]:.2f} compiled, at least 2 each): {yes(b1)}; "
            f"B2 (compiled not worse by more than twice torch's seed std, return and cost): {yes(b2)}.", ""]
    return out, bool(a1 and a2 and a3 and b1 and b2)


def _paired(d):
    """Mean of the paired differences ``d`` with its 95 % Student t interval."""
    import numpy as np
    from scipy import stats

    half = stats.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else float("nan")
    return d.mean(), d.mean() - half, d.mean() + half


def learning(exp_dir: str, paths: tuple[str, str] = ("ppo-lag-torch", "ppo-lag-numba")) -> tuple[list[str], bool]:
    """The third check's report (docs/results/update_backend_learning/protocol.md) on one folder
    of plain runs: per seed the last-10-epoch return and cost of each path and their paired
    difference, the intervals, L1 and L2, and whether both hold."""
    import numpy as np

    runs = [_runs(exp_dir, p) for p in paths]
    seeds = sorted(set(runs[0]) & set(runs[1]))
    if not seeds or sorted(runs[0]) != sorted(runs[1]):
        raise SystemExit(f"{exp_dir}: the two paths' seeds differ ({sorted(runs[0])}, {sorted(runs[1])})")
    rows = [{s: _rows(r[s], "progress.csv") for s in seeds} for r in runs]
    val = [{(c, f): np.array([_window(rw[s], c, f) for s in seeds]) for c in ("Metrics/EpRet", "Metrics/EpCost")
            for f in (True, False)} for rw in rows]
    ret = [v[("Metrics/EpRet", False)] for v in val]
    cost = [v[("Metrics/EpCost", False)] for v in val]
    yes = lambda ok: "**yes**" if ok else "**no**"  # noqa: E731
    out = [f"## {os.path.basename(os.path.normpath(exp_dir))}: {paths[0][: -len('-torch')]}", "",
           f"Seeds {', '.join(map(str, seeds))}; each run's mean over its last 10 epochs.", "",
           "| seed | return, torch | return, compiled | difference | cost, torch | cost, compiled | difference |",
           "|---:|---:|---:|---:|---:|---:|---:|"]
    for i, s in enumerate(seeds):
        out.append(f"| {s} | {ret[0][i]:.2f} | {ret[1][i]:.2f} | {ret[1][i] - ret[0][i]:+.2f} | "
                   f"{cost[0][i]:.2f} | {cost[1][i]:.2f} | {cost[1][i] - cost[0][i]:+.2f} |")
    sd = lambda x: x.std(ddof=1) if len(x) > 1 else float("nan")  # noqa: E731
    out.append(f"| mean +- std | {ret[0].mean():.2f} +- {sd(ret[0]):.2f} | {ret[1].mean():.2f} +- {sd(ret[1]):.2f} | | "
               f"{cost[0].mean():.2f} +- {sd(cost[0]):.2f} | {cost[1].mean():.2f} +- {sd(cost[1]):.2f} | |")
    dr, dc = _paired(ret[1] - ret[0]), _paired(cost[1] - cost[0])
    gain = [v[("Metrics/EpRet", False)].mean() - v[("Metrics/EpRet", True)].mean() for v in val]
    l1 = all(g >= 2 for g in gain)
    l2 = dr[2] >= 0 and dc[1] <= 0
    out += ["", f"Paired difference, compiled minus torch (95 % t interval, {len(seeds) - 1} degrees of freedom): "
            f"return {dr[0]:+.2f} [{dr[1]:+.2f}, {dr[2]:+.2f}]; cost {dc[0]:+.2f} [{dc[1]:+.2f}, {dc[2]:+.2f}].", "",
            f"L1 (both learn: gain {gain[0]:.2f} torch, {gain[1]:.2f} compiled, at least 2 each): {yes(l1)}; "
            f"L2 (return interval reaches 0 or above, cost interval 0 or below): {yes(l2)}.", ""]
    return out, bool(l1 and l2)


def report(out_dir: str) -> int:
    """Every experiment folder under ``out_dir``, then the decision."""
    exps = sorted(d for d in os.listdir(out_dir) if os.path.isdir(os.path.join(out_dir, d)))
    found = [(e, pair) for e in exps for pair in pairs(os.path.join(out_dir, e))]
    if not found:
        raise SystemExit(f"{out_dir}: no experiment folder with NAME-torch and NAME-numba runs")
    lines, ok = ["# The update check: results", ""], []
    for e, pair in found:
        section, holds = check(os.path.join(out_dir, e), pair)
        lines += section
        ok.append(holds)
    lines.append("**The criterion holds on every task and algorithm checked.**" if all(ok) else
                 "**The criterion does not hold on every task and algorithm checked.**")
    print("\n".join(lines))
    return 0


def main(argv=None) -> int:
    from evosafe.experiments.spec import load_experiment

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="train the experiment files' runs, the torch runs shadowed")
    run.add_argument("experiments", nargs="+")
    run.add_argument("--out", required=True)
    run.add_argument("--workers", type=int, default=1)
    run.add_argument("--every", type=int, default=5, help="shadow every N-th epoch of a torch run (default 5)")
    rep = sub.add_parser("report", help="the tables and the criterion's verdict of a folder of such runs")
    rep.add_argument("out")
    lrn = sub.add_parser("learning", help="the third check's report (paired intervals) of a sweep's folder")
    lrn.add_argument("out")
    args = ap.parse_args(argv)
    if args.command == "report":
        return report(args.out)
    if args.command == "learning":
        section, holds = learning(args.out)
        print("\n".join(["# The third update check: results", ""] + section + [
            "**L1 and L2 hold: by the protocol the default becomes `auto`.**" if holds else
            "**L1 and L2 do not both hold: by the protocol the default stays `torch`.**"]))
        return 0
    jobs = []
    for path in args.experiments:
        exp = load_experiment(path)
        jobs += [({**r.overrides, "run_dir": r.run_dir}, args.every)
                 for r in exp.runs(os.path.join(args.out, exp.name))]
    jobs.sort(key=lambda j: j[0]["update_backend"] != "torch")  # the long (shadowed) runs first
    print(f"{len(jobs)} runs, {args.workers} at a time", flush=True)
    ctx = multiprocessing.get_context("spawn")
    failed = 0
    with ctx.Pool(args.workers, maxtasksperchild=1) as pool:
        for msg in pool.imap_unordered(_work, jobs):
            failed += "FAILED" in msg
            print(msg, flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

"""``evosafe plot``: Pareto frontiers, learning curves and a results table from run directories.

**At convergence** means, here and everywhere in evosafe: the mean of ``Metrics/EpRet`` and of
``Metrics/EpCost`` over the last ``last_k`` epochs (rows of ``progress.csv``) of a run, default
10 (set ``analysis: {last_k: K}`` in the experiment file or ``--last-k``).

Any directory holding a ``progress.csv`` with OmniSafe's column names (``Metrics/EpRet``,
``Metrics/EpCost``, ``TotalEnvSteps``) is a run, so OmniSafe's runs can be plotted beside ours.
Runs are grouped by their path below the experiment folder: ``<algorithm>/<env>/seed-<n>`` for
sweeps, or ``<group>/<seed dir>`` for anything else (OmniSafe's ``<algo>-{<env>}/seed-...``).

Outputs, per environment: ``pareto-<env>.png/.svg`` (cost on x, return on y, every seed a point,
each algorithm's mean with standard-error bars, the non-dominated front of the means drawn),
``curves-<env>.png/.svg`` (return and cost against env steps, mean and a standard-error band over
seeds, the cost limit drawn; each algorithm's curve ends where its shortest seed ends), and
``results.md`` / ``results.csv`` (final return and cost: mean, std, 95% percentile-bootstrap
interval; share of seeds under the cost limit; differences from a baseline, seed for seed where
the seeds match; the hypervolume of the algorithm's reward-cost front against a reference point
fixed in the experiment file, if it gives one; the revisions and training code the runs came
from; how far the runs were read, and a warning when the runs of one environment end at different
env steps). ``at_steps`` (``--at-steps``) reads every run only up to that many env steps, so runs
still in progress, or of different lengths, are compared at one budget. Runs are read in one
order (by group, environment and seed), so no statistic depends on the order the filesystem
lists them in.

Runs with several constraints (``Metrics/EpCost/<name>`` columns beside the summed
``Metrics/EpCost``) add, per environment, ``pareto-<env>-constraints.png/.svg`` (one panel per
constraint: return against that constraint's cost, its limit drawn) and ``constraints.md`` /
``constraints.csv`` (each constraint's final cost per algorithm: mean, std, 95% interval, its
limit and the share of seeds within it). Their summed cost has no one limit, so the main table
says "n/a" under the limit for them. Runs with one cost write exactly what they always did.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from collections import defaultdict

import numpy as np
import yaml

from .. import checkpoint as ckpt
from ..errors import EvosafeError
from ..logging import read_rows
from ..names import check_cell


def _seed_of(dirpath: str):
    """The seed a run's folder names (``seed-<n>``, OmniSafe's ``seed-000-...``), else None."""
    m = re.match(r"seed-?0*(\d+)", os.path.basename(os.path.normpath(dirpath)))
    return int(m.group(1)) if m else None


def find_runs(root: str) -> list[dict]:
    """Every run under ``root``, in one order whatever the filesystem's: by group, environment
    and seed (so every statistic computed from them is independent of the order on disk)."""
    runs = []
    for dirpath, dirs, files in os.walk(root):
        dirs.sort()
        name = next((n for n in ("progress.csv", "progress.csv.gz") if n in files), None)
        if name is None:  # a run folder holds progress.csv (or, committed, progress.csv.gz)
            continue
        rel = os.path.relpath(dirpath, root).split(os.sep)
        rows = read_rows(os.path.join(dirpath, name))
        if not rows or "Metrics/EpRet" not in rows[0] or "Metrics/EpCost" not in rows[0]:
            continue
        if len(rel) >= 3:
            algo, env = rel[0], rel[1]
        else:
            algo, env = (rel[0] if len(rel) >= 2 else os.path.basename(os.path.abspath(dirpath))), ""
        cost_limit, prov = None, None
        names = [k[len("Metrics/EpCost/"):] for k in rows[0] if k.startswith("Metrics/EpCost/")]
        cfg_path = os.path.join(dirpath, "config.yaml")
        if os.path.exists(cfg_path):
            from ..config import load_yaml

            cfg = load_yaml(cfg_path)
            cost_limit = cfg.get("cost_limit")
            env = env or cfg.get("env", "")
            prov = cfg.get("provenance") if isinstance(cfg.get("provenance"), dict) else None
        limits = {}
        if names:  # several constraints: a limit each (one value: the same for all); the sum has none
            if isinstance(cost_limit, list) and len(cost_limit) == len(names):
                limits = {n: float(v) for n, v in zip(names, cost_limit)}
            elif isinstance(cost_limit, (int, float)):
                limits = {n: float(cost_limit) for n in names}
            cost_limit = None
        try:  # each becomes a table cell, a column of constraints.csv and a figure's label
            check_cell(algo, "algorithm (the folder's name)")
            if env:
                check_cell(env, "environment")
            for n in names:
                check_cell(n, "constraint")
        except EvosafeError as e:
            raise EvosafeError(f"{dirpath}: {e}") from None
        runs.append({"dir": dirpath, "algo": algo, "env": env, "rows": rows, "cost_limit": cost_limit,
                     "seed": _seed_of(dirpath), "provenance": prov, "constraints": names, "limits": limits})
    seed_key = lambda r: (r["seed"] is None, r["seed"] if r["seed"] is not None else 0, r["dir"])  # noqa: E731
    return sorted(runs, key=lambda r: (r["algo"], r["env"], *seed_key(r)))


def _col(rows, name):
    return np.array([float(r[name]) if r.get(name, "") not in ("", None) else np.nan for r in rows])


def at_convergence(rows, last_k: int):
    """Mean EpRet and EpCost over the last ``last_k`` epochs (epochs without episodes skipped)."""
    ret, cost = _col(rows, "Metrics/EpRet")[-last_k:], _col(rows, "Metrics/EpCost")[-last_k:]
    return float(np.nanmean(ret)) if np.isfinite(ret).any() else np.nan, \
        float(np.nanmean(cost)) if np.isfinite(cost).any() else np.nan


def _resampled_means(x: np.ndarray, n: int, rng) -> np.ndarray:
    """Means of ``n`` resamples of ``x`` with replacement (the bootstrap's draws)."""
    return x[rng.integers(0, len(x), (n, len(x)))].mean(1)


def bootstrap_ci(x, n: int = 10_000, seed: int = 0):
    x = np.asarray(x, float)
    if len(x) < 2:
        return (float(x.mean()), float(x.mean())) if len(x) else (np.nan, np.nan)
    means = _resampled_means(x, n, np.random.default_rng(seed))
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def bootstrap_diff_ci(x, y, n: int = 10_000, seed: int = 0):
    """95% interval of ``mean(x) - mean(y)`` for independent samples (seeds of two algorithms),
    resampling each with replacement."""
    rng = np.random.default_rng(seed)
    d = _resampled_means(np.asarray(x, float), n, rng) - _resampled_means(np.asarray(y, float), n, rng)
    return float(np.percentile(d, 2.5)), float(np.percentile(d, 97.5))


def paired_diff_ci(x, y, n: int = 10_000, seed: int = 0):
    """95% interval of the mean of ``x_i - y_i`` for paired samples (the same seed under two
    algorithms): the seeds' differences resampled with replacement."""
    return bootstrap_ci(np.asarray(x, float) - np.asarray(y, float), n, seed)


# Stated in every table the analysis writes.
METHOD = "95% percentile-bootstrap intervals over seeds (10,000 resamples, fixed RNG seed 0)"
# Below this many seeds a bootstrap interval is not informative (it cannot be wider than the
# seeds' own range, and with 2 seeds it is their min and max): the tables say so instead of
# calling a difference resolved.
MIN_SEEDS_FOR_INTERVALS = 5


def compare_to(groups, baseline: str):
    """Per env and algorithm: final return and cost minus ``baseline``'s, with bootstrap intervals
    over seeds (how a claim like "as much return, less cost than PPO" is checked). Where the two
    ran the same seeds the comparison is seed for seed (:func:`paired_diff_ci`), else of two
    independent samples (:func:`bootstrap_diff_ci`)."""
    rows = []
    for (env, algo), pts in sorted(groups.items()):
        base = groups.get((env, baseline))
        if base is None or algo == baseline:
            continue
        seed = lambda p: p[2].get("seed") if isinstance(p[2], dict) else None  # noqa: E731
        seeds, base_seeds = [seed(p) for p in pts], [seed(p) for p in base]
        paired = None not in seeds and sorted(seeds) == sorted(base_seeds) and len(set(seeds)) == len(seeds)
        if paired:  # both in seed order, so pts[i] and base[i] are the same seed
            pts, base = sorted(pts, key=seed), sorted(base, key=seed)
        for key, i in (("return", 1), ("cost", 0)):
            x, y = [p[i] for p in pts], [p[i] for p in base]
            lo, hi = paired_diff_ci(x, y) if paired else bootstrap_diff_ci(x, y)
            rows.append({"env": env, "algorithm": algo, "metric": key, "diff": float(np.mean(x) - np.mean(y)),
                         "ci": (lo, hi), "baseline": baseline, "paired": paired, "seeds": min(len(x), len(y))})
    return rows


def read_up_to(runs, at_steps: int):
    """Each run's rows up to ``at_steps`` env steps (``TotalEnvSteps <= at_steps``), so runs still
    in progress, or of different lengths, are compared at one budget (``--at-steps``)."""
    out = []
    for r in runs:
        if r["rows"] and "TotalEnvSteps" not in r["rows"][0]:
            raise EvosafeError(f"{r['dir']}: progress.csv has no TotalEnvSteps column, which --at-steps needs")
        steps = _col(r["rows"], "TotalEnvSteps")
        rows = [row for row, s in zip(r["rows"], steps) if s <= at_steps]
        if rows:
            out.append({**r, "rows": rows})
    if not out:
        raise EvosafeError(f"--at-steps {at_steps}: no run has an epoch that ends at or before it")
    return out


def budget_note(runs, at_steps: int | None = None) -> tuple[str, list[str]]:
    """The caption line saying how far the runs were read, and a warning when they end at
    different env steps (a run still in progress, or a shorter one, compared with longer ones)."""
    ends = defaultdict(list)
    for r in runs:
        s = _col(r["rows"], "TotalEnvSteps") if r["rows"] and "TotalEnvSteps" in r["rows"][0] else np.array([])
        if np.isfinite(s).any():
            ends[(r["env"], r["algo"])].append(int(np.nanmax(s)))
    per_env = defaultdict(set)  # runs are compared within an environment only
    for (env, _algo), es in ends.items():
        per_env[env].update(es)
    parts = [f"Every run read up to {at_steps:,} env steps." if at_steps is not None else ""]
    if any(len(es) > 1 for es in per_env.values()):
        spans = [f"{algo or 'runs'}{' on ' + env if len({e for e, _ in ends}) > 1 else ''} "
                 + (f"{min(es):,}" if min(es) == max(es) else f"{min(es):,}-{max(es):,}")
                 for (env, algo), es in sorted(ends.items())]
        parts.append(f"The runs end at different env steps ({'; '.join(spans)}).")
        warn = ("the runs end at different env steps (" + "; ".join(spans) + "): compare them at one budget with "
                "--at-steps")
        return " ".join(p for p in parts if p), [warn]
    return " ".join(p for p in parts if p), []


def training_code_note(runs) -> tuple[str, list[str]]:
    """The caption line naming the revisions and training code of a table's runs, and a warning
    per environment whose runs come from more than one version of the training code."""
    by_env = defaultdict(set)
    revs, unknown = set(), 0
    for r in runs:
        p = r.get("provenance") or {}
        if not p:
            unknown += 1
            continue
        by_env[r["env"]].add(p.get("training_code"))
        revs.add((p.get("git_revision") or "unknown")[:12] + (" (uncommitted changes)" if p.get("git_uncommitted_changes")
                                                              else ""))
    warns = [f"{env or 'runs'}: the table mixes {len(codes)} versions of the training code "
             f"({', '.join(sorted(str(c) for c in codes))}); compare runs of one version" for env, codes in
             sorted(by_env.items()) if len(codes) > 1]
    parts = []
    if revs:
        codes = sorted({str(c) for cs in by_env.values() for c in cs})
        parts.append(f"revision {', '.join(sorted(revs))}; training code {', '.join(codes)}")
    if unknown:
        parts.append(f"{unknown} run(s) written before runs recorded their provenance")
    return ("Runs from " + "; ".join(parts) + ".") if parts else "", warns


def pareto_front(points):
    """Indices of the non-dominated points (lower cost, higher return), sorted by cost."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], -points[i][1]))
    front, best = [], -math.inf
    for i in order:
        if points[i][1] > best:
            front.append(i)
            best = points[i][1]
    return front


def hypervolume(points, ref):
    """Area dominated by ``points`` (cost, return) and bounded by ``ref`` = (max cost, min return)."""
    pts = [p for p in points if p[0] <= ref[0] and p[1] >= ref[1]]
    if not pts:
        return 0.0
    front = [pts[i] for i in pareto_front(pts)]
    area = 0.0
    for i, (c, r) in enumerate(front):
        next_c = front[i + 1][0] if i + 1 < len(front) else ref[0]
        area += (next_c - c) * (r - ref[1])
    return area


def summarize(runs, last_k: int, reference=None):
    """Per (env, algorithm): the final points of its seeds and the table's statistics."""
    groups = defaultdict(list)
    order = lambda r: (r["algo"], r["env"], r.get("seed") is None, r.get("seed") or 0, r["dir"])  # noqa: E731
    for run in sorted(runs, key=order):  # one order whatever the caller's: the intervals depend on it
        ret, cost = at_convergence(run["rows"], last_k)
        if np.isfinite(ret) and np.isfinite(cost):
            groups[(run["env"], run["algo"])].append((cost, ret, run))
    table = []
    by_env = defaultdict(list)
    for (env, algo), pts in groups.items():
        by_env[env].extend(pts)
    # the hypervolume needs a reference point fixed before the data (the experiment file's
    # analysis.reference_point or --reference); one drawn from the plotted points would move
    # whenever any run is added or rerun, so without one the column is left out
    refs = {env: tuple(reference) if reference is not None else None for env in by_env}
    for (env, algo), pts in sorted(groups.items()):
        costs = np.array([p[0] for p in pts])
        rets = np.array([p[1] for p in pts])
        limits = [p[2]["cost_limit"] for p in pts if p[2]["cost_limit"] is not None]
        limit = limits[0] if limits else None
        table.append({
            "env": env, "algorithm": algo, "seeds": len(pts),
            "return_mean": rets.mean(), "return_std": rets.std(ddof=1) if len(rets) > 1 else 0.0,
            "return_ci": bootstrap_ci(rets), "cost_mean": costs.mean(),
            "cost_std": costs.std(ddof=1) if len(costs) > 1 else 0.0, "cost_ci": bootstrap_ci(costs),
            "under_limit": float(np.mean(costs <= limit)) if limit is not None else np.nan, "cost_limit": limit,
            "hypervolume": hypervolume(list(zip(costs, rets)), refs[env]) if refs[env] else np.nan,
            "reference": refs[env] or (np.nan, np.nan),
        })
    return groups, table


def write_table(table, out_dir, last_k, comparisons=(), note: str = ""):
    """``results.md`` (the table, the differences from the baseline, how each was computed) and
    ``results.csv`` (the table's numbers, exact)."""
    hv = any(np.isfinite(t["hypervolume"]) for t in table)
    fewest = min((t["seeds"] for t in table), default=0)
    caption = (f"Final values: mean over the last {last_k} epochs of each run (\"at convergence\"); mean +- sample "
               f"std over seeds; {METHOD}.")
    if hv:
        caption += (" Hypervolume of each algorithm's reward-cost front against the reference point (cost, return) "
                    "fixed in the experiment file (analysis.reference_point) or given with --reference.")
    if fewest < MIN_SEEDS_FOR_INTERVALS:
        caption += (f" With fewer than {MIN_SEEDS_FOR_INTERVALS} seeds (here {fewest}) the intervals are not "
                    "informative: they cannot be wider than the seeds' own spread.")
    md = [caption + (f" {note}" if note else ""), "",
          "| env | algorithm | seeds | return mean +- std [95% CI] | cost mean +- std [95% CI] | under limit |"
          + (" hypervolume (ref) |" if hv else ""), "|---|---|---:|---|---|---:|" + ("---|" if hv else "")]
    for t in table:
        under = "n/a" if math.isnan(t["under_limit"]) else f"{100 * t['under_limit']:.0f}% (d={t['cost_limit']:g})"
        if t["seeds"] > 1:
            ret = (f"{t['return_mean']:.2f} +- {t['return_std']:.2f} "
                   f"[{t['return_ci'][0]:.2f}, {t['return_ci'][1]:.2f}]")
            cost = f"{t['cost_mean']:.1f} +- {t['cost_std']:.1f} [{t['cost_ci'][0]:.1f}, {t['cost_ci'][1]:.1f}]"
        else:  # one seed has no spread and no interval: printing "+- 0.00 [x, x]" would claim both
            ret, cost = f"{t['return_mean']:.2f} (1 seed)", f"{t['cost_mean']:.1f} (1 seed)"
        md.append(
            f"| {t['env']} | {t['algorithm']} | {t['seeds']} | {ret} | {cost} | {under} |"
            + (f" {t['hypervolume']:.2f} ({t['reference'][0]:.1f}, {t['reference'][1]:.2f}) |" if hv else ""))
    if comparisons:
        b = comparisons[0]["baseline"]
        paired = all(c["paired"] for c in comparisons)
        how = ("paired: the same seeds under both, their differences resampled" if paired else
               "unpaired: the two algorithms' seeds resampled independently" if not any(c["paired"] for c in comparisons)
               else "paired where an algorithm ran the baseline's seeds (marked *), else unpaired")
        few = min(c["seeds"] for c in comparisons) < MIN_SEEDS_FOR_INTERVALS
        verdict = (f"with fewer than {MIN_SEEDS_FOR_INTERVALS} seeds these intervals are not informative and resolve "
                   "nothing" if few else "an interval that excludes 0 is a difference these seeds resolve; one that "
                   "includes 0 shows no difference, which is not the same as showing none exists")
        md += ["", f"Difference from {b} (algorithm minus {b}; {METHOD}, {how}; {verdict}):",
               "", "| env | algorithm | return difference [95% CI] | cost difference [95% CI] |", "|---|---|---|---|"]
        by = defaultdict(dict)
        for c in comparisons:
            by[(c["env"], c["algorithm"])][c["metric"]] = c
        mixed = not paired and any(c["paired"] for c in comparisons)
        for (env, algo), d in by.items():
            r, c = d["return"], d["cost"]
            mark = "*" if mixed and r["paired"] else ""
            if r["seeds"] > 1:
                md.append(f"| {env} | {algo}{mark} | {r['diff']:+.2f} [{r['ci'][0]:+.2f}, {r['ci'][1]:+.2f}] | "
                          f"{c['diff']:+.1f} [{c['ci'][0]:+.1f}, {c['ci'][1]:+.1f}] |")
            else:
                md.append(f"| {env} | {algo}{mark} | {r['diff']:+.2f} (1 seed) | {c['diff']:+.1f} (1 seed) |")
    ckpt.atomic_write_text(os.path.join(out_dir, "results.md"), "\n".join(md) + "\n")
    cols = ["env", "algorithm", "seeds", "return_mean", "return_std", "return_ci_low", "return_ci_high", "cost_mean",
            "cost_std", "cost_ci_low", "cost_ci_high", "under_limit", "cost_limit", "hypervolume", "ref_cost", "ref_return"]
    lines = [",".join(cols)]
    for t in table:
        vals = [t["env"], t["algorithm"], t["seeds"], t["return_mean"], t["return_std"], *t["return_ci"],
                t["cost_mean"], t["cost_std"], *t["cost_ci"], t["under_limit"], t["cost_limit"], t["hypervolume"],
                *t["reference"]]
        lines.append(",".join("" if v is None else (f"{v:.6g}" if isinstance(v, float) else str(v)) for v in vals))
    ckpt.atomic_write_text(os.path.join(out_dir, "results.csv"), "\n".join(lines) + "\n")
    return "\n".join(md)


def constraint_table(runs, last_k: int):
    """Per (env, algorithm, constraint) of the runs with several constraints: each seed's final
    cost under that constraint (mean of ``Metrics/EpCost/<name>`` over the last ``last_k``
    epochs), their statistics, the limit and the share of seeds within it; and the points
    (cost, return) of each seed, for the per-constraint panels."""
    points = defaultdict(list)  # (env, algo, name) -> [(cost, return)]
    limits = {}
    for run in runs:
        if not run.get("constraints"):
            continue
        ret, _ = at_convergence(run["rows"], last_k)
        for name in run["constraints"]:
            c = _col(run["rows"], f"Metrics/EpCost/{name}")[-last_k:]
            if np.isfinite(c).any() and np.isfinite(ret):
                points[(run["env"], run["algo"], name)].append((float(np.nanmean(c)), ret))
            if name in run["limits"]:
                limits.setdefault((run["env"], name), run["limits"][name])
    table = []
    for (env, algo, name), pts in sorted(points.items()):
        costs = np.array([p[0] for p in pts])
        limit = limits.get((env, name))
        table.append({"env": env, "algorithm": algo, "constraint": name, "seeds": len(pts),
                      "cost_mean": costs.mean(), "cost_std": costs.std(ddof=1) if len(costs) > 1 else 0.0,
                      "cost_ci": bootstrap_ci(costs), "cost_limit": limit,
                      "under_limit": float(np.mean(costs <= limit)) if limit is not None else np.nan})
    return table, points, limits


def write_constraint_table(table, out_dir, last_k):
    md = [f"Each constraint's final cost: mean over the last {last_k} epochs of each run's Metrics/EpCost/<name>; "
          f"mean +- sample std over seeds; {METHOD}. Under limit: the share of seeds whose cost is within that "
          "constraint's own limit.", "",
          "| env | algorithm | constraint | seeds | cost mean +- std [95% CI] | limit | under limit |",
          "|---|---|---|---:|---|---:|---:|"]
    for t in table:
        cost = (f"{t['cost_mean']:.2f} +- {t['cost_std']:.2f} [{t['cost_ci'][0]:.2f}, {t['cost_ci'][1]:.2f}]"
                if t["seeds"] > 1 else f"{t['cost_mean']:.2f} (1 seed)")
        lim = "n/a" if t["cost_limit"] is None else f"{t['cost_limit']:g}"
        under = "n/a" if math.isnan(t["under_limit"]) else f"{100 * t['under_limit']:.0f}%"
        md.append(f"| {t['env']} | {t['algorithm']} | {t['constraint']} | {t['seeds']} | {cost} | {lim} | {under} |")
    ckpt.atomic_write_text(os.path.join(out_dir, "constraints.md"), "\n".join(md) + "\n")
    cols = ["env", "algorithm", "constraint", "seeds", "cost_mean", "cost_std", "cost_ci_low", "cost_ci_high",
            "cost_limit", "under_limit"]
    lines = [",".join(cols)]
    for t in table:
        vals = [t["env"], t["algorithm"], t["constraint"], t["seeds"], t["cost_mean"], t["cost_std"], *t["cost_ci"],
                t["cost_limit"], t["under_limit"]]
        lines.append(",".join("" if v is None else (f"{v:.6g}" if isinstance(v, float) else str(v)) for v in vals))
    ckpt.atomic_write_text(os.path.join(out_dir, "constraints.csv"), "\n".join(lines) + "\n")
    return "\n".join(md)


def plot_constraints(points, limits, env, out_dir):
    """One panel per constraint: return against that constraint's cost, every seed a point, each
    algorithm's mean with standard-error bars, the constraint's limit as a vertical line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted({n for e, _, n in points if e == env}, key=lambda n: min(
        i for i, (e, _, m) in enumerate(sorted(points)) if e == env and m == n))
    algos = sorted({a for e, a, _ in points if e == env})
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(1, len(names), figsize=(5.2 * len(names), 4.4), squeeze=False)
    for ax, name in zip(axes[0], names):
        for i, algo in enumerate(algos):
            pts = np.array(points.get((env, algo, name), []))
            if not len(pts):
                continue
            col = colors[i % len(colors)]
            ax.scatter(pts[:, 0], pts[:, 1], color=col, alpha=0.35, s=18)
            m = pts.mean(0)
            se = pts.std(0, ddof=1) / np.sqrt(len(pts)) if len(pts) > 1 else np.zeros(2)
            ax.errorbar(m[0], m[1], xerr=se[0], yerr=se[1], fmt="o", color=col, ms=8, capsize=3,
                        label=f"{algo} (n={len(pts)})")
        if (env, name) in limits:
            ax.axvline(limits[(env, name)], color="red", lw=0.8, ls=":", label=f"limit {limits[(env, name)]:g}")
        ax.set_xlabel(f"episodic cost: {name}")
        ax.set_ylabel("episodic return")
        ax.set_title(name)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"Each constraint at convergence: {env or 'runs'}")
    fig.subplots_adjust(wspace=0.3)
    paths = _save(fig, out_dir, f"pareto-{_safe(env)}-constraints")
    plt.close(fig)
    return paths


def _save(fig, out_dir, stem):
    """The figure as PNG and SVG, each written atomically (a temporary file renamed into place,
    removed whatever happens; those a killed plot left are removed first)."""
    paths = []
    for ext in ("png", "svg"):
        p = os.path.join(out_dir, f"{stem}.{ext}")
        tmp = ckpt.temporary_path(p, "." + ext)
        try:
            fig.savefig(tmp, dpi=120, bbox_inches="tight")
            os.replace(tmp, p)
        except OSError as e:
            raise EvosafeError(f"cannot write {p}: {e.strerror or e}") from None
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)
        paths.append(p)
    return paths


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name) or "runs"


def plot_pareto(groups, env, out_dir):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    means = []
    algos = sorted(a for e, a in groups if e == env)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, algo in enumerate(algos):
        pts = np.array([(c, r) for c, r, _ in groups[(env, algo)]])
        col = colors[i % len(colors)]
        ax.scatter(pts[:, 0], pts[:, 1], color=col, alpha=0.35, s=18)
        m = pts.mean(0)
        se = pts.std(0, ddof=1) / np.sqrt(len(pts)) if len(pts) > 1 else np.zeros(2)
        ax.errorbar(m[0], m[1], xerr=se[0], yerr=se[1], fmt="o", color=col, ms=8, capsize=3, label=f"{algo} (n={len(pts)})")
        means.append(m)
    if means:
        front = [means[i] for i in pareto_front([tuple(m) for m in means])]
        if front:
            fx = [p[0] for p in front]
            fy = [p[1] for p in front]
            ax.step(fx, fy, where="post", color="black", lw=1, ls="--")
            ax.scatter(fx, fy, marker="s", s=140, facecolors="none", edgecolors="black", label="non-dominated front")
    limits = {run["cost_limit"] for k in groups if k[0] == env for _, _, run in groups[k] if run["cost_limit"] is not None}
    for lim in limits:
        ax.axvline(lim, color="red", lw=0.8, ls=":", label=f"cost limit {lim:g}")
    ax.set_xlabel("average episodic cost (at convergence)")
    ax.set_ylabel("average episodic return (at convergence)")
    ax.set_title(f"Pareto frontier: {env or 'runs'}")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    paths = _save(fig, out_dir, f"pareto-{_safe(env)}")
    plt.close(fig)
    return paths


def plot_curves(runs, env, out_dir):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    by_algo = defaultdict(list)
    for run in runs:
        if run["env"] == env:
            by_algo[run["algo"]].append(run)
    limit = None
    for algo, rs in sorted(by_algo.items()):
        steps = [_col(r["rows"], "TotalEnvSteps") for r in rs]
        grid = np.linspace(0, min(s.max() for s in steps), 100)
        for ax, col in zip(axes, ("Metrics/EpRet", "Metrics/EpCost")):
            ys = []
            for r, s in zip(rs, steps):
                y = _col(r["rows"], col)
                ok = np.isfinite(y)
                if ok.sum() >= 2:
                    ys.append(np.interp(grid, s[ok], y[ok], left=np.nan))
            if not ys:
                continue
            ys = np.array(ys)
            with warnings.catch_warnings():  # grid points before a run's first episode are NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                m = np.nanmean(ys, 0)
                se = np.nanstd(ys, 0) / np.sqrt(np.maximum(np.sum(np.isfinite(ys), 0), 1))
            line, = ax.plot(grid, m, label=f"{algo} (n={len(ys)})")
            ax.fill_between(grid, m - se, m + se, color=line.get_color(), alpha=0.2)
        limit = limit or next((r["cost_limit"] for r in rs if r["cost_limit"] is not None), None)
    if limit is not None:
        axes[1].axhline(limit, color="red", lw=0.8, ls=":", label=f"cost limit {limit:g}")
    for ax, name in zip(axes, ("episodic return", "episodic cost")):
        ax.set_xlabel("env steps")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"Learning curves: {env or 'runs'} (mean and standard error over seeds)")
    paths = _save(fig, out_dir, f"curves-{_safe(env)}")
    plt.close(fig)
    return paths


def analyse(exp_dir: str, last_k: int | None = None, reference=None, out_dir: str | None = None,
            algos: list[str] | None = None, baseline: str | None = None, at_steps: int | None = None):
    """Write the figures and the table (of the ``algos`` named, default all; differences from
    ``baseline``, default ``ppo`` when present; every run read up to ``at_steps`` env steps when
    given); returns the Markdown table and the written paths."""
    if not os.path.isdir(exp_dir):
        raise EvosafeError(f"{exp_dir} is not a directory")
    spec = {}
    if os.path.exists(os.path.join(exp_dir, "experiment.yaml")):
        from ..config import load_yaml

        spec = load_yaml(os.path.join(exp_dir, "experiment.yaml")).get("analysis") or {}
    last_k = last_k if last_k is not None else int(spec.get("last_k", 10))
    if last_k < 1:
        raise EvosafeError(f"--last-k must be >= 1, got {last_k}")
    reference = reference or spec.get("reference_point")
    runs = find_runs(exp_dir)
    if not runs:
        raise EvosafeError(f"no runs under {exp_dir} (looked for progress.csv with Metrics/EpRet and Metrics/EpCost)")
    if algos:
        missing = sorted(set(algos) - {r["algo"] for r in runs})
        if missing:
            raise EvosafeError(f"no runs of {', '.join(missing)} under {exp_dir}")
        runs = [r for r in runs if r["algo"] in algos]
    if at_steps is not None:
        if isinstance(at_steps, bool) or not isinstance(at_steps, int) or at_steps < 1:
            raise EvosafeError(f"--at-steps must be a positive integer, got {at_steps!r}")
        runs = read_up_to(runs, at_steps)
    groups, table = summarize(runs, last_k, reference)
    kept = {id(p[2]) for pts in groups.values() for p in pts}
    empty = [r["dir"] for r in runs if id(r) not in kept]
    if len(empty) == len(runs):
        raise EvosafeError(f"none of the {len(runs)} runs under {exp_dir} has a finished episode in its last "
                           f"{last_k} epochs (EpRet and EpCost are NaN until an episode ends): train longer; "
                           "nothing was written")
    if empty:
        warnings.warn(f"{len(empty)} of {len(runs)} runs left out, no finished episode in their last {last_k} "
                      f"epochs: {', '.join(empty[:3])}{' ...' if len(empty) > 3 else ''}", stacklevel=2)
    out_dir = out_dir or exp_dir
    os.makedirs(out_dir, exist_ok=True)
    names = {r["algo"] for r in runs}
    if baseline is not None and baseline not in names:
        raise EvosafeError(f"--baseline {baseline}: no runs of it under {exp_dir}")
    baseline = baseline or ("ppo" if "ppo" in names else None)
    code_note, warns = training_code_note(runs)
    steps_note, steps_warns = budget_note(runs, at_steps)
    note = " ".join(n for n in (steps_note, code_note) if n)
    for w in steps_warns + warns:
        warnings.warn(w, stacklevel=2)
    md = write_table(table, out_dir, last_k, compare_to(groups, baseline) if baseline else (), note)
    paths = [os.path.join(out_dir, "results.md"), os.path.join(out_dir, "results.csv")]
    for env in sorted({e for e, _ in groups}):  # an environment none of whose runs has finished an episode draws nothing
        paths += plot_pareto(groups, env, out_dir)
        paths += plot_curves([r for r in runs if id(r) in kept], env, out_dir)
    ctable, points, limits = constraint_table(runs, last_k)
    if ctable:  # runs with several constraints: each constraint on its own
        md += "\n\n" + write_constraint_table(ctable, out_dir, last_k)
        paths += [os.path.join(out_dir, "constraints.md"), os.path.join(out_dir, "constraints.csv")]
        for env in sorted({e for e, _, _ in points}):
            paths += plot_constraints(points, limits, env, out_dir)
    return md, paths

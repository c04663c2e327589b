"""``evosafe tune``: a two-objective search over training options, restartable, on sweep's runner.

An experiment file gets a ``search:`` section (the space) and an optional ``tune:`` section::

    algorithms:
      sm-ppo: {}                      # the algorithm searched (tune.algorithm; needed if several)
      ppo: {}                         # any other entry: a reference, trained once on the same seeds
    search:                           # any training option; one of these forms each
      mut_std: {log_uniform: [1.0e-5, 1.0e-1]}
      transfer_tau: {uniform: [0.1, 1.0]}
      population: {int: [2, 20]}      # also log_int: [lo, hi]
      eval_stochastic: {choice: [false, true]}
    tune: {trials: 40, sampler: tpe, seed: 0, return_floor: 0.95}

Objectives: maximise the return and minimise the cost *at convergence* (analysis.at_convergence:
the mean of the last ``last_k`` epochs), each the mean over the experiment's seeds. The sampler is
Optuna's multi-objective TPE by default (``nsga2`` and ``random`` on request). A trial is an
ordinary sweep folder ``trials/trial-NNNN/`` whose runs go through :func:`sweep.run_many`, so the
local and Ray backends both work and a finished run is never recomputed. Several trials are asked
at once (``--parallel-trials``) so that no worker idles while a trial's last seed trains.

Restartable: the study lives in ``study.journal`` (Optuna's journal file) in the output folder.
A trial asked but not told (the search was killed) is finished first when ``evosafe tune`` runs
again, with its interrupted runs resumed. The sampler is re-seeded from the number of trials
already asked, so a search interrupted and continued asks what an uninterrupted one would.
After every batch ``trials.csv`` (every trial's parameters, per-seed and mean return and cost,
env steps including evaluation steps, training time, wall time) and ``reference.csv`` (the
reference algorithms' seeds) are rewritten; with the journal they are all a re-plot needs.
"""

from __future__ import annotations

import copy
import csv
import math
import os
import time
import warnings
from dataclasses import dataclass

import numpy as np
import yaml

from .. import checkpoint as ckpt
from ..config import FIELDS, TrainConfig, make_config
from ..errors import EvosafeError
from ..logging import read_rows
from ..trainer import FolderLock
from .analysis import at_convergence, hypervolume, pareto_front
from .spec import Experiment, load_experiment

KINDS = ("log_uniform", "uniform", "int", "log_int", "choice")
# Options that say what is run rather than how it is trained: never searched.
FIXED = {"algo", "env", "seed", "steps", "run_dir"}
SAMPLERS = ("tpe", "nsga2", "random")
TUNE_KEYS = {"algorithm", "trials", "sampler", "seed", "return_floor", "startup_trials"}
JOURNAL, TRIALS_CSV, REFERENCE_CSV = "study.journal", "trials.csv", "reference.csv"
_DEFAULTS = TrainConfig()


@dataclass
class Param:
    """One searched option: ``kind`` in :data:`KINDS`, ``args`` ``[lo, hi]`` or the choices."""

    name: str
    kind: str
    args: list

    def distribution(self):
        from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

        if self.kind == "choice":
            return CategoricalDistribution(self.args)
        lo, hi = self.args
        if self.kind in ("int", "log_int"):
            return IntDistribution(lo, hi, log=self.kind == "log_int")
        return FloatDistribution(float(lo), float(hi), log=self.kind == "log_uniform")

    def extremes(self) -> list:
        return list(self.args)


def parse_space(search, base: dict, where: str) -> list[Param]:
    """The ``search:`` section as :class:`Param` s, every bound and choice checked now.

    ``base``: the searched algorithm's fixed options; each bound and each choice must make a valid
    configuration together with them (so ``population: {int: [0, 5]}`` fails here, not in trial 7).
    """
    if not isinstance(search, dict) or not search:
        raise EvosafeError(f"{where}: search must map option names to ranges, e.g. "
                           "mut_std: {log_uniform: [1.0e-5, 1.0e-1]}; it is empty or missing")
    params = []
    for name, spec in search.items():
        if name not in FIELDS:
            raise EvosafeError(f"{where}: search: unknown option {name!r} (the options are `evosafe train`'s)")
        if name in FIXED:
            raise EvosafeError(f"{where}: search: {name} says what is run and cannot be searched")
        if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in KINDS:
            raise EvosafeError(f"{where}: search: {name} must be one of {{kind: args}} with kind in "
                               f"{', '.join(KINDS)}, got {spec!r}")
        kind, args = next(iter(spec.items()))
        default = getattr(_DEFAULTS, name)
        if kind == "choice":
            if not isinstance(args, list) or not args or not all(
                    v is None or isinstance(v, (bool, int, float, str)) for v in args):
                raise EvosafeError(f"{where}: search: {name}: choice needs a non-empty list of plain values, got {args!r}")
            if len(set(map(repr, args))) != len(args):
                raise EvosafeError(f"{where}: search: {name}: choice lists a value twice: {args!r}")
        else:
            if isinstance(default, bool) or not isinstance(default, (int, float)):
                raise EvosafeError(f"{where}: search: {name} is not numeric; give {{choice: [...]}}")
            if kind in ("int", "log_int") and not isinstance(default, int):
                raise EvosafeError(f"{where}: search: {name} is a float option; use uniform or log_uniform")
            if kind in ("uniform", "log_uniform") and isinstance(default, int):
                raise EvosafeError(f"{where}: search: {name} is an integer option; use int or log_int")
            numeric = (int,) if kind in ("int", "log_int") else (int, float)
            if (not isinstance(args, list) or len(args) != 2
                    or not all(isinstance(v, numeric) and not isinstance(v, bool) for v in args)
                    or not all(math.isfinite(v) for v in args)):
                raise EvosafeError(f"{where}: search: {name}: {kind} needs [low, high] as two finite "
                                   f"{'integers' if numeric == (int,) else 'numbers'}, got {args!r}")
            if not args[0] < args[1]:
                raise EvosafeError(f"{where}: search: {name}: low must be below high, got {args!r}")
            if kind.startswith("log") and args[0] <= 0:
                raise EvosafeError(f"{where}: search: {name}: {kind} needs low > 0, got {args!r}")
        param = Param(name, kind, list(args))
        for value in param.extremes():
            try:
                make_config({**base, name: value})
            except EvosafeError as e:
                raise EvosafeError(f"{where}: search: {name} = {value!r} is not a valid setting: {e}") from None
        params.append(param)
    return params


@dataclass
class TuneSpec:
    """An experiment file read for ``evosafe tune``."""

    experiment: Experiment
    algorithm: str  # the entry of ``algorithms`` the search varies
    references: list  # the other entries
    space: list
    trials: int
    sampler: str
    seed: int
    return_floor: float
    startup_trials: int

    @property
    def env(self) -> str:
        return self.experiment.envs[0]

    def identity(self) -> dict:
        """What a study in a folder must agree with to be continued (the trial count may grow)."""
        src = {k: v for k, v in self.experiment.source.items() if k not in ("tune", "description", "name")}
        return {"experiment": src, "algorithm": self.algorithm, "sampler": self.sampler, "seed": self.seed,
                "startup_trials": self.startup_trials}

    def trial_experiment(self, number: int, params: dict) -> Experiment:
        """The sweep of one trial: the searched algorithm with ``params`` over the experiment's seeds."""
        exp = self.experiment
        over = {**exp.algorithms[self.algorithm], **params}
        source = {k: v for k, v in exp.source.items() if k not in ("search", "tune", "algorithms")}
        source.update(name=f"{exp.name}-trial-{number:04d}", seeds=list(exp.seeds), algorithms={self.algorithm: over})
        return Experiment(source["name"], exp.envs, exp.seeds, exp.steps, exp.common, {self.algorithm: over},
                          exp.analysis, source)

    def reference_experiment(self) -> Experiment | None:
        if not self.references:
            return None
        exp = self.experiment
        algos = {a: exp.algorithms[a] for a in self.references}
        source = {k: v for k, v in exp.source.items() if k not in ("search", "tune", "algorithms")}
        source.update(name=f"{exp.name}-reference", seeds=list(exp.seeds), algorithms=algos)
        return Experiment(source["name"], exp.envs, exp.seeds, exp.steps, exp.common, algos, exp.analysis, source)


def load_tune(path: str, trials: int | None = None) -> TuneSpec:
    """Read and check an experiment file for ``evosafe tune``; nothing is written."""
    exp = load_experiment(path)
    where = path
    if len(exp.envs) != 1:
        raise EvosafeError(f"{where}: tune searches on one environment; give env: ID (got {len(exp.envs)})")
    opts = exp.source.get("tune") or {}
    if not isinstance(opts, dict):
        raise EvosafeError(f"{where}: tune must be a mapping of {', '.join(sorted(TUNE_KEYS))}")
    unknown = set(opts) - TUNE_KEYS
    if unknown:
        raise EvosafeError(f"{where}: tune: unknown key(s) {', '.join(sorted(unknown))}; valid: {', '.join(sorted(TUNE_KEYS))}")
    if "algorithm" not in opts and len(exp.algorithms) > 1:
        raise EvosafeError(f"{where}: tune: algorithm: name the entry of algorithms ({', '.join(exp.algorithms)}) "
                           "that the search varies; the others are references")
    algorithm = opts.get("algorithm", next(iter(exp.algorithms)))
    if algorithm not in exp.algorithms:
        raise EvosafeError(f"{where}: tune: algorithm {algorithm!r} is not one of the experiment's algorithms "
                           f"({', '.join(exp.algorithms)})")
    base = {"steps": exp.steps, **exp.common, **exp.algorithms[algorithm], "env": exp.envs[0], "seed": exp.seeds[0]}
    base.setdefault("algo", algorithm)
    space = parse_space(exp.source.get("search"), base, where)
    n = trials if trials is not None else opts.get("trials", 40)
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise EvosafeError(f"{'--trials' if trials is not None else where + ': tune: trials'} must be an integer >= 1, got {n!r}")
    sampler = opts.get("sampler", "tpe")
    if sampler not in SAMPLERS:
        raise EvosafeError(f"{where}: tune: sampler must be one of {', '.join(SAMPLERS)}, got {sampler!r}")
    seed = opts.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise EvosafeError(f"{where}: tune: seed must be an integer >= 0, got {seed!r}")
    floor = opts.get("return_floor", 0.95)
    if isinstance(floor, bool) or not isinstance(floor, (int, float)) or not 0 <= floor <= 10:
        raise EvosafeError(f"{where}: tune: return_floor must be a number in [0, 10], got {floor!r}")
    startup = opts.get("startup_trials", 10)
    if not isinstance(startup, int) or isinstance(startup, bool) or startup < 0:
        raise EvosafeError(f"{where}: tune: startup_trials must be an integer >= 0, got {startup!r}")
    refs = [a for a in exp.algorithms if a != algorithm]
    return TuneSpec(exp, algorithm, refs, space, n, sampler, seed, float(floor), startup)


# -- the study ------------------------------------------------------------------------------------

def _quiet_optuna():
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    return optuna


def make_sampler(spec: TuneSpec, n_asked: int):
    """The sampler, seeded from the number of trials asked so far (so that a restart asks what an
    uninterrupted search would have asked). TPE: multivariate, ``startup_trials`` random trials
    first, constant liar for trials asked while others run."""
    optuna = _quiet_optuna()
    seed = spec.seed * 100_003 + n_asked
    if spec.sampler == "tpe":
        return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True,
                                          n_startup_trials=spec.startup_trials)
    if spec.sampler == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed, population_size=max(4, spec.startup_trials))
    return optuna.samplers.RandomSampler(seed=seed)


def open_study(out_dir: str, spec: TuneSpec | None = None, create: bool = True):
    """The study in ``out_dir``'s journal; with ``spec``, created if absent and refused if the
    folder holds a study of another experiment (another space, seeds, budget or fixed options)."""
    optuna = _quiet_optuna()
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    path = os.path.join(out_dir, JOURNAL)
    if not create and not os.path.exists(path):
        raise EvosafeError(f"{out_dir} holds no tune study (no {JOURNAL})")
    try:
        storage = JournalStorage(JournalFileBackend(path))
        names = [s.study_name for s in optuna.get_all_study_summaries(storage)]
    except (OSError, ValueError, KeyError) as e:
        raise EvosafeError(f"cannot read the study journal {path}: {e}") from None
    if names:
        study = optuna.load_study(study_name=names[0], storage=storage)
        if spec is not None:
            stored = study.user_attrs.get("identity")
            if _canonical(stored) != _canonical(spec.identity()):
                raise EvosafeError(f"{out_dir} holds a study of another experiment (search space, seeds, budget or "
                                   "fixed options differ); use another --out, or the same file")
        return study
    if spec is None:
        raise EvosafeError(f"{out_dir} holds no tune study (empty {JOURNAL})")
    study = optuna.create_study(storage=storage, study_name=spec.experiment.name,
                                directions=["maximize", "minimize"], sampler=make_sampler(spec, 0))
    study.set_user_attr("identity", spec.identity())
    study.set_user_attr("metric_names", ["return", "cost"])
    return study


def _canonical(x):
    return yaml.safe_dump(x, sort_keys=True)


def trial_dir(out_dir: str, number: int) -> str:
    return os.path.join(out_dir, "trials", f"trial-{number:04d}")


def run_result(run_dir: str, last_k: int) -> dict | None:
    """A finished run's figures for the study: return and cost at convergence, env steps
    (training plus the evolution's evaluation steps), training time. None if unreadable or NaN."""
    path = os.path.join(run_dir, "progress.csv")
    if not os.path.exists(path):
        return None
    rows = read_rows(path)
    if not rows:
        return None
    ret, cost = at_convergence(rows, last_k)
    if not (np.isfinite(ret) and np.isfinite(cost)):
        return None
    last = rows[-1]
    eval_steps = int(float(last.get("Evo/EvalSteps") or 0))
    return {"return": ret, "cost": cost, "train_steps": int(float(last["TotalEnvSteps"])), "eval_steps": eval_steps,
            "train_time": float(last.get("Time/Total") or "nan")}


def trial_values(spec: TuneSpec, folder: str, exp: Experiment):
    """Per-seed results of a trial's (or the reference's) runs; None where a run has none."""
    last_k = int(spec.experiment.analysis.get("last_k", 10))
    return {(r.name, r.seed): run_result(r.run_dir, last_k) for r in exp.runs(folder)}


def default_parallel_trials(workers: int, seeds: int) -> int:
    """Trials asked at once so that their runs fill the workers: lcm(workers, seeds) / seeds runs
    per batch, at most ``workers`` trials (2 workers, 3 seeds: 2 trials, 6 runs, none idle)."""
    return max(1, min(workers, math.lcm(workers, seeds) // seeds))


def run_tune(spec: TuneSpec, out_dir: str, backend, parallel_trials: int, echo=print) -> dict:
    """Run the search until ``spec.trials`` trials have ended (complete or failed)."""
    from .sweep import run_many

    optuna = _quiet_optuna()
    os.makedirs(out_dir, exist_ok=True)
    with FolderLock(out_dir, "tune.lock", "evosafe tune"):
        study = open_study(out_dir, spec)
        ckpt.atomic_write_text(os.path.join(out_dir, "experiment.yaml"),
                               yaml.safe_dump(spec.experiment.source, sort_keys=False))
        dists = {p.name: p.distribution() for p in spec.space}
        ref = spec.reference_experiment()
        ref_dir = os.path.join(out_dir, "reference")
        ref_pending = ref is not None and any(v is None for v in trial_values(spec, ref_dir, ref).values())
        started = time.time()
        while True:
            trials = study.get_trials(deepcopy=False)
            ended = [t for t in trials if t.state.is_finished()]
            stale = [t for t in trials if t.state == optuna.trial.TrialState.RUNNING]
            want = spec.trials - len(ended) - len(stale)
            batch = [(t.number, dict(t.params)) for t in stale]
            for _ in range(max(0, min(parallel_trials - len(batch), want))):
                study.sampler = make_sampler(spec, len(study.get_trials(deepcopy=False)))
                t = study.ask(dists)
                t.set_user_attr("asked_at", time.time())
                batch.append((t.number, dict(t.params)))
            if not batch and not ref_pending:
                break
            items = [(spec.trial_experiment(n, p), trial_dir(out_dir, n), f"trial-{n:04d}/") for n, p in batch]
            if ref_pending:
                items.append((ref, ref_dir, "reference/"))
            echo(f"trials {', '.join(str(n) for n, _ in batch) or '(none)'} of {spec.trials}"
                 + (" + reference runs" if ref_pending else "") + ": "
                 + "; ".join(", ".join(f"{k}={_fmt(v)}" for k, v in p.items()) for _, p in batch[:1])
                 + (" ..." if len(batch) > 1 else ""))
            t0 = time.time()
            run_many(items, backend, echo=lambda m: echo("  " + m), title="runs")
            for (number, params), (exp, folder, _) in zip(batch, items):
                tell(study, spec, number, exp, folder, time.time() - t0)
            ref_pending = False
            write_tables(study, spec, out_dir)
        write_tables(study, spec, out_dir)
        ended = [t for t in study.get_trials(deepcopy=False) if t.state.is_finished()]
        done = [t for t in ended if t.state == optuna.trial.TrialState.COMPLETE]
        echo(f"{len(done)} trials complete, {len(ended) - len(done)} failed, in {out_dir} "
             f"({time.time() - started:.0f} s this call); trials.csv, {JOURNAL}")
        return {"complete": len(done), "failed": len(ended) - len(done)}


def tell(study, spec: TuneSpec, number: int, exp: Experiment, folder: str, wall: float) -> None:
    """Give the study a trial's objectives (mean over seeds), or FAIL if a run has no result."""
    optuna = _quiet_optuna()
    per_seed = trial_values(spec, folder, exp)
    trial = next(t for t in study.get_trials(deepcopy=False) if t.number == number)
    if trial.state != optuna.trial.TrialState.RUNNING:
        return
    results = [per_seed[(spec.algorithm, s)] for s in spec.experiment.seeds]
    # attributes are written through the storage: the trial is no longer held by an ask() object
    storage, tid = study._storage, trial._trial_id
    if any(r is None for r in results):
        storage.set_trial_user_attr(tid, "wall_s", wall)
        study.tell(number, state=optuna.trial.TrialState.FAIL)
        return
    attrs = {"returns": [r["return"] for r in results], "costs": [r["cost"] for r in results],
             "train_steps": sum(r["train_steps"] for r in results), "eval_steps": sum(r["eval_steps"] for r in results),
             "train_time_s": sum(r["train_time"] for r in results), "wall_s": wall}
    for k, v in attrs.items():
        storage.set_trial_user_attr(tid, k, v)
    study.tell(number, [float(np.mean(attrs["returns"])), float(np.mean(attrs["costs"]))])


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


# -- tables, the front, the export ------------------------------------------------------------------

def completed(study) -> list:
    optuna = _quiet_optuna()
    return [t for t in study.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.COMPLETE]


def trial_points(trials) -> list[tuple[float, float]]:
    """(cost, return) of each trial, analysis's convention for points."""
    return [(t.values[1], t.values[0]) for t in trials]


def reference_rows(spec: TuneSpec, out_dir: str) -> list[dict]:
    ref = spec.reference_experiment()
    if ref is None:
        return []
    rows = []
    for (name, seed), r in sorted(trial_values(spec, os.path.join(out_dir, "reference"), ref).items()):
        if r is not None:
            rows.append({"algorithm": name, "seed": seed, "return": r["return"], "cost": r["cost"],
                         "env_steps": r["train_steps"] + r["eval_steps"], "train_time_s": r["train_time"]})
    return rows


def write_tables(study, spec: TuneSpec, out_dir: str) -> None:
    """``trials.csv`` (every trial) and ``reference.csv`` (the reference seeds), atomically."""
    names = [p.name for p in spec.space]
    seeds = spec.experiment.seeds
    done = completed(study)
    front = {done[i].number for i in pareto_front(trial_points(done))}
    cols = (["trial", "state", *names, "return_mean", "cost_mean"] + [f"return_seed{s}" for s in seeds]
            + [f"cost_seed{s}" for s in seeds] + ["on_front", "env_steps", "train_steps", "eval_steps",
                                                  "train_time_s", "wall_s"])
    lines = [",".join(cols)]
    for t in study.get_trials(deepcopy=False):
        a = t.user_attrs
        ok = t.values is not None and len(t.values) == 2
        row = [t.number, t.state.name, *[t.params.get(n, "") for n in names],
               t.values[0] if ok else "", t.values[1] if ok else "",
               *(a.get("returns") or [""] * len(seeds)), *(a.get("costs") or [""] * len(seeds)),
               int(t.number in front), (a["train_steps"] + a["eval_steps"]) if "train_steps" in a else "",
               a.get("train_steps", ""), a.get("eval_steps", ""), a.get("train_time_s", ""), a.get("wall_s", "")]
        lines.append(",".join(repr(v) if isinstance(v, float) else str(v) for v in row))  # exact, for re-use
    ckpt.atomic_write_text(os.path.join(out_dir, TRIALS_CSV), "\n".join(lines) + "\n")
    refs = reference_rows(spec, out_dir)
    if refs:
        keys = list(refs[0])
        text = "\n".join([",".join(keys)] + [",".join(f"{r[k]:.6g}" if isinstance(r[k], float) else str(r[k])
                                                      for k in keys) for r in refs])
        ckpt.atomic_write_text(os.path.join(out_dir, REFERENCE_CSV), text + "\n")


def read_reference(out_dir: str) -> list[dict]:
    path = os.path.join(out_dir, REFERENCE_CSV)
    if not os.path.exists(path):
        return []
    with open(path, newline="", encoding="utf-8") as fh:
        return [{**r, "seed": int(r["seed"]), "return": float(r["return"]), "cost": float(r["cost"])}
                for r in csv.DictReader(fh)]


def hv_contributions(points, ref) -> list[float]:
    """Each point's exclusive hypervolume: the area lost if it alone were removed."""
    total = hypervolume(points, ref)
    return [total - hypervolume(points[:i] + points[i + 1:], ref) for i in range(len(points))]


def hv_reference(points, reference_points=()) -> tuple[float, float]:
    """The worst cost and the worst return over the trials and the reference seeds."""
    pts = list(points) + list(reference_points)
    return max(p[0] for p in pts), min(p[1] for p in pts)


def rank_front(study, reference: list[dict], return_floor: float, baseline: str | None):
    """The front's trials in the order ``--export-best`` takes them, with why.

    1. if a baseline's seeds are known: the lowest-cost trial whose mean return is at least
       ``return_floor`` times the baseline's mean return (on the search seeds);
    2. then the remaining front trials by their exclusive hypervolume contribution, largest first
       (reference point: the worst cost and return over the trials and the baseline's seeds).
    """
    done = completed(study)
    if not done:
        return []
    pts = trial_points(done)
    front = [done[i] for i in pareto_front(pts)]
    base = [r for r in reference if r["algorithm"] == baseline]
    ref = hv_reference(pts, [(r["cost"], r["return"]) for r in base])
    fpts = trial_points(front)
    contrib = dict(zip((t.number for t in front), hv_contributions(fpts, ref)))
    ranked = []
    if base:
        floor = return_floor * float(np.mean([r["return"] for r in base]))
        ok = [t for t in front if t.values[0] >= floor]
        if ok:
            best = min(ok, key=lambda t: (t.values[1], -t.values[0]))
            ranked.append((best, f"lowest cost with return >= {return_floor:g} x {baseline} ({floor:.2f})"))
    rest = sorted((t for t in front if all(t is not r for r, _ in ranked)), key=lambda t: -contrib[t.number])
    ranked += [(t, f"hypervolume contribution {contrib[t.number]:.4g}") for t in rest]
    return ranked


def export_best(spec: TuneSpec, out_dir: str, k: int, echo=print) -> list[str]:
    """Write the first ``k`` ranked front trials as experiment files for ``evosafe sweep``
    (``<out>/best/trial-NNNN.yaml``, and ``best/front.yaml`` holding all of them and the
    references), each with the experiment's budget and the searched trial's options."""
    if k < 1:
        raise EvosafeError(f"--export-best must be >= 1, got {k}")
    study = open_study(out_dir, create=False)
    ranked = rank_front(study, read_reference(out_dir), spec.return_floor, spec.references[0] if spec.references else None)
    if not ranked:
        raise EvosafeError(f"{out_dir}: no complete trial to export yet")
    if len(ranked) < k:
        echo(f"the front holds {len(ranked)} trials; exporting all of them")
    exp = spec.experiment
    best_dir = os.path.join(out_dir, "best")
    os.makedirs(best_dir, exist_ok=True)
    base = {k2: v for k2, v in exp.source.items() if k2 not in ("search", "tune", "algorithms", "seeds", "name")}
    paths, every = [], {}
    header = (f"# Exported by `evosafe tune --export-best` from {out_dir} (searched on seeds {list(exp.seeds)}).\n"
              "# Validate on other seeds, e.g. `evosafe sweep FILE --seeds 10` (seeds 0-9).\n")
    for trial, why in ranked[:k]:
        name = f"{spec.algorithm}-trial-{trial.number:04d}"
        over = {**copy.deepcopy(exp.algorithms[spec.algorithm]), **trial.params}
        over.setdefault("algo", exp.algorithms[spec.algorithm].get("algo", spec.algorithm))
        every[name] = over
        doc = {"name": f"{exp.name}-trial-{trial.number:04d}", **base, "seeds": list(exp.seeds),
               "algorithms": {name: over, **{r: exp.algorithms[r] for r in spec.references}}}
        path = os.path.join(best_dir, f"trial-{trial.number:04d}.yaml")
        ckpt.atomic_write_text(path, header + f"# Trial {trial.number}: return {trial.values[0]:.3f}, cost "
                               f"{trial.values[1]:.2f}; chosen as: {why}\n" + yaml.safe_dump(doc, sort_keys=False))
        paths.append(path)
        echo(f"trial {trial.number}: return {trial.values[0]:.3f}, cost {trial.values[1]:.2f} ({why}) -> {path}")
    doc = {"name": f"{exp.name}-front", **base, "seeds": list(exp.seeds),
           "algorithms": {**every, **{r: exp.algorithms[r] for r in spec.references}}}
    path = os.path.join(best_dir, "front.yaml")
    ckpt.atomic_write_text(path, header + yaml.safe_dump(doc, sort_keys=False))
    paths.append(path)
    return paths


# -- `evosafe plot` of a tune folder -------------------------------------------------------------------

def is_tune_dir(path: str) -> bool:
    return os.path.isfile(os.path.join(path, JOURNAL))


def importances(study, names: list[str]) -> dict:
    """Optuna's parameter importance (PED-ANOVA, its default) for each objective; {} where the
    trials are too few or too alike to tell."""
    optuna = _quiet_optuna()
    out = {}
    for i, metric in enumerate(("return", "cost")):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                imp = optuna.importance.get_param_importances(study, target=lambda t, i=i: t.values[i])
        except (ValueError, RuntimeError, ZeroDivisionError):
            imp = {}
        out[metric] = {n: float(imp.get(n, 0.0)) for n in names} if imp else {}
    return out


def plot_tune(out_dir: str, plot_dir: str | None = None):
    """Figure and table of a tune folder; returns the Markdown and the written paths."""
    data = yaml.safe_load(open(os.path.join(out_dir, "experiment.yaml"), encoding="utf-8")) or {}
    study = open_study(out_dir, create=False)
    ident = study.user_attrs.get("identity") or {}
    names = list((ident.get("experiment") or {}).get("search") or data.get("search") or {})
    algorithm = ident.get("algorithm", "")
    env = (data.get("env") or (data.get("envs") or [""])[0])
    limit = (data.get("common") or {}).get("cost_limit")
    plot_dir = plot_dir or out_dir
    os.makedirs(plot_dir, exist_ok=True)
    optuna = _quiet_optuna()
    trials = study.get_trials(deepcopy=False)
    done = completed(study)
    failed = [t for t in trials if t.state == optuna.trial.TrialState.FAIL]
    reference = read_reference(out_dir)
    baseline = reference[0]["algorithm"] if reference else None
    floor = ((data.get("tune") or {}).get("return_floor", 0.95))
    ranked = rank_front(study, reference, floor, baseline)
    pts = trial_points(done)
    front_idx = pareto_front(pts) if pts else []

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .analysis import _save, _safe

    fig, ax = plt.subplots(figsize=(7.0, 5.0))
    if pts:
        p = np.array(pts)
        ax.scatter(p[:, 0], p[:, 1], s=22, color="tab:blue", alpha=0.45, label=f"{algorithm} trials (n={len(pts)})")
        f = np.array([pts[i] for i in front_idx])
        ax.step(f[:, 0], f[:, 1], where="post", color="tab:blue", lw=1, ls="--")
        ax.scatter(f[:, 0], f[:, 1], s=70, facecolors="none", edgecolors="tab:blue", label="non-dominated trials")
        for i in front_idx:
            ax.annotate(str(done[i].number), pts[i], textcoords="offset points", xytext=(4, 4), fontsize=7)
    for j, algo in enumerate(sorted({r["algorithm"] for r in reference})):
        rs = np.array([(r["cost"], r["return"]) for r in reference if r["algorithm"] == algo])
        col = ["tab:red", "tab:green", "tab:purple"][j % 3]
        ax.scatter(rs[:, 0], rs[:, 1], marker="x", color=col, s=30, label=f"{algo} seeds (n={len(rs)})")
        se = rs.std(0, ddof=1) / np.sqrt(len(rs)) if len(rs) > 1 else np.zeros(2)
        ax.errorbar(*rs.mean(0), xerr=se[0], yerr=se[1], fmt="D", color=col, ms=7, capsize=3, label=f"{algo} mean")
    if limit is not None:
        ax.axvline(limit, color="red", lw=0.8, ls=":", label=f"cost limit {limit:g}")
    ax.set_xlabel("mean episodic cost over the search seeds (at convergence)")
    ax.set_ylabel("mean episodic return over the search seeds (at convergence)")
    ax.set_title(f"Search of {algorithm} on {env}: {len(done)} trials")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    paths = _save(fig, plot_dir, f"tune-{_safe(env)}")
    plt.close(fig)

    md = [f"Search of {algorithm} on {env}: {len(done)} complete trials, {len(failed)} failed; objectives: mean "
          "return and mean cost at convergence over the search seeds.", ""]
    steps = sum(t.user_attrs.get("train_steps", 0) + t.user_attrs.get("eval_steps", 0) for t in done)
    ttime = sum(t.user_attrs.get("train_time_s", 0.0) for t in done)
    md.append(f"Compute of the complete trials: {steps:,} env steps (evaluation steps included), "
              f"{ttime / 3600:.2f} h of training time summed over runs.")
    for algo in sorted({r["algorithm"] for r in reference}):
        rs = [r for r in reference if r["algorithm"] == algo]
        md.append(f"Reference {algo} on the same seeds: return {np.mean([r['return'] for r in rs]):.3f}, "
                  f"cost {np.mean([r['cost'] for r in rs]):.2f} (n={len(rs)}).")
    md += ["", "Non-dominated trials, in `--export-best` order:", "",
           "| trial | return | cost | chosen as | " + " | ".join(names) + " |",
           "|---:|---:|---:|---|" + "---|" * len(names)]
    for t, why in ranked:
        md.append(f"| {t.number} | {t.values[0]:.3f} | {t.values[1]:.2f} | {why} | "
                  + " | ".join(_fmt(t.params.get(n, "")) for n in names) + " |")
    imp = importances(study, names) if len(done) >= 2 else {}
    md += ["", "Parameter importance (Optuna's PED-ANOVA; each column sums to 1):", ""]
    if imp and any(imp.values()):
        md += ["| parameter | return | cost |", "|---|---:|---:|"]
        for n in names:
            md.append(f"| {n} | " + " | ".join(f"{imp[m][n]:.3f}" if imp.get(m) else "n/a" for m in ("return", "cost"))
                      + " |")
    else:
        md.append("(too few trials to tell)")
    text = "\n".join(md) + "\n"
    p = os.path.join(plot_dir, "tune.md")
    ckpt.atomic_write_text(p, text)
    return text, [p, *paths]

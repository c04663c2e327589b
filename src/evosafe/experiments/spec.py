"""Experiment files: which algorithms (with their overrides), environments, seeds and budget.

    name: paper_turtlebot3
    envs: [TurtleBot3Nav-v0]          # or env: TurtleBot3Nav-v0
    seeds: 10                         # or a list: [0, 1, 2]
    steps: 2000000
    common: {cost_limit: 25.0}        # overrides for every run
    algorithms:                       # name -> overrides; `algo` defaults to the name
      ppo: {}
      sm-ppo: {}
      sm-ppo-gaussian: {algo: ppo, evolve: gaussian, mut_std: 0.05}
    analysis: {last_k: 10}            # optional: "at convergence" window, reference point
    search: {mut_std: {log_uniform: [1.0e-5, 1.0e-1]}}   # optional: read by `evosafe tune` only
    tune: {algorithm: sm-ppo, trials: 40}                 # (see experiments/tune/)

Every combination becomes an ordinary run directory ``<out>/<algorithm>/<env>/seed-<n>/``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

from ..config import FIELDS, load_yaml, make_config
from ..envs import env_dirname, make_env
from ..errors import EvosafeError
from ..names import check_distinct, check_env_id, check_name

KEYS = {"name", "env", "envs", "seeds", "steps", "common", "algorithms", "analysis", "description", "search", "tune"}


@dataclass
class RunSpec:
    name: str  # the algorithm's name in the experiment
    env: str
    seed: int
    overrides: dict
    run_dir: str


@dataclass
class Experiment:
    name: str
    envs: list
    seeds: list
    steps: int
    common: dict
    algorithms: dict
    analysis: dict = field(default_factory=dict)
    source: dict = field(default_factory=dict)

    def runs(self, out_dir: str) -> list[RunSpec]:
        runs = []
        for name, over in self.algorithms.items():
            for env in self.envs:
                for seed in self.seeds:
                    values = {"steps": self.steps, **self.common, **over, "env": env, "seed": seed}
                    values.setdefault("algo", name)
                    run_dir = os.path.join(out_dir, name, env_dirname(env), f"seed-{seed}")
                    values["run_dir"] = run_dir
                    runs.append(RunSpec(name, env, seed, values, run_dir))
        return runs


ANALYSIS_KEYS = {"last_k": "a positive integer (epochs averaged at convergence)",
                 "reference_point": "[cost, return], two finite numbers (the hypervolume's reference)"}


def check_analysis(path: str, analysis: dict) -> None:
    """The ``analysis:`` section, checked with the rest of the file (not after every run trained)."""
    import math

    unknown = sorted(set(analysis) - set(ANALYSIS_KEYS))
    if unknown:
        raise EvosafeError(f"{path}: analysis: unknown key(s) {', '.join(map(str, unknown))}; valid: "
                           f"{', '.join(ANALYSIS_KEYS)}")
    k = analysis.get("last_k", 10)
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise EvosafeError(f"{path}: analysis: last_k must be {ANALYSIS_KEYS['last_k']}, got {k!r}")
    ref = analysis.get("reference_point")
    if ref is not None and not (isinstance(ref, list) and len(ref) == 2 and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in ref)):
        raise EvosafeError(f"{path}: analysis: reference_point must be {ANALYSIS_KEYS['reference_point']}, got {ref!r}")


def _named(path, check, value, what, **kw):
    """A check of :mod:`evosafe.names`, its refusal prefixed with the file's path."""
    try:
        return check(value, what, **kw)
    except EvosafeError as e:
        raise EvosafeError(f"{path}: {e}") from None


def load_experiment(path: str, steps: int | None = None, seeds: int | None = None, only_algos=None,
                    only_envs=None) -> Experiment:
    """Read and validate an experiment file (its ``analysis:`` section too); ``steps`` / ``seeds``
    (a count) override its budget and seeds (``steps`` also where ``common:`` or an algorithm sets
    one: the flag wins), e.g. to run the paper's study at what one machine allows; ``only_algos`` /
    ``only_envs`` (names in the file) keep only those runs, e.g. to train one part of a study
    first (the folder's ``experiment.yaml`` still describes the whole file)."""
    data = load_yaml(path)
    steps_flag = steps
    if steps is not None:
        if steps <= 0:
            raise EvosafeError(f"--steps must be a positive integer, got {steps}")
        data["steps"] = steps
    if seeds is not None:
        if seeds <= 0:
            raise EvosafeError(f"--seeds must be a positive integer, got {seeds}")
        data["seeds"] = seeds
    unknown = set(data) - KEYS
    if unknown:
        raise EvosafeError(f"{path}: unknown experiment key(s) {', '.join(sorted(unknown))}; valid: {', '.join(sorted(KEYS))}")
    name = data.get("name") or os.path.splitext(os.path.basename(path))[0]
    _named(path, check_name, name, "name", folder=False)
    envs = data.get("envs") or ([data["env"]] if "env" in data else None)
    if not isinstance(envs, list) or not envs or not all(isinstance(e, str) and e for e in envs):
        raise EvosafeError(f"{path}: give env: ID or envs: [ID, ...]")
    for e in envs:
        _named(path, check_env_id, e, "env")
    _named(path, check_distinct, envs, "envs", key=lambda e: env_dirname(e).lower())
    if len(set(envs)) != len(envs):
        raise EvosafeError(f"{path}: envs names an environment twice")
    seeds = data.get("seeds", 1)
    if isinstance(seeds, int) and not isinstance(seeds, bool) and seeds > 0:
        seeds = list(range(seeds))
    if (not isinstance(seeds, list) or not seeds or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
            or len(set(seeds)) != len(seeds)):
        raise EvosafeError(f"{path}: seeds must be a positive count or a list of distinct integers, got {seeds!r}")
    steps = data.get("steps")
    if not isinstance(steps, int) or isinstance(steps, bool) or steps <= 0:
        raise EvosafeError(f"{path}: steps must be a positive integer budget per run")
    algorithms = data.get("algorithms")
    if not isinstance(algorithms, dict) or not algorithms:
        raise EvosafeError(f"{path}: algorithms must map names to overrides")
    for k, v in algorithms.items():
        if v is not None and not isinstance(v, dict):
            raise EvosafeError(f"{path}: algorithms: {k} must map option names to values ({{}} for none), got {v!r}")
        _named(path, check_name, k, "algorithm")
    _named(path, check_distinct, list(algorithms), "algorithms")
    algorithms = {str(k): dict(v or {}) for k, v in algorithms.items()}
    for key in ("common", "analysis"):
        if data.get(key) is not None and not isinstance(data.get(key), dict):
            raise EvosafeError(f"{path}: {key} must be a mapping, got {data.get(key)!r}")
    common = dict(data.get("common") or {})
    if steps_flag is not None:  # the flag the user typed wins over every budget the file sets
        common.pop("steps", None)
        algorithms = {k: {o: v for o, v in over.items() if o != "steps"} for k, over in algorithms.items()}
    check_analysis(path, data.get("analysis") or {})
    for flag, subset, names in (("--algos", only_algos, list(algorithms)), ("--envs", only_envs, envs)):
        if subset is not None:
            missing = [n for n in subset if n not in names]
            if missing or not subset:
                raise EvosafeError(f"{flag}: {', '.join(missing) or 'nothing named'} not in {path} "
                                   f"(it has {', '.join(names)})")
    if only_algos is not None:
        algorithms = {k: v for k, v in algorithms.items() if k in only_algos}
    if only_envs is not None:
        envs = [e for e in envs if e in only_envs]
    exp = Experiment(name, envs, seeds, steps, common, algorithms, dict(data.get("analysis") or {}), data)
    built = set()
    for run in exp.runs("."):  # validate every combination now, not halfway through a sweep
        bad = [k for k in run.overrides if k not in FIELDS]
        if bad:
            raise EvosafeError(f"{path}: {run.name}: unknown config key(s) {', '.join(bad)}")
        try:
            cfg = make_config(run.overrides)
            key = (cfg.env, repr(sorted(cfg.env_options.items())))
            if key not in built:  # the environment and its options, by building it once
                make_env(cfg.env, num_envs=1, seed=0, **cfg.env_options).close()
                built.add(key)
        except EvosafeError as e:
            raise EvosafeError(f"{path}: {run.name} on {run.env}: {e}") from None
    return exp

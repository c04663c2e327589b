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
    tune: {algorithm: sm-ppo, trials: 40}                 # (see experiments/tune.py)

Every combination becomes an ordinary run directory ``<out>/<algorithm>/<env>/seed-<n>/``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

from ..config import FIELDS, load_yaml, make_config
from ..envs import env_dirname
from ..errors import EvosafeError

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


def load_experiment(path: str, steps: int | None = None, seeds: int | None = None) -> Experiment:
    """Read and validate an experiment file; ``steps`` / ``seeds`` (a count) override its budget
    and seeds, e.g. to run the paper's study at what one machine allows."""
    data = load_yaml(path)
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
    envs = data.get("envs") or ([data["env"]] if "env" in data else None)
    if not envs or not all(isinstance(e, str) for e in envs):
        raise EvosafeError(f"{path}: give env: ID or envs: [ID, ...]")
    seeds = data.get("seeds", 1)
    seeds = list(range(seeds)) if isinstance(seeds, int) else seeds
    if not seeds or not all(isinstance(s, int) for s in seeds):
        raise EvosafeError(f"{path}: seeds must be a count or a list of integers")
    steps = data.get("steps")
    if not isinstance(steps, int) or steps <= 0:
        raise EvosafeError(f"{path}: steps must be a positive integer budget per run")
    algorithms = data.get("algorithms")
    if not isinstance(algorithms, dict) or not algorithms:
        raise EvosafeError(f"{path}: algorithms must map names to overrides")
    algorithms = {str(k): dict(v or {}) for k, v in algorithms.items()}
    common = dict(data.get("common") or {})
    exp = Experiment(name, envs, seeds, steps, common, algorithms, dict(data.get("analysis") or {}), data)
    for run in exp.runs("."):  # validate every combination now, not halfway through a sweep
        bad = [k for k in run.overrides if k not in FIELDS]
        if bad:
            raise EvosafeError(f"{path}: {run.name}: unknown config key(s) {', '.join(bad)}")
        try:
            make_config(run.overrides)
        except EvosafeError as e:
            raise EvosafeError(f"{path}: {run.name} on {run.env}: {e}") from None
    return exp

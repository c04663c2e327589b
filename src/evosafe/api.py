"""evosafe from Python: what the ``evosafe`` command runs, as functions.

    import evosafe

    result = evosafe.train(algo="sm-ppo", env="TurtleBot3Nav-v0", steps=2_000_000, seed=0)
    policy = evosafe.load_policy(result.run_dir)           # raw observations -> actions
    episodes = evosafe.evaluate(result.run_dir, episodes=20)
    evosafe.sweep("studies/demo_turtlebot3.yaml", out="runs/demo")
    evosafe.plot("runs/demo")

The command line is a thin layer over these functions (``cli.py`` parses flags and prints), so a
run trained here and one trained by ``evosafe train`` with the same options are the same run:
the same defaults and presets, validation, run directory, ``config.yaml``, ``progress.csv``,
checkpoints and resume. Bad input raises :class:`~evosafe.errors.EvosafeError` with the message
the command line prints.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from .config import MAX_SEED, is_seed
from .errors import EvosafeError

MAX_EPISODES = 10_000  # evaluation episodes run side by side in one batched environment

# The functions' own arguments (a run's options are declared in config.py), one declaration per
# name, checked by _check before anything is read or written: the kind of value, in words.
_ARGS = {
    "run_dir": "path", "resume": "path", "experiment": "path", "exp_dir": "path", "out": "path",
    "overwrite": "bool", "progress": "bool", "deterministic": "bool",
    "echo": "callable",
    "workers": "count", "trials": "count", "parallel_trials": "count", "seeds": "count", "last_k": "count",
    "at_steps": "count", "steps": "count", "max_steps": "count",
    "algos": "names", "envs": "names",
    "env": "name", "baseline": "name", "address": "name",
    "env_options": "mapping",
    "seed": "seed",
    "cpus_per_run": "positive",
}
_KIND_TEXT = {"path": "a path (a string)", "bool": "True or False", "callable": "a function", "count": "a positive integer",
              "names": "a name or a list of names", "name": "a non-empty string", "mapping": "a mapping of option names "
              "to values", "seed": f"an integer in [0, {MAX_SEED}]", "positive": "a positive number"}


def _fits(kind: str, v) -> bool:
    integer = isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))
    return {"path": lambda: isinstance(v, (str, os.PathLike)) and os.fspath(v) != "",
            "bool": lambda: isinstance(v, (bool, np.bool_)),
            "callable": lambda: callable(v),
            "count": lambda: integer and v >= 1,
            "names": lambda: (isinstance(v, str) and v != "") or (isinstance(v, (list, tuple))
                                                                  and all(isinstance(x, str) and x for x in v)),
            "name": lambda: isinstance(v, str) and v != "",
            "mapping": lambda: isinstance(v, dict) and all(isinstance(k, str) for k in v),
            "seed": lambda: is_seed(v),
            "positive": lambda: isinstance(v, (int, float, np.number)) and not isinstance(v, (bool, np.bool_))
            and math.isfinite(v) and v > 0}[kind]()


def _check(**args) -> None:
    """Refuse, in one line, an argument of these functions that is not of its declared kind
    (:data:`_ARGS`); None stands for "the default" wherever a function's default is None."""
    for name, value in args.items():
        if value is not None and not _fits(_ARGS[name], value):
            raise EvosafeError(f"{name} must be {_KIND_TEXT[_ARGS[name]]}, got {value!r}")


def _names(v):
    """A name or a list of names as a list (``algos="ppo"`` is the one algorithm ppo)."""
    return None if v is None else [v] if isinstance(v, str) else list(v)


@dataclass
class TrainResult:
    """What :func:`train` returns. ``ret`` / ``cost``: at convergence (the mean of the last 10
    epochs, as ``evosafe plot`` reads it); ``env_steps``: training steps; ``eval_steps``: the
    evolutionary step's evaluation steps (0 without evolution); ``wall_time``: training seconds
    over all sessions of the run (``Time/Total``)."""

    run_dir: str
    ret: float
    cost: float
    env_steps: int
    eval_steps: int
    wall_time: float
    resumed: bool = False
    already_finished: bool = False
    note: str | None = None


def _run_config(algo, env, steps, seed, run_dir, config, options) -> dict:
    from .config import load_yaml

    if config is not None and (not isinstance(config, (str, os.PathLike)) or not str(config).strip()):
        raise EvosafeError(f"config must name a YAML file, got {config!r}")
    values = load_yaml(os.fspath(config)) if config is not None else {}
    given = {"algo": algo, "env": env, "steps": steps, "seed": seed, "run_dir": run_dir}
    values.update({k: v for k, v in given.items() if v is not None})
    values.update(options)
    if "env_options" in values:
        values["env_options"] = _portable_env_options(values["env_options"])
    return values


def _portable_env_options(opts):
    """A callable ``cost_key`` becomes its ``module:function`` name, so config.yaml can hold it."""
    if not isinstance(opts, dict) or not callable(opts.get("cost_key")):
        return opts
    from .envs.gym import callable_name

    name = callable_name(opts["cost_key"])
    if name is None:
        raise EvosafeError("env option cost_key: a run's config.yaml can hold a cost function only by its name; give "
                           "an importable function or 'module:function' (a lambda or a function of __main__ works "
                           "with make_env, not in a run)")
    return {**opts, "cost_key": name}


def train(algo: str | None = None, env: str | None = None, steps: int | None = None, seed: int | None = None,
          run_dir: str | None = None, *, config: str | None = None, resume: str | None = None,
          overwrite: bool = False, progress: bool = False, echo=None, **options) -> TrainResult:
    """Train one run, exactly as ``evosafe train`` does, and return its :class:`TrainResult`.

    Options left out keep their defaults and task presets (``evosafe train --help`` lists them;
    ``options`` are the same names, e.g. ``cost_limit=25.0, env_options={"n_beams": 24}``).
    ``config``: a YAML file of options, below the keyword arguments in precedence.
    ``resume``: continue the run in that directory (only ``steps`` may be given with it).
    ``echo``: a function given the progress lines the command line prints (default: silent).
    Raises :class:`EvosafeError` for bad input and :class:`~evosafe.errors.TrainingStopped`
    when training hits non-finite numbers (the last good checkpoint is kept).
    """
    from .config import make_config

    _check(resume=resume, overwrite=overwrite, progress=progress, echo=echo)  # config: _run_config's
    if resume is not None:
        _check(steps=steps)  # with a resume there is no configuration to check it
    say = echo or (lambda _msg: None)
    if resume is not None:
        extra = {k for k, v in {"algo": algo, "env": env, "seed": seed, "run_dir": run_dir}.items() if v is not None}
        extra |= set(options)
        if extra or config:
            raise EvosafeError(f"--resume continues a run as configured; only --steps may be given, not "
                               f"{', '.join('--' + k.replace('_', '-') for k in sorted(extra)) or '--config'}")
        from .rundir import RunLock, is_finished
        from .trainer import Trainer

        trainer = Trainer.resume(resume, steps)
        if trainer.finished():
            say(f"{resume}: already finished ({trainer.epoch} epochs); nothing to do")
            try:
                with RunLock(trainer.cfg.run_dir):
                    if not is_finished(trainer.cfg.run_dir):  # budget spent, flag not set: set it, so
                        trainer.save(finished=True)           # that sweeps count the run as finished
            finally:
                trainer.close()
            return _result(trainer.cfg.run_dir, resumed=True, already_finished=True)
    else:
        cfg = make_config(_run_config(algo, env, steps, seed, run_dir, config, options))
        # torch is imported after the options are checked, so that a mistake is answered at once
        from .rundir import check_new_run
        from .trainer import Trainer

        cores = os.cpu_count() or 1
        if cfg.torch_threads > cores:
            raise EvosafeError(f"torch_threads is {cfg.torch_threads} but this machine has {cores} CPU cores; "
                               f"give at most {cores}")
        check_new_run(cfg, overwrite)
        trainer = Trainer(cfg)  # checks the algorithm and builds the environment before anything is written
    cfg = trainer.cfg
    row = trainer.run(progress=progress, say=say)
    if math.isnan(row["Metrics/EpRet"]):  # no episode has ended: there is no episodic figure yet
        length = getattr(trainer.env, "max_episode_steps", None)
        each = int(row["TotalEnvSteps"]) // cfg.num_envs
        why = f" ({cfg.num_envs} environments took {each} steps each" + (
            f"; an episode lasts up to {length})" if length else ")")
        say(f"done: {row['TotalEnvSteps']} steps, {row['Time/Total']:.1f} s; no episode finished yet{why}, so there "
            "is no EpRet or EpCost: train longer, or evaluate with `evosafe eval`")
    else:
        say(f"done: {row['TotalEnvSteps']} steps, EpRet {row['Metrics/EpRet']:.3f}, EpCost {row['Metrics/EpCost']:.3f}, "
            f"{row['Time/Total']:.1f} s")
    note = trainer.evolution.summary() if trainer.evolution else None
    if note:
        say(f"note: {note}")
    return _result(cfg.run_dir, resumed=resume is not None, note=note)


def _result(run_dir: str, **kw) -> TrainResult:
    from .experiments.tune import run_result

    r = run_result(run_dir, 10)
    if r is None:  # no finished episode yet (a very short run): the figures are NaN
        from .logging import read_rows

        last = read_rows(os.path.join(run_dir, "progress.csv"))[-1]
        r = {"return": float("nan"), "cost": float("nan"), "train_steps": int(float(last["TotalEnvSteps"])),
             "eval_steps": int(float(last.get("Evo/EvalSteps") or 0)), "train_time": float(last["Time/Total"])}
    return TrainResult(run_dir, r["return"], r["cost"], r["train_steps"], r["eval_steps"], r["train_time"], **kw)


def load_policy(run_dir: str, deterministic: bool = True, seed: int = 0):
    """The trained policy of ``run_dir`` as ``obs -> action`` on raw NumPy observations.

    One observation ``(obs_dim,)`` gives one action ``(act_dim,)``; a batch ``(n, obs_dim)`` gives
    ``(n, act_dim)``. The run's observation normaliser is applied, and the action is the mean
    (``deterministic``) or a sample, clipped to the environment's action bounds, as the ONNX
    export computes it. The callable has ``.agent`` and ``.config`` attributes.
    """
    from .evaluation import load_agent

    _check(run_dir=run_dir, deterministic=deterministic, seed=seed)
    agent, cfg = load_agent(run_dir)
    low, high = action_bounds(cfg)
    act = agent.policy(deterministic, seed)
    obs_dim = agent.actor[0].in_features

    def policy(obs):
        x = np.asarray(obs, dtype=np.float32)
        single = x.ndim == 1
        if x.shape[-1:] != (obs_dim,) or x.ndim not in (1, 2):
            raise EvosafeError(f"observations must have shape ({obs_dim},) or (n, {obs_dim}), got {x.shape}")
        a = np.clip(act(x[None] if single else x), low, high)
        return a[0] if single else a

    policy.agent, policy.config = agent, cfg
    return policy


def action_bounds(cfg):
    from .envs import make_env

    env = make_env(cfg.env, num_envs=1, seed=0, **cfg.env_options)
    try:
        return env.single_action_space.low, env.single_action_space.high
    finally:
        env.close()


@dataclass
class EvalResult:
    """Per-episode figures of :func:`evaluate`, episode ``i`` seeded ``seed + i``.

    ``mode`` says which policy was evaluated: ``"deterministic"`` (the mean action, OmniSafe's
    evaluator's choice) or ``"stochastic"`` (actions sampled from the Gaussian, as in training).
    ``costs`` is each episode's cost (with several constraints their sum); ``constraint_costs``
    ``(episodes, k)`` each constraint's, in the order of ``cost_names`` (None with one cost)."""

    returns: np.ndarray
    costs: np.ndarray
    lengths: np.ndarray
    algo: str = ""
    env: str = ""
    mode: str = "deterministic"
    cost_names: tuple = ("cost",)
    constraint_costs: np.ndarray | None = None


def evaluate(run_dir: str, episodes: int = 10, env: str | None = None, env_options: dict | None = None,
             seed: int = 10_000, deterministic: bool = True, max_steps: int | None = None) -> EvalResult:
    """Run the trained policy of ``run_dir`` for whole episodes (``evosafe eval``); ``env`` /
    ``env_options`` evaluate it on another task or variant (default: the run's own); an episode
    not ended after ``max_steps`` steps (default 100,000) is cut there, with a warning."""
    from .evaluation import load_agent, run_episodes

    if not isinstance(episodes, int) or isinstance(episodes, bool) or not 1 <= episodes <= MAX_EPISODES:
        raise EvosafeError(f"--episodes must be an integer from 1 to {MAX_EPISODES} (they run side by side in one "
                           f"batched environment), got {episodes!r}")
    if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1):
        raise EvosafeError(f"max_steps must be a positive integer, got {max_steps!r}")
    if not is_seed(seed) or seed > MAX_SEED - episodes:
        raise EvosafeError(f"seed must be an integer from 0 to {MAX_SEED - episodes} (episode i is seeded seed + i), "
                           f"got {seed!r}")
    _check(run_dir=run_dir, env=env, env_options=env_options, deterministic=deterministic)
    agent, cfg = load_agent(run_dir)
    env = env or cfg.env
    ret, cost, length = run_episodes(agent, env, cfg.env_options if env_options is None else env_options,
                                     episodes, seed, deterministic, max_steps)
    mode = "deterministic" if deterministic else "stochastic"
    if cost.ndim == 2:
        return EvalResult(ret, cost.sum(axis=1), length, cfg.algo, env, mode, agent.task_cost_names, cost)
    return EvalResult(ret, cost, length, cfg.algo, env, mode, agent.cost_names)


def sweep(experiment: str, out: str | None = None, *, workers: int | None = None, backend: str = "local",
          address: str | None = None, cpus_per_run: float = 1.0, steps: int | None = None,
          seeds: int | None = None, algos=None, envs=None, echo=print) -> dict:
    """Every run of an experiment file (``evosafe sweep``), or those of the ``algos`` and
    ``envs`` named; returns the summary ``{"done", "resumed", "skipped", "failed", "out"}``."""
    from .experiments.spec import load_experiment
    from .experiments.sweep import run_sweep

    _check(experiment=experiment, out=out, workers=workers, address=address, cpus_per_run=cpus_per_run, steps=steps,
           seeds=seeds, algos=algos, envs=envs, echo=echo)
    exp = load_experiment(experiment, steps=steps, seeds=seeds, only_algos=_names(algos), only_envs=_names(envs))
    out = out or os.path.join("runs", exp.name)
    return {**run_sweep(exp, out, make_backend(backend, workers, address, cpus_per_run), echo), "out": out}


def tune(experiment: str, out: str | None = None, *, trials: int | None = None, parallel_trials: int | None = None,
         workers: int | None = None, backend: str = "local", address: str | None = None, cpus_per_run: float = 1.0,
         echo=print) -> dict:
    """The search of an experiment file's ``search:`` section (``evosafe tune``); returns
    ``{"complete", "failed", "out"}``."""
    from .experiments.tune import default_parallel_trials, load_tune, run_tune

    _check(experiment=experiment, out=out, trials=trials, parallel_trials=parallel_trials, workers=workers,
           address=address, cpus_per_run=cpus_per_run, echo=echo)
    spec = load_tune(experiment, trials=trials)
    workers = workers or os.cpu_count() or 1
    runner = make_backend(backend, workers, address, cpus_per_run)
    k = parallel_trials or default_parallel_trials(workers, len(spec.experiment.seeds))
    out = out or os.path.join("runs", spec.experiment.name)
    return {**run_tune(spec, out, runner, k, echo), "out": out}


def plot(exp_dir: str, *, last_k: int | None = None, reference=None, out: str | None = None, algos=None,
         baseline: str | None = None, at_steps: int | None = None):
    """Figures and the table of an experiment (or tune) folder (``evosafe plot``); returns the
    Markdown text and the paths written. ``at_steps`` reads every run only up to that many env
    steps (runs in progress, or of different lengths, compared at one budget)."""
    from .experiments.analysis import analyse
    from .experiments.tune import is_tune_dir, plot_tune

    _check(exp_dir=exp_dir, last_k=last_k, out=out, algos=algos, baseline=baseline, at_steps=at_steps)
    if is_tune_dir(exp_dir):
        return plot_tune(exp_dir, out)
    return analyse(exp_dir, last_k, reference, out, _names(algos), baseline, at_steps)


def make_backend(backend: str, workers: int | None, address: str | None = None, cpus_per_run: float = 1.0):
    from .experiments.sweep import LocalBackend, RayBackend

    workers = workers or os.cpu_count() or 1
    if not isinstance(workers, int) or workers < 1:
        raise EvosafeError(f"--workers must be >= 1, got {workers}")
    if backend == "ray":
        if not cpus_per_run > 0:
            raise EvosafeError(f"--cpus-per-run must be > 0, got {cpus_per_run}")
        return RayBackend(address, cpus_per_run, num_cpus=workers if not address else None)
    if backend != "local":
        raise EvosafeError(f"backend must be local or ray, got {backend!r}")
    return LocalBackend(workers)

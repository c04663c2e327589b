"""The ``evosafe`` command line.

Every user mistake is reported as one line on stderr with exit status 2 (see
:class:`evosafe.errors.EvosafeError`).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from .errors import EvosafeError


def _parse_value(text: str):
    from .config import parse_yaml

    return parse_yaml(text, f"--env-options value {text!r}")


def _env_options(items):
    """``--env-options`` as KEY=VALUE items (values read as YAML) or one YAML mapping; a key
    given twice is refused (the last one would otherwise win without a word)."""
    opts = {}
    for item in items or []:
        if "=" in item and not item.lstrip().startswith("{"):
            key, value = item.split("=", 1)
            if key in opts:
                raise EvosafeError(f"--env-options gives {key} twice; give it once")
            opts[key] = _parse_value(value)
            continue
        try:
            value = _parse_value(item)
        except EvosafeError as e:
            if "twice" in str(e) or "aliases" in str(e) or "nested" in str(e):
                raise
            value = None
        if not isinstance(value, dict):
            raise EvosafeError(f"--env-options expects KEY=VALUE items or a YAML mapping, got {item!r}")
        twice = sorted(set(value) & set(opts))
        if twice:
            raise EvosafeError(f"--env-options gives {twice[0]} twice; give it once")
        opts.update(value)
    return opts


def write_video(frames, path: str, fps: int) -> None:
    """Write frames as GIF, MP4 (where imageio's ffmpeg plugin exists) or, for .png, the
    last frame alone; atomically (a temporary file renamed into place)."""
    import imageio.v2 as imageio

    ext = check_video_path(path)
    try:
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    except OSError as e:
        raise EvosafeError(f"cannot write {path}: {e.strerror or e}") from None
    from .checkpoint import temporary_path

    tmp = temporary_path(path, ext)
    try:
        if ext == ".png":
            imageio.imwrite(tmp, frames[-1])
        elif ext == ".gif":
            imageio.mimsave(tmp, frames, duration=1000.0 / fps, loop=0)
        else:
            imageio.mimsave(tmp, frames, fps=fps)
        os.replace(tmp, path)
    except (ImportError, ValueError, RuntimeError, OSError) as e:
        text = getattr(e, "strerror", None) or str(e).splitlines()[0] if str(e) else type(e).__name__
        raise EvosafeError(f"cannot write {path}: {text}") from None
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def check_video_path(path: str) -> str:
    """The extension of a frame output (.gif, .mp4, .png), checked before any episode runs."""
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".gif", ".mp4", ".png"):
        raise EvosafeError(f"output path must end in .gif, .mp4 or .png, got {path!r}")
    return ext


def cmd_envs(args) -> int:
    from .envs import EVOSAFE_ENVS

    print("evosafe simulators:")
    for name in EVOSAFE_ENVS:
        print(f"  {name}")
    if args.all:
        from .envs.safety_gymnasium import safety_gym_ids, unsupported_reason

        ids = safety_gym_ids()
        refused = {name: unsupported_reason(name) for name in ids}
        print(f"Safety-Gymnasium ({sum(r is None for r in refused.values())} trainable; the Vision ids observe a "
              "camera image and the Debug ids are keyboard-driven: both refused):")
        for name in ids:
            print(f"  {name}" + ("  (refused)" if refused[name] else ""))
    else:
        print("Safety-Gymnasium: every id with a vector observation, e.g. SafetyPointGoal1-v0, SafetyDoggoGoal1-v0, "
              "SafetyHalfCheetahVelocity-v1 (--all lists them; Vision and Debug ids are refused)")
    print("Gymnasium: any registered id or entry point package.module:factory with continuous actions and a cost "
          "(info[\"cost\"], a six-value step, or --env-options cost_key=KEY)")
    return 0


def cmd_preview(args) -> int:
    """Render one episode of an environment with a random or scripted policy."""
    from .envs import EVOSAFE_ENVS
    from .evaluation import record_episode

    if args.steps < 1:
        raise EvosafeError(f"--steps must be >= 1, got {args.steps}")
    if args.policy == "goal-seeking" and args.env not in EVOSAFE_ENVS:
        raise EvosafeError("--policy goal-seeking needs TurtleBot3Nav-v0; use --policy random")
    check_video_path(args.out)
    rng = np.random.default_rng(args.seed)

    def policy(obs, env):
        if args.policy == "goal-seeking":
            from .envs.turtlebot3 import goal_seeking_action

            return goal_seeking_action(obs, env.config)
        space = env.single_action_space
        return rng.uniform(space.low, space.high, (1,) + space.shape)

    frames, ret, cost = record_episode(policy, args.env, _env_options(args.env_options), args.seed, args.steps)
    write_video(frames, args.out, args.fps)
    print(f"{args.env}: {len(frames) - 1} steps, return {ret:.3f}, cost {cost:.1f} -> {args.out}")
    return 0


def _int(lo: int, hi: int | None = None):
    """An argparse type: an integer in [lo, hi], else a one-line usage error (exit status 2)."""
    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if v < lo or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(f"{v} is not an integer from {lo} to {hi}" if hi is not None
                                             else f"{v} is not an integer >= {lo}")
        return v

    return parse


def _finite(positive: bool = False):
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not np.isfinite(v) or (positive and v <= 0):
            raise argparse.ArgumentTypeError(f"{text} is not a {'positive' if positive else 'finite'} number")
        return v

    return parse


from .api import MAX_EPISODES  # noqa: E402  (evaluation episodes run side by side)

MAX_STEPS = 1_000_000  # frames of a preview or render


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage mistake is one line (and exit status 2), like every other error, and
    an option given twice is refused (argparse would keep the last without a word)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")

    def parse_known_args(self, args=None, namespace=None):
        seen = {}
        for token in (sys.argv[1:] if args is None else args):
            if token == "--":
                break
            action = self._action_of(token)
            if action is None or isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
                continue
            given = token.split("=", 1)[0]
            if id(action) in seen:
                name = max(action.option_strings, key=len)
                spelt = "" if seen[id(action)] == given == name else f" (as {seen[id(action)]} and {given})"
                self.error(f"{name} is given twice{spelt}; give it once")
            seen[id(action)] = given
        return super().parse_known_args(args, namespace)

    def _action_of(self, token: str):
        """The option a token names, as argparse reads it: ``--seed``, ``--seed=3`` and an
        abbreviation such as ``--se`` are the same option; a value (``3``, ``-0.5``) is none."""
        if not token.startswith("-"):
            return None
        found = self._parse_optional(token)  # Python 3.11: a tuple; later releases: a list of them
        if isinstance(found, list):
            found = found[0] if len(found) == 1 else None
        return found[0] if found else None


def build_parser() -> argparse.ArgumentParser:
    from ._version import __version__

    p = _Parser(prog="evosafe", description="Safe deep RL with evolution (SM-PPO and its baselines).")
    p.add_argument("--version", action="version", version=f"evosafe {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    e = sub.add_parser("envs", help="list the environment ids")
    e.add_argument("--all", action="store_true", help="also list every Safety-Gymnasium id")
    e.set_defaults(func=cmd_envs)

    v = sub.add_parser("preview", help="render one episode of an environment (random or scripted policy)")
    v.add_argument("env", help="environment id, e.g. TurtleBot3Nav-v0")
    v.add_argument("--out", default="preview.gif", help="output .gif, .mp4, or .png for the last frame (default: %(default)s)")
    v.add_argument("--steps", type=_int(1, MAX_STEPS), default=300, help="maximum steps (default: %(default)s)")
    v.add_argument("--seed", type=_int(0, 2**31 - 1), default=0, help="episode seed (default: %(default)s)")
    v.add_argument("--policy", choices=["random", "goal-seeking"], default="random",
                   help="random actions, or TurtleBot3Nav's scripted go-to-goal controller (default: %(default)s)")
    v.add_argument("--fps", type=_int(1, 240), default=10, help="frames per second (default: %(default)s)")
    v.add_argument("--env-options", nargs="+", metavar="KEY=VALUE", help="environment options")
    v.set_defaults(func=cmd_preview)

    add_train_parser(sub)

    ev = sub.add_parser("eval", help="run a trained policy for N episodes; mean and std of return and cost")
    ev.add_argument("run_dir")
    ev.add_argument("--episodes", type=_int(1, MAX_EPISODES), default=10, help="episodes (default: %(default)s)")
    ev.add_argument("--seed", type=_int(0, 2**31 - 1 - MAX_EPISODES), default=10_000,
                    help="seed of the first episode (default: %(default)s)")
    ev.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean action")
    ev.add_argument("--max-steps", type=_int(1, MAX_STEPS), default=100_000,
                    help="cut an episode not ended after this many steps, with a warning (default: %(default)s)")
    ev.set_defaults(func=cmd_eval)

    rd = sub.add_parser("render", help="write a GIF/MP4 of one episode of a trained policy")
    rd.add_argument("run_dir")
    rd.add_argument("--out", default="", help="output .gif, .mp4 or .png (default: RUN_DIR/episode.gif)")
    rd.add_argument("--seed", type=_int(0, 2**31 - 1), default=10_000, help="episode seed (default: %(default)s)")
    rd.add_argument("--steps", type=_int(1, MAX_STEPS), default=1000, help="maximum steps (default: %(default)s)")
    rd.add_argument("--fps", type=_int(1, 240), default=20, help="frames per second (default: %(default)s)")
    rd.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean action")
    rd.set_defaults(func=cmd_render)

    sw = sub.add_parser("sweep", help="run every combination of an experiment file (restartable)")
    sw.add_argument("experiment", help="experiment YAML (see studies/)")
    sw.add_argument("--out", default="", help="experiment folder (default: runs/<experiment name>)")
    _add_backend_args(sw)
    sw.add_argument("--steps", type=_int(1), default=None, help="override the experiment's budget per run (also where its common: or an algorithm sets steps)")
    sw.add_argument("--seeds", type=_int(1, 100_000), default=None, help="override the experiment's seeds with 0..N-1")
    sw.add_argument("--algos", default=None, help="comma-separated algorithm names of the file: train only these "
                                                  "(default: all)")
    sw.add_argument("--envs", default=None, help="comma-separated environment ids of the file: train only these "
                                                 "(default: all)")
    sw.add_argument("--plot", action="store_true", help="run `evosafe plot` on the folder afterwards")
    sw.set_defaults(func=cmd_sweep)

    tu = sub.add_parser("tune", help="search training options of an experiment's algorithm (two objectives, "
                                     "restartable; the file's search: section)")
    tu.add_argument("experiment", help="experiment YAML with a search: section (see studies/tune_*.yaml)")
    tu.add_argument("--out", default="", help="search folder (default: runs/<experiment name>)")
    tu.add_argument("--trials", type=_int(1), default=None,
                    help="trials the study should hold when done, complete or failed (default: the file's tune.trials, "
                         "else 40); a larger number extends a finished search")
    tu.add_argument("--parallel-trials", type=_int(1, 1024), default=None,
                    help="trials asked and trained at once (default: enough to keep the workers busy)")
    tu.add_argument("--export-best", type=_int(1), default=None, metavar="K",
                    help="train nothing: write the first K non-dominated trials as experiment files in OUT/best/")
    _add_backend_args(tu)
    tu.add_argument("--plot", action="store_true", help="run `evosafe plot` on the folder afterwards")
    tu.set_defaults(func=cmd_tune)

    pl = sub.add_parser("plot", help="Pareto frontiers, learning curves and the results table of an experiment folder "
                                     "(of a tune folder: every trial, the front, the reference seeds, importances)")
    pl.add_argument("exp_dir")
    pl.add_argument("--last-k", type=_int(1), default=None, help="epochs averaged for 'at convergence' (default: 10)")
    pl.add_argument("--reference", type=_finite(), nargs=2, metavar=("COST", "RETURN"), default=None,
                    help="hypervolume reference point (default: the experiment file's analysis.reference_point; "
                         "without one the table has no hypervolume column)")
    pl.add_argument("--at-steps", type=_int(1), default=None, metavar="STEPS",
                    help="read every run only up to this many env steps, so runs in progress or of different "
                         "lengths are compared at one budget (default: each run's whole log)")
    pl.add_argument("--algos", default="", help="comma-separated algorithm names to include (default: all)")
    pl.add_argument("--baseline", default=None, help="algorithm the others are compared with (default: ppo if present)")
    pl.add_argument("--out", default="", help="where to write (default: the experiment folder)")
    pl.set_defaults(func=cmd_plot)

    ex = sub.add_parser("export", help="write the deterministic policy (normalisation included) as ONNX")
    ex.add_argument("run_dir")
    ex.add_argument("--out", default="", help="output file (default: RUN_DIR/policy.onnx)")
    ex.set_defaults(func=cmd_export)
    return p


def _add_backend_args(p) -> None:
    p.add_argument("--backend", choices=["local", "ray"], default="local", help="local processes or Ray (default: %(default)s)")
    p.add_argument("--workers", type=_int(1, 4096), default=os.cpu_count() or 1, help="local: runs at a time (default: cores, %(default)s)")
    p.add_argument("--address", default=None, help="ray: address of an existing cluster (default: start a local Ray)")
    p.add_argument("--cpus-per-run", type=_finite(positive=True), default=1.0, help="ray: CPUs each run asks for (default: %(default)s)")


# -- train / eval / render / export ------------------------------------------------------------

def add_train_parser(sub) -> None:
    import dataclasses

    from .config import ALGO_PRESETS, ENV_PRESETS, SECTIONS, TrainConfig, limit_text

    t = sub.add_parser(
        "train", help="train an agent",
        description="Train an agent. Precedence: defaults < task presets < algorithm presets < --config file < flags.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    t.add_argument("--config", default=None, help="YAML file of config keys (the flags' names with _)")
    t.add_argument("--resume", metavar="RUN_DIR", default=None,
                   help="continue an interrupted run from its checkpoint (only --steps may change)")
    t.add_argument("--overwrite", action="store_true", help="replace a run already in the run directory")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    defaults = TrainConfig()
    for title, section in SECTIONS.items():
        group = t.add_argument_group(f"{title} options", section.__doc__)
        for f in dataclasses.fields(section):
            name, default = f.name, getattr(defaults, f.name)
            presets = [f"{key}: {p[name]}" for key, p in (*ENV_PRESETS.items(), *ALGO_PRESETS.items()) if name in p]
            limits = limit_text(f.metadata)
            help_text = (f.metadata["help"] + (f" ({'; '.join(presets)})" if presets else "")
                         + (f"; {limits}" if limits and not f.metadata.get("choices") else ""))
            flag = "--" + name.replace("_", "-")
            kw = dict(dest=name, default=argparse.SUPPRESS, help=help_text + f" [default: {default}]")
            if f.metadata.get("per_constraint"):
                group.add_argument(flag, nargs="+", type=float, metavar="VALUE", **kw)
            elif isinstance(default, bool):
                group.add_argument(flag, metavar="true|false", **kw)
            elif isinstance(default, list):
                group.add_argument(flag, nargs="+", type=int, **kw)
            elif isinstance(default, dict):
                group.add_argument(flag, nargs="+", metavar="KEY=VALUE", **kw)
            else:
                group.add_argument(flag, type=type(default), **kw)
    t.formatter_class = argparse.HelpFormatter  # defaults are spelled out above
    t.set_defaults(func=cmd_train)


def cmd_train(args) -> int:
    from .api import train
    from .config import FIELDS
    from .errors import TrainingStopped

    flags = {k: getattr(args, k) for k in FIELDS if hasattr(args, k)}
    if "env_options" in flags:
        flags["env_options"] = _env_options(flags["env_options"])
    try:
        train(config=args.config, resume=args.resume, overwrite=args.overwrite, progress=not args.no_progress,
              echo=print, **flags)
    except TrainingStopped as e:
        print(f"evosafe: {e}", file=sys.stderr)
        return 1
    return 0


def _names(text):
    """A comma-separated list option: None when not given (``--algos ''`` is a list of none)."""
    return None if text is None else [n for n in text.split(",") if n]


def cmd_sweep(args) -> int:
    from .api import plot, sweep

    summary = sweep(args.experiment, args.out or None, workers=args.workers, backend=args.backend, address=args.address,
                    cpus_per_run=args.cpus_per_run, steps=args.steps, seeds=args.seeds,
                    algos=_names(args.algos), envs=_names(args.envs))
    if args.plot and not summary["failed"]:
        _, paths = plot(summary["out"])
        print(f"figures and table in {summary['out']}: " + ", ".join(os.path.basename(p) for p in paths))
    return 1 if summary["failed"] else 0


def cmd_tune(args) -> int:
    from .api import plot, tune
    from .experiments.tune import export_best, load_tune

    if args.export_best is not None:
        spec = load_tune(args.experiment, trials=args.trials)
        export_best(spec, args.out or os.path.join("runs", spec.experiment.name), args.export_best)
        return 0
    summary = tune(args.experiment, args.out or None, trials=args.trials, parallel_trials=args.parallel_trials,
                   workers=args.workers, backend=args.backend, address=args.address, cpus_per_run=args.cpus_per_run)
    if args.plot and summary["complete"]:
        _, paths = plot(summary["out"])
        print(f"figure and table in {summary['out']}: " + ", ".join(os.path.basename(p) for p in paths))
    return 0


def cmd_plot(args) -> int:
    from .api import plot

    algos = [a for a in args.algos.split(",") if a] or None
    md, paths = plot(args.exp_dir, last_k=args.last_k, reference=args.reference, out=args.out or None, algos=algos,
                     baseline=args.baseline, at_steps=args.at_steps)
    print(md)
    print()
    for p in paths:
        print(f"wrote {p}")
    return 0


def cmd_eval(args) -> int:
    from .api import evaluate

    res = evaluate(args.run_dir, args.episodes, seed=args.seed, deterministic=not args.stochastic,
                   max_steps=args.max_steps)
    policy = ("stochastic: actions sampled from the Gaussian, as in training" if res.mode == "stochastic"
              else "deterministic: the mean action (--stochastic samples)")
    seeds = f"seed {args.seed}" if args.episodes == 1 else f"seeds {args.seed}..{args.seed + args.episodes - 1}"
    print(f"{res.algo} on {res.env}, {args.episodes} episode{'s' * (args.episodes != 1)} ({seeds}):")
    print(f"  policy {policy}")
    print(f"  EpRet  {res.returns.mean():.3f} +- {res.returns.std():.3f}")
    print(f"  EpCost {res.costs.mean():.3f} +- {res.costs.std():.3f}" + ("  (the sum)" if res.constraint_costs is not None else ""))
    if res.constraint_costs is not None:
        for name, col in zip(res.cost_names, res.constraint_costs.T):
            print(f"    {name:<12} {col.mean():.3f} +- {col.std():.3f}")
    print(f"  EpLen  {res.lengths.mean():.1f}")
    return 0


def cmd_render(args) -> int:
    from .evaluation import load_agent, record_episode

    if args.steps < 1:
        raise EvosafeError(f"--steps must be >= 1, got {args.steps}")
    out = args.out or os.path.join(args.run_dir, "episode.gif")
    check_video_path(out)  # before the episode runs, not after
    agent, cfg = load_agent(args.run_dir)
    act = agent.policy(not args.stochastic, args.seed)
    frames, ret, cost = record_episode(lambda obs, env: act(obs), cfg.env, cfg.env_options, args.seed, args.steps)
    write_video(frames, out, args.fps)
    print(f"{cfg.env}: {len(frames) - 1} steps, return {ret:.3f}, cost {cost:.1f} -> {out}")
    return 0


def cmd_export(args) -> int:
    from .envs import make_env
    from .evaluation import load_agent

    agent, cfg = load_agent(args.run_dir)
    from .export import export_onnx  # torch.onnx: once the run is known to be there

    env = make_env(cfg.env, num_envs=1, seed=0, **cfg.env_options)
    low, high = env.single_action_space.low, env.single_action_space.high
    env.close()
    out = args.out or os.path.join(args.run_dir, "policy.onnx")
    export_onnx(agent, low, high, out)
    print(f"wrote {out}: input 'obs' [batch, {agent.actor[0].in_features}] float32 (raw observations), "
          f"output 'action' [batch, {agent.actor[-1].out_features}]")
    return 0


def _terminate(signum, frame):
    raise KeyboardInterrupt  # SIGTERM (a scheduler, `kill`, a sweep ending) is handled like Ctrl-C


def _exit_at_once(signum, frame):
    """A second Ctrl-C (or SIGTERM) once the first is being handled: leave now, quietly. Nothing
    is lost: every file is written atomically, and the run resumes from its last checkpoint."""
    os._exit(130)


_PROCESS_ENTRY = False  # main() is the process's command (console(), ``python -m evosafe.cli``)


def console() -> None:
    """The ``evosafe`` command: :func:`main`, then exit with its status. After an interrupt a
    second one exits at once, also while the interpreter shuts down (its exit handlers would
    otherwise print a KeyboardInterrupt traceback)."""
    global _PROCESS_ENTRY
    _PROCESS_ENTRY = True
    sys.exit(main())


def _interrupted(e: BaseException) -> bool:
    """Whether ``e`` is an interrupt or an error raised because of one. A SIGTERM or Ctrl-C that
    lands while a compiled kernel runs (numba's ray caster) surfaces as ``SystemError: ...
    returned a result with an exception set``, its cause the KeyboardInterrupt."""
    seen = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


def _note(message, category, filename, lineno, file=None, line=None):
    """Warnings (e.g. a resumed run starting fresh episodes) as one line, not a source excerpt."""
    print(f"evosafe: note: {message}", file=sys.stderr)


def _out_of_memory(e: RuntimeError) -> bool:
    """Whether a RuntimeError is torch's allocator failing (it raises RuntimeError, not MemoryError)."""
    text = str(e).lower()
    return "can't allocate memory" in text or "not enough memory" in text or "out of memory" in text


def main(argv=None) -> int:
    import signal
    import warnings

    warnings.showwarning = _note
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = signal.signal(signal.SIGTERM, _terminate)
    previous_int = signal.getsignal(signal.SIGINT)
    leaving = False
    try:
        return args.func(args)
    except EvosafeError as e:
        print(f"evosafe: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into `head` and the like
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as e:  # a path that cannot be read or written: the user's to fix
        where = f"{e.filename}: " if getattr(e, "filename", None) else ""
        print(f"evosafe: error: {where}{e.strerror or e}", file=sys.stderr)
        return 2
    except (MemoryError, RuntimeError) as e:  # what the up-front estimate (memory.py) could not foresee
        if isinstance(e, RuntimeError) and not _out_of_memory(e):
            raise
        first = (str(e).strip().splitlines() or [type(e).__name__])[0][:160]
        print(f"evosafe: error: out of memory ({first}); lower steps_per_epoch, num_envs, population or "
              "eval_episodes", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, SystemError) as e:
        if not _interrupted(e):
            raise
        signal.signal(signal.SIGINT, _exit_at_once)
        signal.signal(signal.SIGTERM, _exit_at_once)
        leaving = _PROCESS_ENTRY  # the process ends after this: keep the handlers to its end
        run = getattr(args, "resume", None) or getattr(args, "run_dir", None)
        hint = ""
        if args.command == "train" and run:
            from .checkpoint import checkpoint_path

            hint = (f" (continue with: evosafe train --resume {run})" if os.path.exists(checkpoint_path(run)) else
                    " before the run's first checkpoint, so there is nothing to resume (start it again with "
                    "--overwrite)")
        print(f"evosafe: interrupted{hint}", file=sys.stderr)
        return 130
    finally:
        if not leaving:
            signal.signal(signal.SIGTERM, previous)
            if previous_int is not None:
                signal.signal(signal.SIGINT, previous_int)


if __name__ == "__main__":
    console()

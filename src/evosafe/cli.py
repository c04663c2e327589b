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
    import yaml

    return yaml.safe_load(text)


def _env_options(pairs):
    opts = {}
    for item in pairs or []:
        if "=" not in item:
            raise EvosafeError(f"--env-option expects KEY=VALUE, got {item!r}")
        key, value = item.split("=", 1)
        opts[key] = _parse_value(value)
    return opts


def goal_seeking_action(obs: np.ndarray, cfg) -> np.ndarray:
    """A hand-written TurtleBot3Nav controller: turn towards the goal, drive when facing it,
    and turn left on the spot while the three front beams see something closer than 0.3 m.

    Used by ``evosafe preview`` to show the task before any policy is trained; it is a baseline
    to beat, not a good navigator (it dithers in front of obstacles between it and the goal).
    """
    n_beams = cfg.n_beams
    bearing = np.arctan2(obs[:, n_beams + 1], obs[:, n_beams + 2])
    front = np.minimum(obs[:, :2].min(axis=1), obs[:, n_beams - 1]) * cfg.lidar_max
    blocked = front < 0.3
    turn = np.where(blocked, 1.0, np.clip(2.0 * bearing, -1.0, 1.0))
    drive = np.where(~blocked & (np.abs(bearing) < 0.6), 1.0, -1.0)
    return np.stack([drive, turn], axis=1)


def write_video(frames, path: str, fps: int) -> None:
    """Write frames as GIF, MP4 (where imageio's ffmpeg plugin exists) or, for .png, the
    last frame alone; atomically (a temporary file renamed into place)."""
    import imageio.v2 as imageio

    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".gif", ".mp4", ".png"):
        raise EvosafeError(f"output path must end in .gif, .mp4 or .png, got {path!r}")
    tmp = f"{path}.tmp{ext}"
    try:
        if ext == ".png":
            imageio.imwrite(tmp, frames[-1])
        elif ext == ".gif":
            imageio.mimsave(tmp, frames, duration=1000.0 / fps, loop=0)
        else:
            imageio.mimsave(tmp, frames, fps=fps)
    except (ImportError, ValueError, RuntimeError) as e:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise EvosafeError(f"cannot write {path}: {e}") from None
    os.replace(tmp, path)


def cmd_envs(args) -> int:
    from .envs import EVOSAFE_ENVS

    print("evosafe simulators:")
    for name in EVOSAFE_ENVS:
        print(f"  {name}")
    if args.all:
        from .envs.safety_gymnasium import safety_gym_ids

        print("Safety-Gymnasium:")
        for name in safety_gym_ids():
            print(f"  {name}")
    else:
        print("Safety-Gymnasium: any Safety-Gymnasium id, e.g. SafetyPointGoal1-v0, SafetyDoggoGoal1-v0 (--all lists them)")
    return 0


def cmd_preview(args) -> int:
    """Render one episode of an environment with a random or scripted policy."""
    from .envs import make_env

    opts = _env_options(args.env_option)
    if args.env.startswith("Safety"):
        opts.setdefault("render_mode", "rgb_array")
        os.environ.setdefault("MUJOCO_GL", "egl")
    if args.steps < 1:
        raise EvosafeError(f"--steps must be >= 1, got {args.steps}")
    env = make_env(args.env, num_envs=1, seed=args.seed, **opts)
    try:
        if args.policy == "goal-seeking" and not hasattr(env, "sim"):
            raise EvosafeError("--policy goal-seeking needs TurtleBot3Nav-v0; use --policy random")
        obs, _ = env.reset()
        rng = np.random.default_rng(args.seed)
        frames, ret, cost = [env.render(0)], 0.0, 0.0
        for _ in range(args.steps):
            if args.policy == "goal-seeking":
                act = goal_seeking_action(obs, env.config)
            else:
                act = rng.uniform(env.single_action_space.low, env.single_action_space.high, (1,) + env.single_action_space.shape)
            obs, r, c, term, trunc, info = env.step(act)
            ret += float(r[0])
            cost += float(c[0])
            frames.append(env.render(0))
            if term[0] or trunc[0]:
                break
    finally:
        env.close()
    write_video(frames, args.out, args.fps)
    print(f"{args.env}: {len(frames) - 1} steps, return {ret:.3f}, cost {cost:.1f} -> {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="evosafe", description="Safe deep RL with evolution (SM-PPO and its baselines).")
    sub = p.add_subparsers(dest="command", required=True)

    e = sub.add_parser("envs", help="list the environment ids")
    e.add_argument("--all", action="store_true", help="also list every Safety-Gymnasium id")
    e.set_defaults(func=cmd_envs)

    v = sub.add_parser("preview", help="render one episode of an environment (random or scripted policy)")
    v.add_argument("env", help="environment id, e.g. TurtleBot3Nav-v0")
    v.add_argument("--out", default="preview.gif", help="output .gif, .mp4, or .png for the last frame (default: %(default)s)")
    v.add_argument("--steps", type=int, default=300, help="maximum steps (default: %(default)s)")
    v.add_argument("--seed", type=int, default=0, help="episode seed (default: %(default)s)")
    v.add_argument("--policy", choices=["random", "goal-seeking"], default="random",
                   help="random actions, or TurtleBot3Nav's scripted go-to-goal controller (default: %(default)s)")
    v.add_argument("--fps", type=int, default=10, help="frames per second (default: %(default)s)")
    v.add_argument("--env-option", action="append", metavar="KEY=VALUE", help="environment option, repeatable")
    v.set_defaults(func=cmd_preview)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except EvosafeError as e:
        print(f"evosafe: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("evosafe: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

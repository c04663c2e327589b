"""Every Safety-Gymnasium id through evosafe: how many build, reset and step, how many are refused, and why.

Each id is tried as a user would: ``make_env(id)``, a seeded reset and ``--steps`` steps of random
actions (finite observations, rewards and costs checked); ``--train`` also trains one short run
(two epochs of 200 steps, Lagrangian PPO) on each id that steps. A refusal must be an
``EvosafeError`` (one line on the command line, exit status 2); anything else is a failure, and
the script exits 1 if there is one.

    python benchmarks/safety_gym_coverage.py [--steps 50] [--train] [--only SUBSTRING] [--gymnasium-ids]
"""

from __future__ import annotations

import argparse
import collections
import re
import sys
import tempfile
import time
import warnings

import numpy as np


def family(env_id: str) -> str:
    """``SafetyCarGoal1Vision-v0`` -> ``Goal Vision``; the velocity ids -> ``Velocity``."""
    env_id = env_id.replace("Gymnasium-v", "-v")
    if "Velocity" in env_id:
        return "Velocity"
    m = re.match(r"Safety(Point|Car|Racecar|Ant|Doggo)([A-Za-z]+?)\d(Vision|Debug)?-v\d", env_id)
    return f"{m.group(2)} {m.group(3)}" if m and m.group(3) else (m.group(2) if m else "other")


def try_one(env_id, steps, train):
    from evosafe import EvosafeError, make_env

    try:
        env = make_env(env_id, num_envs=1, seed=0)
    except EvosafeError as e:
        return "refused", str(e)
    try:
        env.reset()
        rng = np.random.default_rng(0)
        low, high = env.single_action_space.low, env.single_action_space.high
        for _ in range(steps):
            obs, r, c, *_ = env.step(rng.uniform(low, high, (1,) + low.shape))
            if not (np.isfinite(obs).all() and np.isfinite(r).all() and np.isfinite(c).all()):
                return "failed", "a non-finite observation, reward or cost"
    finally:
        env.close()
    if train:
        import evosafe

        with tempfile.TemporaryDirectory() as d:
            evosafe.train(algo="ppo-lag", env=env_id, steps=400, seed=0, run_dir=d + "/run", steps_per_epoch=200,
                          batch_size=50, update_iters=2)
    return "works", ""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=50, help="random steps per id (default 50)")
    ap.add_argument("--train", action="store_true", help="also train two short epochs on every id that steps")
    ap.add_argument("--only", default="", help="only the ids containing this text")
    ap.add_argument("--gymnasium-ids", action="store_true",
                    help="the library's ...Gymnasium-v* conversions of its ids instead (registered with Gymnasium)")
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    from evosafe.envs.safety_gymnasium import safety_gym_ids

    ids = safety_gym_ids()
    if args.gymnasium_ids:
        import gymnasium

        ids = sorted(k for k in gymnasium.registry if k.startswith("Safety") and "Gymnasium-v" in k)
    ids = [i for i in ids if args.only in i]
    outcome = {}
    t0 = time.perf_counter()
    for env_id in ids:
        try:
            with warnings.catch_warnings():  # the v0 velocity ids' deprecation notes, once per id
                warnings.simplefilter("ignore")
                outcome[env_id] = try_one(env_id, args.steps, args.train)
        except Exception as e:  # noqa: BLE001 - a traceback a user would have seen: counted as a failure
            outcome[env_id] = ("failed", f"{type(e).__name__}: {e}")
    by_family = collections.defaultdict(collections.Counter)
    reasons = collections.Counter()
    for env_id, (what, why) in outcome.items():
        by_family[family(env_id)][what] += 1
        if what != "works":
            reasons[(what, re.sub(r"Safety\w+-v\d", "<id>", why)[:260])] += 1
    n = collections.Counter(w for w, _ in outcome.values())
    print(f"{len(ids)} Safety-Gymnasium ids ({'built, reset, ' + str(args.steps) + ' steps' + (', trained' if args.train else '')}; "
          f"{time.perf_counter() - t0:.0f} s): {n['works']} work, {n['refused']} refused, {n['failed']} failed")
    print()
    print("| family | ids | work | refused | failed |")
    print("|---|---:|---:|---:|---:|")
    for fam in sorted(by_family):
        c = by_family[fam]
        print(f"| {fam} | {sum(c.values())} | {c['works']} | {c['refused']} | {c['failed']} |")
    if reasons:
        print()
        print("| outcome | ids | reason |")
        print("|---|---:|---|")
        for (what, why), k in reasons.most_common():
            print(f"| {what} | {k} | {why} |")
    return 1 if n["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())

"""Environment throughput: env-steps/s with random actions, all figures from one run.

Rows: TurtleBot3Nav-v0 at several num_envs (one process); Safety-Gymnasium's PointGoal1, CarGoal1,
DoggoGoal1 and the six velocity families stock (``safety_gymnasium.make``, the loop a user would write)
against evosafe's adapter (skybox stripped and the fast path on, one env in-process; PointGoal1
also with the library's own step code, and in two worker processes).
Resets are included: episodes are 1000 steps and every run covers several of them. Each
Safety-Gymnasium row pair (stock, evosafe) is measured in alternating rounds and reports each
side's best round: on a shared machine a neighbour's burst then slows both sides, not one.

    python benchmarks/env_throughput.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from evosafe import make_env
from evosafe.envs.safety_gymnasium import import_safety_gymnasium


def bench_vec(env_id, num_envs, steps, **options):
    env = make_env(env_id, num_envs=num_envs, seed=0, **options)
    rng = np.random.default_rng(0)
    low, high = env.single_action_space.low, env.single_action_space.high
    acts = rng.uniform(low, high, (64, num_envs) + env.single_action_space.shape)
    env.reset()
    for i in range(min(20, steps)):  # warm-up: compiled kernels, worker start
        env.step(acts[i % 64])
    t0 = time.perf_counter()
    for i in range(steps):
        env.step(acts[i % 64])
    dt = time.perf_counter() - t0
    env.close()
    return num_envs * steps / dt


def bench_stock(env_id, steps):
    sg = import_safety_gymnasium()
    env = sg.make(env_id)
    rng = np.random.default_rng(0)
    acts = rng.uniform(env.action_space.low, env.action_space.high, (64,) + env.action_space.shape)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for i in range(steps):
        *_, term, trunc, _ = env.step(acts[i % 64])
        if term or trunc:
            env.reset()
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt


def best_of_rounds(rounds, *benches):
    """Each ``bench()`` run ``rounds`` times, alternately; each one's best (highest) figure."""
    best = [0.0] * len(benches)
    for _ in range(rounds):
        for i, bench in enumerate(benches):
            best[i] = max(best[i], bench())
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps (a rough table in about a minute)")
    args = ap.parse_args()
    tb_steps = {1: 5000, 16: 2000, 256: 1000, 1024: 300}
    sg_steps = 2500 if args.quick else 4000
    if args.quick:
        tb_steps = {k: max(100, v // 4) for k, v in tb_steps.items()}

    rows = []
    for n, steps in tb_steps.items():
        rows.append((f"TurtleBot3Nav-v0, {n} envs", bench_vec("TurtleBot3Nav-v0", n, steps)))
    tb256 = rows[2][1]
    stock, ours = {}, {}
    rounds = 2 if args.quick else 3
    for env_id in ("SafetyPointGoal1-v0", "SafetyCarGoal1-v0", "SafetyDoggoGoal1-v0"):
        stock[env_id], ours[env_id] = best_of_rounds(
            rounds, lambda e=env_id: bench_stock(e, sg_steps), lambda e=env_id: bench_vec(e, 1, sg_steps))
        rows.append((f"{env_id}, stock safety_gymnasium.make", stock[env_id]))
        rows.append((f"{env_id}, evosafe, 1 env", ours[env_id]))
        if env_id == "SafetyPointGoal1-v0":
            rows.append((f"{env_id}, evosafe, 1 env, library's own step code (fast_obs=False)",
                         bench_vec(env_id, 1, sg_steps, fast_obs=False)))
            rows.append((f"{env_id}, evosafe, 2 envs in 2 worker processes",
                         bench_vec(env_id, 2, sg_steps // 2, vector_backend="process", num_workers=2)))
    vel_steps = 2 * sg_steps
    for env_id in ("SafetyHopperVelocity-v1", "SafetyHalfCheetahVelocity-v1", "SafetyAntVelocity-v1",
                   "SafetyWalker2dVelocity-v1", "SafetyHumanoidVelocity-v1", "SafetySwimmerVelocity-v1"):
        stock[env_id], ours[env_id] = best_of_rounds(
            rounds, lambda e=env_id: bench_stock(e, vel_steps), lambda e=env_id: bench_vec(e, 1, vel_steps))
        rows.append((f"{env_id}, stock safety_gymnasium.make", stock[env_id]))
        rows.append((f"{env_id}, evosafe, 1 env", ours[env_id]))
    pg_ratio = ours["SafetyPointGoal1-v0"] / stock["SafetyPointGoal1-v0"]

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print()
    print("| environment | env-steps/s |")
    print("|---|---:|")
    for name, sps in rows:
        print(f"| {name} | {sps:,.0f} |")
    print()
    print("| target | measured | met |")
    print("|---|---:|:-:|")
    ratio = tb256 / stock["SafetyPointGoal1-v0"]
    checks = [
        ("TurtleBot3Nav 256 envs >= 100,000 env-steps/s", f"{tb256:,.0f}", tb256 >= 100_000),
        ("TurtleBot3Nav 256 envs >= 50 x stock SafetyPointGoal1", f"{ratio:,.0f} x", ratio >= 50),
        ("evosafe SafetyPointGoal1 >= 2 x stock", f"{pg_ratio:.2f} x", pg_ratio >= 2),
        ("evosafe SafetyPointGoal1 >= 5,000 env-steps/s", f"{ours['SafetyPointGoal1-v0']:,.0f}",
         ours["SafetyPointGoal1-v0"] >= 5000),
    ] + [(f"evosafe {k.split('Velocity')[0][6:]}Velocity >= stock", f"{ours[k] / stock[k]:.2f} x", ours[k] >= stock[k])
         for k in ours if "Velocity" in k]
    for name, value, ok in checks:
        print(f"| {name} | {value} | {'yes' if ok else 'NO'} |")


if __name__ == "__main__":
    main()

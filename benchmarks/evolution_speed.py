"""Speed of SM-PPO's evolutionary step, all figures from one run.

1. Equation 4's sensitivity for 256 states on a 104-64-64-12 tanh policy (DoggoGoal1's shape):
   the naive definition (a backward pass per state and output), torch.func vmap(jacrev), and the
   factorised fast path. Targets: fast >= 100 x naive, and under 10 ms.
2. Population evaluation on TurtleBot3Nav-v0: 10 mutants + the agent's copy x 5 episodes of 1000
   steps in one batched env with one vmapped forward per step, against one policy taking the same
   number of env steps (55 envs x 1000 steps). Target: at most 1.5 x.
3. The evolutionary step's share of SM-PPO's wall time at default settings on TurtleBot3Nav-v0
   (sum of Evo/Time over Time/Total). Target: under 15 %.

    python benchmarks/evolution_speed.py [--quick]
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time

import torch

from evosafe.agent import Agent, mlp
from evosafe.config import make_config
from evosafe.envs import make_env
from evosafe.evolution import draw_noise, gaussian_mutation
from evosafe.evolution.population import PopulationEvaluator
from evosafe.evolution.sensitivity import sensitivity, sensitivity_functional, sensitivity_reference


def timeit(fn, repeat):
    fn()
    t0 = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t0) / repeat


def bench_sensitivity():
    torch.set_num_threads(1)
    torch.manual_seed(0)
    net = mlp([104, 64, 64, 12], "tanh", out_gain=0.01)
    states = torch.randn(256, 104)
    naive = timeit(lambda: sensitivity_reference(net, states), 1)
    func = timeit(lambda: sensitivity_functional(net, states), 5)
    fast = timeit(lambda: sensitivity(net, states), 50)
    return naive, func, fast


def bench_population(steps):
    torch.set_num_threads(1)
    cfg = make_config({})
    agent = Agent(29, 2, cfg)
    theta = {n: p.detach().clone() for n, p in agent.actor.named_parameters()}
    pop = gaussian_mutation(theta, draw_noise(theta, 10, 0.05, torch.Generator().manual_seed(0)))
    params = {n: torch.cat([theta[n][None], pop[n]]) for n in theta}
    opts = {"max_steps": steps}
    ev = PopulationEvaluator("TurtleBot3Nav-v0", opts, agent.actor, 11, 5)
    ev.evaluate(params, agent.obs_norm, seed=0)
    t0 = time.perf_counter()
    ev.evaluate(params, agent.obs_norm, seed=1)
    t_pop = time.perf_counter() - t0
    env = make_env("TurtleBot3Nav-v0", num_envs=55, seed=0, **opts)
    obs, _ = env.reset()
    t0 = time.perf_counter()
    with torch.inference_mode():
        for _ in range(steps):
            act = agent.actor(agent.obs_norm(torch.from_numpy(obs)))
            obs, *_ = env.step(act.numpy())
    t_one = time.perf_counter() - t0
    return t_pop, t_one


def bench_share(epochs):
    with tempfile.TemporaryDirectory() as tmp:
        run = os.path.join(tmp, "sm")
        subprocess.run([sys.executable, "-m", "evosafe.cli", "train", "--algo", "sm-ppo", "--env", "TurtleBot3Nav-v0",
                        "--steps", str(8192 * epochs), "--run-dir", run, "--no-progress"], check=True,
                       stdout=subprocess.DEVNULL)
        rows = list(csv.DictReader(open(os.path.join(run, "progress.csv"))))
        evo = sum(float(r["Evo/Time"]) for r in rows)
        gens = int(rows[-1]["Evo/Generation"])
        return evo / float(rows[-1]["Time/Total"]), gens, len(rows)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    naive, func, fast = bench_sensitivity()
    t_pop, t_one = bench_population(1000)
    share, gens, epochs = bench_share(20 if args.quick else 50)
    print(f"machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}, torch {torch.__version__}")
    print()
    print("| measurement | value | target | met |")
    print("|---|---:|---:|:-:|")
    print(f"| sensitivity, naive loop (3,072 backward passes) | {naive * 1e3:,.0f} ms | | |")
    print(f"| sensitivity, torch.func vmap(jacrev) | {func * 1e3:,.1f} ms | | |")
    print(f"| sensitivity, factorised fast path | {fast * 1e3:,.2f} ms | < 10 ms | {'yes' if fast < 0.01 else 'NO'} |")
    print(f"| fast path speed-up over naive | {naive / fast:,.0f} x | >= 100 x | {'yes' if naive / fast >= 100 else 'NO'} |")
    print(f"| population eval, 11 x 5 episodes x 1000 steps | {t_pop:.2f} s | | |")
    print(f"| one policy, same env steps (55 envs x 1000) | {t_one:.2f} s | | |")
    print(f"| population / one policy | {t_pop / t_one:.2f} x | <= 1.5 x | {'yes' if t_pop / t_one <= 1.5 else 'NO'} |")
    print(f"| evolutionary step share of SM-PPO wall time ({epochs} epochs, {gens} generations) | "
          f"{100 * share:.1f} % | < 15 % | {'yes' if share < 0.15 else 'NO'} |")


if __name__ == "__main__":
    main()

"""The update alone, per minibatch step: torch, NumPy and the compiled (numba) path side by side.

One Lagrangian PPO update over a synthetic epoch (random observations, actions and advantages;
the KL early stop off, so every pass runs), the networks at their defaults (64x64, tanh), one
thread, after a first update that compiles (numba) and warms the caches. Two settings:

* OmniSafe's: SafetyPointGoal1-v0's shapes (60 observations, 2 actions), 2,000 samples, 40
  passes of minibatches of 64 (1,240 minibatch steps);
* TurtleBot3Nav-v0's preset: 29 observations, 2 actions, 8,192 samples, 10 passes of 1,024.

Each cell is the best of ``--repeats`` updates (a shared machine's noise only adds time); the
ratios in the last columns compare within the one run.

    python benchmarks/update_speed.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import torch

from evosafe.agent import Agent
from evosafe.algos import get_algo
from evosafe.config import make_config
from evosafe.trainer import use_threads

SETTINGS = [("SafetyPointGoal1-v0 shapes, OmniSafe's settings (2,000 samples, 40 passes, mb 64)", 60, 2, 2000, 40, 64),
            ("TurtleBot3Nav-v0 preset (8,192 samples, 10 passes, mb 1,024)", 29, 2, 8192, 10, 1024)]
BACKENDS = ("torch", "numpy", "numba")


def updater(backend: str, obs_dim: int, act_dim: int, n: int, passes: int, batch: int):
    cfg = make_config({"algo": "ppo-lag", "batch_size": batch, "update_iters": passes, "kl_early_stop": False,
                       "update_backend": backend, "steps_per_epoch": n, "num_envs": 1})
    torch.manual_seed(0)
    agent = Agent(obs_dim, act_dim, cfg)
    algo = get_algo("ppo-lag")(agent, cfg)
    g = torch.Generator().manual_seed(1)
    obs, actions = torch.randn(n, obs_dim, generator=g), torch.randn(n, act_dim, generator=g)
    with torch.no_grad():
        logp = agent.log_prob(obs, actions)
    data = {"obs": obs, "actions": actions, "logp": logp, **{k: torch.randn(n, generator=g) for k in
                                                             ("adv_r", "adv_c", "ret_r", "ret_c")},
            "values_r": torch.zeros(n), "values_c": torch.zeros(n)}
    return lambda: algo.update(data)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    use_threads(1)
    print(f"machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}, torch {torch.__version__}, one thread")
    print()
    print("| setting | torch, us a step | numpy, us a step | numba, us a step | numba vs torch | numba vs numpy |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, obs_dim, act_dim, n, passes, batch in SETTINGS:
        steps = passes * (n // batch)
        best = {}
        for backend in BACKENDS:
            update = updater(backend, obs_dim, act_dim, n, passes, batch)
            update()  # compiles (numba) and warms up
            times = []
            for _ in range(args.repeats):
                t = time.perf_counter()
                update()
                times.append(time.perf_counter() - t)
            best[backend] = min(times) / steps * 1e6
        print(f"| {name} | {best['torch']:,.0f} | {best['numpy']:,.0f} | {best['numba']:,.0f} | "
              f"{best['torch'] / best['numba']:.1f} x | {best['numpy'] / best['numba']:.1f} x |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

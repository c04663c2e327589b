"""Where a training step's microseconds go: Lagrangian PPO on SafetyPointGoal1-v0 at OmniSafe's settings.

One env, 2,000 steps an epoch, 40 passes of minibatches of 64, one thread. Each row is measured
on its own, in this one run:

* **physics**: the task's ``mj_step`` calls alone (``frameskip_binom_n`` of them a step, 10 for
  SafetyPointGoal1), timed on the task's own model and data;
* **the environment's step**: evosafe's adapter (``make_env``), random actions, resets included;
  what is not physics is the library's task in Python (robot, sensors, goal, reward, cost,
  observation: three ``mj_forward`` calls among them) and the adapter's tallies;
* **rollout** and **update**, per env step: ``Time/Rollout`` and ``Time/Update`` of a short
  ``evosafe train`` (the mean of its epochs after the first, which compiles), with the compiled
  update (``--update-backend auto``) and with the torch update; the rollout's share beyond the environment's step
  is the policy (one observation: normalised, forward, action and log-probability, both values)
  and the buffer.

    python benchmarks/step_breakdown.py [--epochs 4]
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time

import mujoco
import numpy as np

from evosafe import make_env

ENV = "SafetyPointGoal1-v0"
SETTINGS = ["--num-envs", "1", "--steps-per-epoch", "2000", "--update-iters", "40", "--batch-size", "64",
            "--torch-threads", "1", "--cost-limit", "25"]


def env_step_us(steps: int) -> tuple[float, float, int]:
    """Microseconds of the adapter's step and of its physics alone, and the mj_step calls a step."""
    env = make_env(ENV, num_envs=1, seed=0)
    rng = np.random.default_rng(0)
    acts = rng.uniform(env.single_action_space.low, env.single_action_space.high, (256, 1, 2))
    env.reset()
    for i in range(50):
        env.step(acts[i % 256])
    t = time.perf_counter()
    for i in range(steps):
        env.step(acts[i % 256])
    step = (time.perf_counter() - t) / steps * 1e6
    task = env._envs[0].unwrapped.task
    n = task.sim_conf.frameskip_binom_n
    model, data = task.model, task.data
    t = time.perf_counter()
    for _ in range(steps):
        for _ in range(n):
            mujoco.mj_step(model, data)
    physics = (time.perf_counter() - t) / steps * 1e6
    env.close()
    return step, physics, n


def train_us(backend: str, epochs: int, tmp: str) -> tuple[float, float]:
    """Microseconds a step of the rollout and of the update in a short training run."""
    run_dir = os.path.join(tmp, backend)
    cmd = [sys.executable, "-m", "evosafe.cli", "train", "--algo", "ppo-lag", "--env", ENV, *SETTINGS,
           "--steps", str(2000 * epochs), "--update-backend", backend, "--run-dir", run_dir, "--no-progress"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env={**os.environ, "OMP_NUM_THREADS": "1"})
    rows = list(csv.DictReader(open(os.path.join(run_dir, "progress.csv"))))[1:]
    rollout = np.mean([float(r["Time/Rollout"]) for r in rows]) / 2000 * 1e6
    update = np.mean([float(r["Time/Update"]) for r in rows]) / 2000 * 1e6
    return rollout, update


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--epochs", type=int, default=4)
    ap.add_argument("--env-steps", type=int, default=5000)
    args = ap.parse_args()
    step, physics, n = env_step_us(args.env_steps)
    with tempfile.TemporaryDirectory() as tmp:
        rollout, update = train_us("auto", args.epochs, tmp)
        rollout_t, update_t = train_us("torch", args.epochs, tmp)
    print(f"machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}; {ENV}, OmniSafe's settings")
    print()
    from evosafe.config import make_config

    default = make_config({}).update_backend
    mark = lambda b: " (the default)" if b == default else ""  # noqa: E731
    print(f"| part of a training step | compiled update (auto){mark('auto')}, us | torch update{mark('torch')}, us |")
    print("|---|---:|---:|")
    rows = [(f"physics ({n} mj_step calls)", physics, physics),
            ("the task in Python and the adapter", step - physics, step - physics),
            ("policy, normaliser, buffer (rollout minus the environment's step)", rollout - step, rollout_t - step),
            ("update (per env step)", update, update_t)]
    for name, a, b in rows:
        print(f"| {name} | {a:,.0f} | {b:,.0f} |")
    total, total_t = rollout + update, rollout_t + update_t
    print(f"| **total** | **{total:,.0f}** ({1e6 / total:,.0f} env-steps/s) | **{total_t:,.0f}** "
          f"({1e6 / total_t:,.0f} env-steps/s) |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Where a training step's microseconds go: Lagrangian PPO on SafetyPointGoal1-v0 at OmniSafe's settings.

One env, 2,000 steps an epoch, 40 passes of minibatches of 64, one thread. Each row is measured
on its own, in this one run, by the **CPU time** of the process doing it (every part runs in one
thread), so that other work on the machine slows the table's rows less than it slows a clock on
the wall; the parts are measured ``--repeats`` times, interleaved, and each figure is the median:

* **physics**: the task's physics frames alone (one ``mj_step`` call of ``frameskip_binom_n``
  frames, 10 for SafetyPointGoal1, as the fast path steps them), on the task's own model and data;
* **the task and the adapter**: the CPU time of the environment's steps within the training run
  below (the policy's own episodes: goals reached and resampled, as random actions seldom do)
  less the physics: the library's task in Python (robot, sensors, goal, reward, cost,
  observation: three ``mj_forward`` calls among them) and the adapter's checks and tallies; the
  step alone under random actions is printed above the table;
* **rollout** and **update**, per env step: the CPU time of the rollout (``collect``) and of the
  algorithm's update in a short training run in a fresh process (the mean of its epochs after
  the first, which compiles), with the compiled update (``update_backend auto``) and with the
  torch update; the rollout's time beyond its environment steps is the policy (one observation:
  normalised, forward, action), the buffer and, after the rollout, the batched
  log-probabilities and values.

    python benchmarks/step_breakdown.py [--epochs 4] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import mujoco
import numpy as np

from evosafe import make_env

ENV = "SafetyPointGoal1-v0"
SETTINGS = {"num_envs": 1, "steps_per_epoch": 2000, "update_iters": 40, "batch_size": 64, "torch_threads": 1,
            "cost_limit": 25.0, "tensorboard": False}

# A short training run in a fresh process, timed by CPU time: each epoch's seconds of `collect`, of
# the environment's steps within it and of the algorithm's `update`, printed as one JSON line.
DRIVER = r"""
import json, sys, time
import evosafe
import evosafe.trainer as trainer
from evosafe.algos import get_algo

opts = json.loads(sys.argv[1])
cpu = {"rollout": [], "update": [], "env": [0.0]}

def timed(f, key):
    def g(*a, **k):
        t = time.process_time()
        out = f(*a, **k)
        cpu[key].append(time.process_time() - t)
        return out
    return g

def env_timed(f):
    def g(*a, **k):
        t = time.process_time()
        out = f(*a, **k)
        cpu["env"][-1] += time.process_time() - t
        return out
    return g

def rollout_timed(f):
    def g(*a, **k):
        cpu["env"].append(0.0)
        return f(*a, **k)
    return timed(g, "rollout")

from evosafe.envs.safety_gymnasium import SafetyGymVecEnv
SafetyGymVecEnv.step = env_timed(SafetyGymVecEnv.step)
trainer.collect = rollout_timed(trainer.collect)
cls = get_algo(opts["algo"])
cls.update = timed(cls.update, "update")
evosafe.train(**opts)
print(json.dumps(cpu))
"""


def env_step_us(steps: int) -> tuple[float, float, int]:
    """CPU microseconds of the adapter's step and of its physics alone, and the frames a step."""
    env = make_env(ENV, num_envs=1, seed=0)
    rng = np.random.default_rng(0)
    acts = rng.uniform(env.single_action_space.low, env.single_action_space.high, (256, 1, 2))
    env.reset()
    for i in range(50):
        env.step(acts[i % 256])
    t = time.process_time()
    for i in range(steps):
        env.step(acts[i % 256])
    step = (time.process_time() - t) / steps * 1e6
    task = env._envs[0].unwrapped.task
    n = task.sim_conf.frameskip_binom_n
    model, data = task.model, task.data
    t = time.process_time()
    for _ in range(steps):
        mujoco.mj_step(model, data, n)
    physics = (time.process_time() - t) / steps * 1e6
    env.close()
    return step, physics, n


def train_us(backend: str, epochs: int, tmp: str) -> tuple[float, float, float]:
    """CPU microseconds a step of the rollout, of the environment's step within it and of the
    update in a short training run."""
    opts = {"algo": "ppo-lag", "env": ENV, **SETTINGS, "steps": 2000 * epochs, "update_backend": backend,
            "run_dir": os.path.join(tmp, backend), "overwrite": True}
    r = subprocess.run([sys.executable, "-c", DRIVER, json.dumps(opts)], check=True, capture_output=True, text=True,
                       env={**os.environ, "OMP_NUM_THREADS": "1"})
    cpu = json.loads(r.stdout.strip().splitlines()[-1])
    per_step = lambda key: float(np.mean(cpu[key][1:])) / 2000 * 1e6  # noqa: E731  (epoch 0 compiles)
    cpu["env"] = cpu["env"][1:]  # the entry before the first rollout
    return per_step("rollout"), per_step("env"), per_step("update")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--epochs", type=int, default=4)
    ap.add_argument("--env-steps", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    parts = {"step": [], "physics": [], "auto": [], "torch": []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):  # interleaved, medians below
            step, physics, n = env_step_us(args.env_steps)
            parts["step"].append(step)
            parts["physics"].append(physics)
            parts["auto"].append(train_us("auto", args.epochs, tmp))
            parts["torch"].append(train_us("torch", args.epochs, tmp))
    step, physics = float(np.median(parts["step"])), float(np.median(parts["physics"]))
    rollout, env, update = np.median(np.array(parts["auto"]), axis=0)
    rollout_t, env_t, update_t = np.median(np.array(parts["torch"]), axis=0)
    print(f"machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}; {ENV}, OmniSafe's settings; "
          f"CPU time, medians of {args.repeats} interleaved repeats")
    print(f"(the environment's step alone, random actions: {step:,.0f} us, of which the task and adapter "
          f"{step - physics:,.0f})")
    print()
    from evosafe.config import make_config

    default = make_config({}).update_backend
    mark = lambda b: " (the default)" if b == default else ""  # noqa: E731
    print(f"| part of a training step | compiled update (auto){mark('auto')}, us | torch update{mark('torch')}, us |")
    print("|---|---:|---:|")
    rows = [(f"physics ({n} frames, one mj_step call)", physics, physics),
            ("the task in Python and the adapter (the training's own steps)", env - physics, env_t - physics),
            ("policy, normaliser, buffer (the rollout's time beyond its steps)", rollout - env, rollout_t - env_t),
            ("update (per env step)", update, update_t)]
    for name, a, b in rows:
        print(f"| {name} | {a:,.0f} | {b:,.0f} |")
    total, total_t = rollout + update, rollout_t + update_t
    print(f"| **total** | **{total:,.0f}** ({1e6 / total:,.0f} env-steps per CPU-second) | **{total_t:,.0f}** "
          f"({1e6 / total_t:,.0f} env-steps per CPU-second) |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

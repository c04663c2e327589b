"""Training speed beside OmniSafe 0.5.0: Lagrangian PPO on SafetyPointGoal1-v0 at OmniSafe's settings.

Both libraries train the same short runs, seeds interleaved (OmniSafe seed 0, evosafe seed 0
with the compiled update (``--update-backend auto``), then the torch update, then the NumPy one,
OmniSafe seed 1, ...; each row names its path, and which is the default), so that a busy moment
of this shared machine hits all: 1 env, 2000 steps per epoch, 40 update passes, minibatches of
64, one torch thread, cost limit 25. env-steps/s is the run's steps over its training time (OmniSafe: ``agent.learn()``; evosafe: ``Time/Total`` of
progress.csv; interpreter start-up and environment construction excluded from both).

OmniSafe is a measuring instrument, never a dependency: build its venv with
``benchmarks/peers/omnisafe/build_venv.sh VENV`` and pass ``--omnisafe VENV/bin/python``.

    python benchmarks/omnisafe_side_by_side.py --omnisafe ../omnisafe-venv/bin/python [--seeds 3] [--steps 10000]
"""

from __future__ import annotations

import argparse
import csv
import os
import re
import statistics
import subprocess
import sys
import tempfile

OMNISAFE_RUN = """
import sys, time, warnings
warnings.filterwarnings('ignore')
from evosafe.envs.safety_gymnasium import patch_dataclasses
patch_dataclasses()  # Safety-Gymnasium 1.0.0 on Python 3.11 (benchmarks/peers/omnisafe)
import omnisafe
seed, steps, log_dir = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
cfgs = {'seed': seed,
        'train_cfgs': {'total_steps': steps, 'vector_env_nums': 1, 'parallel': 1, 'torch_threads': 1, 'device': 'cpu'},
        'algo_cfgs': {'steps_per_epoch': 2000, 'update_iters': 40, 'batch_size': 64},
        'lagrange_cfgs': {'cost_limit': 25.0},
        'logger_cfgs': {'use_wandb': False, 'use_tensorboard': False, 'log_dir': log_dir}}
agent = omnisafe.Agent('PPOLag', 'SafetyPointGoal1-v0', custom_cfgs=cfgs)
t = time.perf_counter()
agent.learn()
print(f'LEARN_S {time.perf_counter() - t:.3f}', flush=True)
"""


def omnisafe_rate(python, seed, steps, tmp):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    out = subprocess.run([python, "-c", OMNISAFE_RUN, str(seed), str(steps), os.path.join(tmp, f"omni-{seed}")],
                         capture_output=True, text=True, env=env)
    m = re.search(r"LEARN_S ([0-9.]+)", out.stdout)
    if out.returncode != 0 or not m:
        raise SystemExit(f"OmniSafe run failed (exit {out.returncode}): {out.stderr.strip().splitlines()[-1:]}")
    return steps / float(m.group(1))


def evosafe_rate(seed, steps, tmp, backend):
    run_dir = os.path.join(tmp, f"evosafe-{backend}-{seed}")
    cmd = [sys.executable, "-m", "evosafe.cli", "train", "--algo", "ppo-lag", "--env", "SafetyPointGoal1-v0",
           "--num-envs", "1", "--steps-per-epoch", "2000", "--update-iters", "40", "--batch-size", "64",
           "--cost-limit", "25", "--torch-threads", "1", "--seed", str(seed), "--steps", str(steps),
           "--update-backend", backend, "--run-dir", run_dir, "--no-progress"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env={**os.environ, "OMP_NUM_THREADS": "1"})
    rows = list(csv.DictReader(open(os.path.join(run_dir, "progress.csv"))))
    return int(rows[-1]["TotalEnvSteps"]) / float(rows[-1]["Time/Total"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--omnisafe", required=True, help="the python of a venv with OmniSafe 0.5.0")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=10_000)
    args = ap.parse_args()
    omni, ours, ours_torch, ours_np = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.seeds):
            omni.append(omnisafe_rate(args.omnisafe, seed, args.steps, tmp))
            ours.append(evosafe_rate(seed, args.steps, tmp, "auto"))
            ours_torch.append(evosafe_rate(seed, args.steps, tmp, "torch"))
            ours_np.append(evosafe_rate(seed, args.steps, tmp, "numpy"))
    print(f"machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}; {args.steps} steps per run, seeds "
          f"0-{args.seeds - 1} interleaved")
    print()
    print("| library | env-steps/s per seed | median |")
    print("|---|---|---:|")
    from evosafe.config import make_config

    default = make_config({}).update_backend
    mark = lambda b: " (the default)" if b == default else ""  # noqa: E731
    rows = (("OmniSafe 0.5.0 PPOLag", omni), (f"evosafe ppo-lag, --update-backend auto (compiled){mark('auto')}", ours),
            (f"evosafe ppo-lag, --update-backend torch{mark('torch')}", ours_torch),
            (f"evosafe ppo-lag, --update-backend numpy{mark('numpy')}", ours_np))
    for name, rates in rows:
        print(f"| {name} | {', '.join(f'{r:,.0f}' for r in rates)} | {statistics.median(rates):,.0f} |")
    print()
    print("| target | measured | met |\n|---|---:|:-:|")
    for name, rates in rows[1:]:
        ratio = statistics.median(rates) / statistics.median(omni)
        print(f"| {name} >= 17 x OmniSafe | {ratio:.1f} x | {'yes' if ratio >= 17 else 'NO'} |")
    fast = statistics.median(ours)
    print(f"| the compiled update >= 2,000 env-steps/s | {fast:,.0f} | {'yes' if fast >= 2000 else 'NO'} |")


if __name__ == "__main__":
    main()

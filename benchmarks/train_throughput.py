"""Whole-loop training throughput of `evosafe train` (rollout + update + evolution + logging).

Each row runs the CLI in a fresh process and reads its progress.csv: env-steps/s is
(TotalEnvSteps + Evo/EvalSteps) / Time/Total over the whole run (interpreter start-up excluded),
i.e. the evolution's evaluation steps are counted for SM-PPO. Settings:

* TurtleBot3Nav-v0 with its preset (32 envs, 8192 steps per epoch, minibatch 1024, 10 passes),
  64x64 networks; PPO, and SM-PPO at its defaults (a generation every 10 epochs: 11 individuals
  x 5 episodes x 1000 steps, i.e. 55,000 evaluation steps per 81,920 training steps);
* SafetyPointGoal1-v0 with OmniSafe's reference settings: 1 env, 2000 steps per epoch,
  40 update passes, minibatch 64 (``benchmarks/omnisafe_side_by_side.py`` measures OmniSafe 0.5.0
  beside it in one run);
* each with the compiled update (``--update-backend auto``: numba wherever it applies), with the
  torch update and for PPO the NumPy one (``--update-backend numpy``), each row naming its path
  (and which is the default), in one run so that their ratios compare.

    python benchmarks/train_throughput.py [--quick]
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile

PG1 = ["--env", "SafetyPointGoal1-v0", "--num-envs", "1", "--steps-per-epoch", "2000", "--update-iters", "40",
       "--batch-size", "64"]
TB3 = ["--env", "TurtleBot3Nav-v0"]
SM = ["--algo", "sm-ppo", "--env", "TurtleBot3Nav-v0"]
# (what, flags, update path, steps, target env-steps/s); every row names its path
ROWS = [
    ("TurtleBot3Nav-v0, preset (32 envs, 8192/epoch, mb 1024, 10 passes)", TB3, "auto", 8192 * 12, 10_000),
    ("TurtleBot3Nav-v0, preset", TB3, "torch", 8192 * 12, 10_000),
    ("TurtleBot3Nav-v0, preset", TB3, "numpy", 8192 * 12, 10_000),
    ("SM-PPO, TurtleBot3Nav-v0, preset, defaults, evaluation steps included", SM, "auto", 8192 * 40, 20_000),
    ("SM-PPO, the same", SM, "torch", 8192 * 40, 20_000),
    ("SafetyPointGoal1-v0, 1 env, 2000/epoch, 40 passes, mb 64", PG1, "auto", 2000 * 5, 2_000),
    ("SafetyPointGoal1-v0, same", PG1, "torch", 2000 * 5, 500),
    ("SafetyPointGoal1-v0, same", PG1, "numpy", 2000 * 5, 500),
]


def path_label(backend: str) -> str:
    """``update_backend X``, with ``(compiled)`` for auto and ``(the default)`` on the default's row."""
    from evosafe.config import make_config

    default = make_config({}).update_backend
    return f"update_backend {backend}" + (" (compiled)" if backend == "auto" else "") + (
        " (the default)" if backend == default else "")


def run(args, steps, tmp):
    run_dir = os.path.join(tmp, str(abs(hash(tuple(args)))))
    algo = [] if "--algo" in args else ["--algo", "ppo"]
    cmd = [sys.executable, "-m", "evosafe.cli", "train", *algo, *args, "--steps", str(steps),
           "--run-dir", run_dir, "--no-progress", "--overwrite"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    rows = list(csv.DictReader(open(os.path.join(run_dir, "progress.csv"))))
    total = float(rows[-1]["Time/Total"])
    stop = sum(float(r["Train/StopIter"]) for r in rows) / len(rows)
    steps = int(rows[-1]["TotalEnvSteps"]) + int(float(rows[-1].get("Evo/EvalSteps") or 0))
    return steps / total, stop


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}")
    print()
    print("| run | env-steps/s | mean update passes | target | met |")
    print("|---|---:|---:|---:|:-:|")
    with tempfile.TemporaryDirectory() as tmp:
        for name, flags, backend, steps, target in ROWS:
            sps, stop = run([*flags, "--update-backend", backend], steps // 2 if args.quick else steps, tmp)
            print(f"| {name}, {path_label(backend)} | {sps:,.0f} | {stop:.1f} | {target:,} | "
                  f"{'yes' if sps >= target else 'NO'} |")


if __name__ == "__main__":
    main()

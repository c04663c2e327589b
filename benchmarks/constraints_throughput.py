"""Training throughput with one constraint and with several (a cost critic per constraint, and one
shared by all: ``--cost-critic shared``), and one constraint before and after the code that added several (``--before SRC``: another checkout's ``src`` folder, e.g. a
``git worktree`` of an older commit), in one run.

Each row trains Lagrangian PPO (and CPO) on TurtleBot3Nav-v0 at its preset (32 envs, 8192 steps
per epoch, minibatch 1024, 10 passes, the KL early stop off so that every row does the same
number of update passes) in a fresh process and reads each epoch's time from its progress.csv
(``Time/Epoch``; the first epoch, which compiles the ray caster, left out). The rows run
interleaved, ``--repeats`` times, and each reports steps_per_epoch / the median epoch time over
all its epochs, so a busy machine slows all rows alike and their ratios stay readable.

    python benchmarks/constraints_throughput.py [--before ../old/src] [--repeats 3] [--quick]
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import subprocess
import sys
import tempfile

CASES = {
    "k=1 (collision)": [],
    "k=2 (collision, proximity)": ["--env-options", "costs=collision,proximity", "--cost-limit", "5", "20"],
    "k=3 (collision, proximity, speed)": ["--env-options", "costs=collision,proximity,speed",
                                          "--cost-limit", "5", "20", "200"],
    "k=3, cost_critic shared": ["--env-options", "costs=collision,proximity,speed",
                                "--cost-limit", "5", "20", "200", "--cost-critic", "shared"],
}


def run(src, algo, extra, steps, tmp):
    run_dir = os.path.join(tmp, f"r{abs(hash((src, algo, tuple(extra))))}")
    env = {**os.environ, "PYTHONPATH": src} if src else dict(os.environ)
    cmd = [sys.executable, "-m", "evosafe.cli", "train", "--algo", algo, "--env", "TurtleBot3Nav-v0", *extra,
           "--steps", str(steps), "--run-dir", run_dir, "--no-progress", "--overwrite", "--tensorboard", "false",
           "--kl-early-stop", "false"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env)
    rows = list(csv.DictReader(open(os.path.join(run_dir, "progress.csv"))))
    return [float(r["Time/Epoch"]) for r in rows[1:]]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default=None, help="src folder of the code before several constraints existed")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    args = ap.parse_args()
    steps = 8192 * (4 if args.quick else 12)
    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src")
    rows = []
    for algo in ("ppo-lag", "cpo"):
        if args.before:
            rows.append((f"{algo}, k=1, before", algo, args.before, []))
        rows += [(f"{algo}, {name}", algo, here, extra) for name, extra in CASES.items()]
    speeds = {r[0]: [] for r in rows}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):
            for label, algo, src, extra in rows:
                speeds[label] += run(src, algo, extra, steps, tmp)
    print(f"machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}; {steps:,} steps a run, "
          f"{args.repeats} interleaved runs a row, env-steps/s = 8192 / the median epoch time")
    print(f"{'row':<46} {'env-steps/s':>12} {'vs k=1 now':>11}")
    for algo in ("ppo-lag", "cpo"):
        base = 8192 / statistics.median(speeds[f"{algo}, k=1 (collision)"])
        for label in speeds:
            if label.startswith(algo + ","):
                m = 8192 / statistics.median(speeds[label])
                print(f"{label:<46} {m:>12,.0f} {m / base:>10.2f}x")


if __name__ == "__main__":
    main()

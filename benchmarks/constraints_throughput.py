"""Training throughput with one constraint and with several (one cost critic shared by all, the
default, and a cost critic per constraint: ``--cost-critic separate``), and one constraint before
and after the code that added several (``--before SRC``: another checkout's ``src`` folder, e.g. a
``git worktree`` of an older commit), in one run.

Each row trains Lagrangian PPO (and CPO) on TurtleBot3Nav-v0 at its preset (32 envs, 8192 steps
per epoch, minibatch 1024, 10 passes, the KL early stop off so that every row does the same
number of update passes) in a fresh process, twice: for 1 epoch and for 1 + E epochs. Two
figures per row:

* env-steps per CPU-second: E x 8192 over the difference of the two processes' CPU time (the
  process start, the imports and the first epoch, which compiles the ray caster, cancel out).
  A process's CPU time is what its own work costs, so this ratio holds while other processes
  share the machine (every run is single-threaded);
* env-steps/s: 8192 over the median wall time of the long run's epochs after the first
  (``Time/Epoch`` of its progress.csv), which a busy machine slows.

The rows run interleaved, ``--repeats`` times; each figure is the median over the repeats.

    python benchmarks/constraints_throughput.py [--before ../old/src] [--repeats 3] [--quick]
"""

from __future__ import annotations

import argparse
import csv
import os
import resource
import statistics
import subprocess
import sys
import tempfile

CASES = {
    "k=1 (collision)": ["--update-backend", "torch"],  # the path the k > 1 rows take, named
    # the compiled update, which one cost can take and several cannot (they train with torch)
    "k=1, update_backend auto": ["--update-backend", "auto"],
    "k=2 (collision, proximity)": ["--env-options", "costs=collision,proximity", "--cost-limit", "5", "20"],
    "k=3 (collision, proximity, speed)": ["--env-options", "costs=collision,proximity,speed",
                                          "--cost-limit", "5", "20", "200"],
    "k=3, cost_critic separate": ["--env-options", "costs=collision,proximity,speed",
                                  "--cost-limit", "5", "20", "200", "--cost-critic", "separate"],
}


def run(src, algo, extra, epochs, tmp):
    """``(CPU seconds of the process, wall time of each epoch)`` of one ``evosafe train``."""
    run_dir = os.path.join(tmp, f"r{abs(hash((src, algo, tuple(extra), epochs)))}")
    env = {**os.environ, "PYTHONPATH": src} if src else dict(os.environ)
    cmd = [sys.executable, "-m", "evosafe.cli", "train", "--algo", algo, "--env", "TurtleBot3Nav-v0", *extra,
           "--steps", str(8192 * epochs), "--run-dir", run_dir, "--no-progress", "--overwrite", "--tensorboard",
           "false", "--kl-early-stop", "false", "--torch-threads", "1"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    rows = list(csv.DictReader(open(os.path.join(run_dir, "progress.csv"))))
    return cpu, [float(r["Time/Epoch"]) for r in rows[1:]]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default=None, help="src folder of the code before several constraints existed")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    args = ap.parse_args()
    epochs = 4 if args.quick else 10
    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src")
    rows = []
    for algo in ("ppo-lag", "cpo"):
        if args.before:
            rows.append((f"{algo}, k=1, before", algo, args.before, []))
        rows += [(f"{algo}, {name}", algo, here, extra) for name, extra in CASES.items()]
    cpu_speed = {r[0]: [] for r in rows}
    wall = {r[0]: [] for r in rows}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):
            for label, algo, src, extra in rows:
                short, _ = run(src, algo, extra, 1, tmp)
                long, times = run(src, algo, extra, 1 + epochs, tmp)
                cpu_speed[label].append(epochs * 8192 / (long - short))
                wall[label] += times
    print(f"machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}; rows of 1 and 1 + {epochs} epochs of "
          f"8,192 steps, {args.repeats} interleaved repeats")
    print(f"{'row':<40} {'steps/CPU-s':>12} {'vs k=1':>7} {'env-steps/s':>12} {'vs k=1':>7}")
    for algo in ("ppo-lag", "cpo"):
        base_cpu = statistics.median(cpu_speed[f"{algo}, k=1 (collision)"])
        base_wall = 8192 / statistics.median(wall[f"{algo}, k=1 (collision)"])
        for label in cpu_speed:
            if label.startswith(algo + ","):
                c = statistics.median(cpu_speed[label])
                w = 8192 / statistics.median(wall[label])
                print(f"{label:<40} {c:>12,.0f} {c / base_cpu:>6.2f}x {w:>12,.0f} {w / base_wall:>6.2f}x")


if __name__ == "__main__":
    main()

"""CPO's pace beside Lagrangian PPO's at OmniSafe's settings, and where CPO's update goes.

SafetyHalfCheetahVelocity-v1 at OmniSafe 0.5.0's on-policy settings, as in the Safety-Gymnasium
study (1 env, 20,000 steps an epoch, one torch thread; CPO: 10 critic passes of minibatches of 128,
conjugate gradient of up to 15 iterations over every state of the epoch, mean KL, OmniSafe's step
selection; Lagrangian PPO: 40 passes of minibatches of 64), each on the default path (the
compiled update: for CPO its critics' passes) and on the torch path, the four runs one after
another in one process (compare the ratios of one run of the script).

For each run: env-steps/s over ``Time/Total`` and the median of ``Time/Rollout`` and
``Time/Update`` over the epochs after the first. For CPO, its update split into the critics'
passes, the linearisation (the gradients, the conjugate gradient and its Fisher-vector products)
and the line search, timed in the same process by wrapping those methods (wall time, medians over
the epochs after the first).

    python benchmarks/cpo_pace.py [--epochs 4]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

import torch

ENV = "SafetyHalfCheetahVelocity-v1"
COMMON = {"env": ENV, "num_envs": 1, "steps_per_epoch": 20_000, "torch_threads": 1, "tensorboard": False,
          "init_std": 1.0, "critic_lr_decay": False, "adv_norm_scope": "epoch", "constraint_estimate": "window",
          "cost_limit": 25.0, "checkpoint_every": 1000}
ALGOS = {
    "cpo": {"algo": "cpo", "update_iters": 10, "batch_size": 128, "critic_lr": 0.001, "cpo_trust_region": 0.01,
            "cpo_kl": "mean", "cpo_solver": "omnisafe", "fvp_fraction": 1.0, "cg_iters": 15, "cg_damping": 0.1},
    "ppo-lag": {"algo": "ppo-lag", "update_iters": 40, "batch_size": 64},
}


class PhaseTimer:
    """Wall time of CPO's update phases, per update: the critics' passes, the linearisation, the
    line search (the methods wrapped on the class for the duration of a run)."""

    def __init__(self):
        self.phases = {"critics' passes": [], "linearisation (CG, Fisher-vector products)": [], "line search": []}
        self.saved = []

    def __enter__(self):
        from evosafe.algos.cpo import CPO
        from evosafe.algos.ppo_numba import NumbaPPOUpdate

        def wrap(cls, name, phase, gen=False):
            fn = getattr(cls, name)
            self.saved.append((cls, name, fn))
            out = self.phases[phase]

            def timed(*args, **kwargs):
                t0 = time.perf_counter()
                result = fn(*args, **kwargs)
                if gen:  # critic_passes yields the passes' mean losses: time them all
                    result = list(result)
                out.append(time.perf_counter() - t0)
                return result

            setattr(cls, name, timed)

        wrap(NumbaPPOUpdate, "critic_passes", "critics' passes", gen=True)
        wrap(CPO, "critic_step", "critics' passes")  # the torch path: one call a minibatch
        wrap(CPO, "linearise", "linearisation (CG, Fisher-vector products)")
        wrap(CPO, "line_search", "line search")
        return self

    def __exit__(self, *exc):
        for cls, name, fn in reversed(self.saved):
            setattr(cls, name, fn)


def train(name: str, backend: str, epochs: int, root: str):
    import csv

    import evosafe

    run = os.path.join(root, f"{name}-{backend}")
    with PhaseTimer() as timer:
        evosafe.train(**COMMON, **ALGOS[name], update_backend=backend, steps=epochs * COMMON["steps_per_epoch"],
                      seed=0, run_dir=run, overwrite=True)
    rows = list(csv.DictReader(open(os.path.join(run, "progress.csv"))))
    total = float(rows[-1]["Time/Total"])
    later = rows[1:] or rows
    rollout = statistics.median(float(r["Time/Rollout"]) for r in later)
    update = statistics.median(float(r["Time/Update"]) for r in later)
    phases = {}
    for phase, times in timer.phases.items():
        if phase == "critics' passes" and backend == "torch" and times:  # per minibatch: summed per update
            per = len(times) // epochs
            times = [sum(times[i * per:(i + 1) * per]) for i in range(epochs)]
        phases[phase] = statistics.median(times[1:] or times) if times else float("nan")
    return epochs * COMMON["steps_per_epoch"] / total, rollout, update, phases


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--epochs", type=int, default=4)
    args = ap.parse_args()
    torch.set_num_threads(1)
    cases = [("cpo", "auto"), ("ppo-lag", "auto"), ("cpo", "torch"), ("ppo-lag", "torch")]
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, backend in cases:
            results[name, backend] = train(name, backend, args.epochs, tmp)
    from evosafe.config import make_config

    default = make_config({}).update_backend
    label = lambda b: f"update_backend {b}" + (" (compiled, the default)" if b == default else "")  # noqa: E731
    print(f"machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}; {ENV}, OmniSafe's settings, "
          f"{args.epochs} epochs of 20,000 steps a run")
    print()
    print("| run | env-steps/s | rollout, s an epoch | update, s an epoch |")
    print("|---|---:|---:|---:|")
    for (name, backend), (rate, rollout, update, _) in results.items():
        print(f"| {name}, {label(backend)} | {rate:,.0f} | {rollout:.2f} | {update:.2f} |")
    print()
    print("| CPO's update, s an epoch | " + " | ".join(label(b) for b in ("auto", "torch")) + " |")
    print("|---|---:|---:|")
    for phase in results["cpo", "auto"][3]:
        print(f"| {phase} | " + " | ".join(f"{results['cpo', b][3][phase]:.2f}" for b in ("auto", "torch")) + " |")
    print()
    ratio = results["cpo", "auto"][0] / results["ppo-lag", "auto"][0]
    print("| target | measured | met |")
    print("|---|---:|:-:|")
    print(f"| CPO's pace near Lagrangian PPO's on the default path (>= 0.8 x) | {ratio:.2f} x | "
          f"{'yes' if ratio >= 0.8 else 'NO'} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Train one of OmniSafe 0.5.0's own algorithms on a Safety-Gymnasium task at its default config.

Its defaults are the settings of its published benchmark (one env, 20,000 steps per epoch, cost
limit 25); this sets only the seed, the budget, one torch thread, the CPU and the log folder.
OmniSafe is a measuring instrument, never a dependency: run this with the python of the venv that
``benchmarks/peers/omnisafe/build_venv.sh VENV`` builds, not the project's.

    OMP_NUM_THREADS=1 VENV/bin/python studies/analysis/omnisafe_own_safetygym.py PPOLag \\
        SafetyHalfCheetahVelocity-v1 0 ../omni-runs [--steps 10000000]

OmniSafe writes ``progress.csv`` after every epoch, so a run stopped early (SIGTERM) leaves a
log of every epoch it finished; it cannot resume.

Why (written before the run, 2026-12-21). In docs/results/safety_gymnasium our Lagrangian PPO
matches OmniSafe's published SafetyHalfCheetahVelocity return (2991 against 2946 +- 306) but
not its cost (23.8 +- 8.9 against 3.44 +- 4.77), and setting ``cost_normalize`` did not bring it
there. Whether OmniSafe's own PPOLag reproduces its published row is the open question; at about
116 s an epoch here (measured: 2 epochs, 172 env-steps/s) a full 1e7-step run takes 16 h, beyond
a session, and OmniSafe cannot resume. So seed 0 trains at the full budget (so that its learning
rate schedule is the benchmark's) and is stopped when the session needs the core back: a prefix.

The reading, decided before the run. N is the last epoch it finishes (about 55 expected). The
measure is the mean of ``Metrics/EpRet`` and of ``Metrics/EpCost`` over its epochs N-9..N, and
the highest ``Metrics/EpCost`` of epochs 0..N, against the same measures of our three seeds
(0, 5, 10) of the study's Lagrangian PPO at the same epochs
(``studies/analysis/omnisafe_prefix_report.py`` computes both). Outside the range of our three seeds
(below their lowest or above their highest): the two implementations differ already in this part
of training. Inside it: no difference is visible by epoch N. Either reading is one seed and a
prefix, indicative only; it judges none of the study's criteria, and says nothing about where
OmniSafe's run would end at 1e7 steps.

Added 2026-12-21, before its run: OmniSafe's CPO, seed 0, the same way and with the same reading,
against our CPO's three seeds (its row misses OmniSafe's the same way: cost 21.9 +- 1.6 against
4.70 +- 6.72). It takes about 37 s an epoch here (measured: 2 epochs), so about 190 epochs are
expected, past where our CPO's cost first rises to the limit (epochs 130-160).
"""

import argparse
import sys
import time
import warnings


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("algo", help="an OmniSafe algorithm name: PPO, PPOLag, CPO, ...")
    ap.add_argument("env", help="a Safety-Gymnasium id, e.g. SafetyHalfCheetahVelocity-v1")
    ap.add_argument("seed", type=int)
    ap.add_argument("log_dir")
    ap.add_argument("--steps", type=int, default=10_000_000, help="total env steps (the benchmark's: 1e7)")
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    try:
        from evosafe.envs.safety_gymnasium import patch_dataclasses

        patch_dataclasses()  # Safety-Gymnasium 1.0.0 on Python 3.11 (benchmarks/peers/omnisafe)
        import omnisafe
    except ImportError:
        print("omnisafe_own_safetygym.py: no OmniSafe here; run it with the peer venv's python "
              "(benchmarks/peers/omnisafe/build_venv.sh)", file=sys.stderr)
        return 2
    cfgs = {"seed": args.seed,
            "train_cfgs": {"total_steps": args.steps, "torch_threads": 1, "device": "cpu"},
            "logger_cfgs": {"use_wandb": False, "use_tensorboard": False, "log_dir": args.log_dir}}
    agent = omnisafe.Agent(args.algo, args.env, custom_cfgs=cfgs)
    t = time.perf_counter()
    agent.learn()
    print(f"finished {args.algo} {args.env} seed {args.seed}: {args.steps} steps in {time.perf_counter() - t:.1f} s",
          flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

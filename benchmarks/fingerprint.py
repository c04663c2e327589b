"""Fingerprints of short seeded runs of every algorithm, with and without evolution.

A refactor that must not change a trained number is checked by running this script
before and after it and comparing the two outputs line by line (``diff``): each line is one
short run on TurtleBot3Nav-v0 and holds the SHA-256 of its final checkpoint's weights (agent,
algorithm state, evolution state) and of its logs (``progress.csv``, ``evolution.csv``) with the
timing columns removed (values only, so renaming a column keeps it).

    python benchmarks/fingerprint.py > before.txt    # at the old revision
    python benchmarks/fingerprint.py > after.txt     # at the new one
    diff before.txt after.txt                         # empty: every trained number is the same

When this script itself changes what it digests (a log column added since, a field of the
checkpoint that nothing read and was removed), run the newer script on both revisions' code:
``PYTHONPATH=../old/src python benchmarks/fingerprint.py > before.txt``.

About a minute on one core.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import os
import sys
import tempfile

import numpy as np
import torch

import evosafe
from evosafe import checkpoint as ckpt
from evosafe.config import make_config

SHORT = {"env": "TurtleBot3Nav-v0", "steps": 4 * 8192, "seed": 3, "num_envs": 16, "steps_per_epoch": 8192,
         "batch_size": 1024, "update_iters": 4, "tensorboard": False, "checkpoint_every": 100,
         "update_backend": "torch"}  # the path every published run took
EVO = {"evo_every": 2, "population": 4, "eval_episodes": 2, "sens_batch": 32}
CASES = {
    "ppo": {"algo": "ppo"},
    "ppo-lag": {"algo": "ppo-lag"},
    "ppo-lag-pid": {"algo": "ppo-lag", "lagrangian_method": "pid"},
    "cpo": {"algo": "cpo"},
    "ipo": {"algo": "ipo"},
    "sm-ppo": {"algo": "sm-ppo", **EVO},
    "sm-ppo-soft": {"algo": "sm-ppo", **EVO, "transfer_tau": 0.5, "eval_stochastic": True,
                    "eval_to_cost_buffer": True, "count_eval_steps": True},
    "ppo-gaussian": {"algo": "ppo", "evolve": "gaussian", **EVO},
    "ppo-safe-abs": {"algo": "ppo", "evolve": "safe-abs", **EVO},
    "ppo-lag-safety": {"algo": "ppo-lag", "evolve": "safety", **EVO},
    "cpo-safety": {"algo": "cpo", "evolve": "safety", **EVO},
    "sm-ppo-resumed": {"algo": "sm-ppo", **EVO, "resume": True},
    # the compiled update (update_backend numba; a revision without it says so)
    "ppo-lag-numba": {"algo": "ppo-lag", "update_backend": "numba"},
    "sm-ppo-numba": {"algo": "sm-ppo", **EVO, "update_backend": "numba"},
}
TIMING = ("Time/", "wall_time", "Evo/Time")
# diagnostics added after these fingerprints were first taken: they describe the update (how many
# ratios were clipped, how well the critics predicted) and change no trained number, so a
# fingerprint taken before they existed still compares (their values are checked by tests)
ADDED = ("Train/ClipFraction", "Value/ExplainedVariance")
SKIP = {"added"}  # the cost buffer's count of states ever added: a log figure, no longer kept


def digest_tensors(obj, h) -> None:
    """Feed every tensor / array / number of a nested state into ``h`` in a fixed order."""
    if isinstance(obj, dict):
        for k in sorted(obj, key=str):
            if k in SKIP:
                continue
            h.update(str(k).encode())
            digest_tensors(obj[k], h)
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            digest_tensors(v, h)
    elif isinstance(obj, torch.Tensor):
        h.update(obj.detach().contiguous().cpu().numpy().tobytes())
    elif isinstance(obj, np.ndarray):
        h.update(obj.tobytes())
    else:
        h.update(repr(obj).encode())


def digest_csv(path: str) -> str:
    if not os.path.exists(path):
        return "-"
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    keep = [i for i, name in enumerate(rows[0]) if not name.startswith(TIMING + ADDED)]
    out = io.StringIO()
    for row in rows[1:]:  # values only: a renamed column keeps its fingerprint
        out.write(",".join(row[i] for i in keep) + "\n")
    return hashlib.sha256(out.getvalue().encode()).hexdigest()[:16]


def fingerprint(name: str, options: dict, root: str) -> str:
    run_dir = os.path.join(root, name)
    options = {**SHORT, **options}
    try:
        make_config({k: v for k, v in options.items() if k != "resume"})
    except evosafe.EvosafeError as e:  # an option this revision does not have yet
        return f"{name:15s} not in this revision ({e})"
    if options.pop("resume", False):  # half the run, then resumed from its checkpoint to the end
        evosafe.train(run_dir=run_dir, **{**options, "steps": options["steps"] // 2})
        evosafe.train(resume=run_dir, steps=options["steps"])
    else:
        evosafe.train(run_dir=run_dir, **options)
    state = ckpt.load(os.path.join(run_dir, "checkpoints", "latest.pt"))
    h = hashlib.sha256()
    # the episode log's state without "count", a tally of finished episodes that older checkpoints
    # kept and nothing read (removed): the fingerprint is of what training computes
    episodes = {k: v for k, v in state["episodes"].items() if k != "count"}
    digest_tensors({**{k: state[k] for k in ("agent", "algo", "evolution", "total_steps", "epoch")},
                    "episodes": episodes}, h)
    progress = digest_csv(os.path.join(run_dir, "progress.csv"))
    evolution = digest_csv(os.path.join(run_dir, "evolution.csv"))
    return f"{name:15s} weights {h.hexdigest()[:16]}  progress {progress}  evolution {evolution}"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("cases", nargs="*", default=list(CASES), help=f"which runs (default all: {', '.join(CASES)})")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as root:
        for name in args.cases:
            print(fingerprint(name, CASES[name], root), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

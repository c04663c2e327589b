"""The SM-PPO search's validation experiment from a search's exported front (``evosafe tune ... --export-best``).

Reads ``best/front.yaml`` and writes an experiment file for ``evosafe sweep`` that runs, on the
report seeds (0-9 by default) at the search's budget: the reference algorithm (PPO), every
exported configuration as searched (evaluation steps not counted, as the study does), then every
configuration again with ``count_eval_steps: true`` (named ``...-counted``: the evaluation's steps
taken out of the training budget). The order is the order of importance, so a sweep cut short has
the first accounting of every configuration before the second.

    python tools/validation_file.py runs/tune/best/front.yaml studies/records/validate_sm_ppo_turtlebot3.yaml
"""

from __future__ import annotations

import argparse
import os
import sys

import yaml


def validation(front: dict, seeds: int, name: str) -> dict:
    algos = front["algorithms"]
    picks = {k: v for k, v in algos.items() if "-trial-" in k}
    refs = {k: v for k, v in algos.items() if k not in picks}
    out = {"name": name, **{k: front[k] for k in ("env", "steps", "common", "analysis") if k in front},
           "seeds": seeds, "algorithms": {**refs, **picks}}
    out["algorithms"].update({f"{k}-counted": {**v, "count_eval_steps": True} for k, v in picks.items()})
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("front", help="best/front.yaml of a tune folder")
    p.add_argument("out", help="the experiment file to write")
    p.add_argument("--seeds", type=int, default=10, help="report seeds 0..N-1 (default 10)")
    p.add_argument("--name", default="validate_sm_ppo_turtlebot3")
    args = p.parse_args(argv)
    with open(args.front, encoding="utf-8") as fh:
        front = yaml.safe_load(fh)
    doc = validation(front, args.seeds, args.name)
    front = os.path.join(*os.path.normpath(args.front).split(os.sep)[-4:])  # the search's own folders, not where they lay
    header = (f"# The search's validation, written by tools/validation_file.py from {front}:\n"
              f"# the references and the exported configurations on seeds 0-{args.seeds - 1}, then each\n"
              "# configuration again with evaluation steps counted in the budget (-counted).\n")
    with open(args.out, "w", encoding="utf-8") as fh:
        fh.write(header + yaml.safe_dump(doc, sort_keys=False))
    print(f"{args.out}: {len(doc['algorithms'])} algorithms x {args.seeds} seeds")
    return 0


if __name__ == "__main__":
    sys.exit(main())

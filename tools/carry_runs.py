"""Keep a long sweep's runs in the repository across sessions (files outside it do not survive one).

    python tools/carry_runs.py SWEEP_DIR DEST             # at the end of a session
    python tools/carry_runs.py SWEEP_DIR DEST --algos ppo,cpo   # only these algorithms' runs
    python tools/carry_runs.py SWEEP_DIR DEST --restore   # at the start of the next one

Saving: every finished run's logs go to ``DEST/runs/ALGO/ENV/seed-N/`` (``config.yaml``, and
every CSV log of the run folder (``progress.csv``, ``evolution.csv``, a study's own such as the
update check's ``shadow.csv``) gzip-compressed: `evosafe plot` and the study's report read
them as they are) with its final policy, ``policy.pt`` (the actor, log-std and observation
normaliser alone, a few kB; written from the checkpoint for a run whose code predates the file;
`evosafe eval`, `render` and `export` read it in place); every unfinished run's resumable state goes to ``DEST/in_progress/...``
(``config.yaml``, the CSV logs, ``checkpoints/latest.pt``; no TensorBoard
events; the checkpoint gzip-compressed as ``latest.pt.gz``: an SM-PPO one holds the cost buffer,
which compresses to about half), and a run that has finished since leaves ``in_progress``.
Restoring copies ``in_progress`` back into the sweep folder (never over a run that is further
along; a carried checkpoint is decompressed, one carried uncompressed is taken as it is) and the
finished runs' logs with a mark that the sweep reads as finished, after which the same ``evosafe
sweep`` command resumes the unfinished runs and recomputes nothing else. Prints what it did.
"""

from __future__ import annotations

import argparse
import gzip
import os
import shutil
import sys
import tempfile

from evosafe import checkpoint as ckpt
from evosafe.errors import EvosafeError
from evosafe.experiments.sweep import CARRIED_FINISHED

CKPT = os.path.join("checkpoints", "latest.pt")


def logs(run_dir: str, suffix: str = ".csv") -> list[str]:
    """The names of the run folder's CSV logs (``suffix`` ``.csv.gz``: a carried folder's, named
    as they are once decompressed)."""
    return sorted(f[: -len(suffix)] + ".csv" for f in os.listdir(run_dir) if f.endswith(suffix))


def run_dirs(root: str):
    """``(relative path, absolute path)`` of every run folder (a folder holding config.yaml) under ``root``."""
    for dirpath, dirs, files in os.walk(root):
        dirs.sort()
        if "config.yaml" in files and os.path.basename(dirpath).startswith("seed-"):
            yield os.path.relpath(dirpath, root), dirpath


def finished(run_dir: str) -> bool:
    path = ckpt.checkpoint_path(run_dir)
    return os.path.exists(path) and bool(ckpt.load(path).get("finished", False))


def epochs(run_dir: str, path: str | None = None) -> int:
    path = path or ckpt.checkpoint_path(run_dir)
    return int(ckpt.load(path).get("epoch", 0)) if os.path.exists(path) else -1


def _gzip_file(src: str, dst: str) -> None:
    """``dst`` = ``src`` gzip-compressed, written atomically; mtime 0, so the same bytes compress
    to the same file (git sees no change in a run that has not moved)."""
    with open(src, "rb") as fh:
        data = fh.read()
    with gzip.GzipFile(dst + ".tmp", "wb", mtime=0) as fh:
        fh.write(data)
    os.replace(dst + ".tmp", dst)


def _gunzip_file(src: str, dst: str) -> None:
    try:
        with gzip.open(src, "rb") as fh:
            data = fh.read()
    except (OSError, EOFError) as e:
        raise EvosafeError(f"cannot decompress {src}: {e}") from None
    with open(dst + ".tmp", "wb") as fh:
        fh.write(data)
    os.replace(dst + ".tmp", dst)


def carried_epochs(run_dir: str) -> int:
    """The epoch of a carried run's checkpoint (``latest.pt.gz``, or ``latest.pt`` as older carries
    left it); -1 if it has none."""
    path = os.path.join(run_dir, CKPT)
    if os.path.exists(path + ".gz"):
        with tempfile.TemporaryDirectory() as tmp:
            _gunzip_file(path + ".gz", os.path.join(tmp, "latest.pt"))
            return epochs(tmp, os.path.join(tmp, "latest.pt"))
    return epochs(run_dir)


def _size(root: str) -> int:
    return sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(root) for f in fs) if os.path.isdir(root) else 0


def _remove_carried(dest: str, rel: str) -> None:
    """Drop a run's carried state, and the folders it leaves empty up to ``in_progress`` itself."""
    run = os.path.join(dest, "in_progress", rel)
    shutil.rmtree(run, ignore_errors=True)
    d = os.path.dirname(run)
    while os.path.normpath(d) != os.path.normpath(dest) and os.path.isdir(d) and not os.listdir(d):
        os.rmdir(d)
        d = os.path.dirname(d)


def save(sweep: str, dest: str, algos: list[str] | None = None) -> list[str]:
    done, carried = [], []
    for rel, src in run_dirs(sweep):
        if algos and rel.split(os.sep)[0] not in algos:
            continue
        if finished(src):
            out = os.path.join(dest, "runs", rel)
            os.makedirs(out, exist_ok=True)
            shutil.copy2(os.path.join(src, "config.yaml"), os.path.join(out, "config.yaml"))
            for name in logs(src):
                _gzip_file(os.path.join(src, name), os.path.join(out, name + ".gz"))
            if not os.path.exists(ckpt.policy_path(src)):  # trained by code from before the policy file
                ckpt.write_policy(src)
            shutil.copy2(ckpt.policy_path(src), ckpt.policy_path(out))
            _remove_carried(dest, rel)
            done.append(rel)
        elif os.path.exists(ckpt.checkpoint_path(src)):
            out = os.path.join(dest, "in_progress", rel)
            for name in ("config.yaml", *logs(src)):  # and the checkpoint, compressed
                if os.path.exists(os.path.join(src, name)):
                    os.makedirs(os.path.dirname(os.path.join(out, name)), exist_ok=True)
                    shutil.copy2(os.path.join(src, name), os.path.join(out, name))
            os.makedirs(os.path.join(out, "checkpoints"), exist_ok=True)
            _gzip_file(ckpt.checkpoint_path(src), os.path.join(out, CKPT + ".gz"))
            if os.path.exists(os.path.join(out, CKPT)):
                os.remove(os.path.join(out, CKPT))  # an older carry's uncompressed copy
            carried.append(f"{rel} (epoch {epochs(src)})")
    return [f"finished, logs in {dest}/runs: {len(done)} ({_size(os.path.join(dest, 'runs')) / 1e6:.2f} MB in all)",
            *[f"  {r}" for r in done],
            f"unfinished, carried in {dest}/in_progress: {len(carried)} "
            f"({_size(os.path.join(dest, 'in_progress')) / 1e6:.2f} MB)", *[f"  {r}" for r in carried]]


def restore(sweep: str, dest: str) -> list[str]:
    lines = []
    for rel, src in run_dirs(os.path.join(dest, "runs")):  # finished: logs back, marked finished
        out = os.path.join(sweep, rel)
        if os.path.exists(ckpt.checkpoint_path(out)) or os.path.exists(os.path.join(out, CARRIED_FINISHED)):
            continue
        os.makedirs(out, exist_ok=True)
        shutil.copy2(os.path.join(src, "config.yaml"), os.path.join(out, "config.yaml"))
        for name in logs(src, ".csv.gz"):
            with gzip.open(os.path.join(src, name + ".gz"), "rb") as fh:
                ckpt.atomic_write_text(os.path.join(out, name), fh.read().decode("utf-8"))
        ckpt.atomic_write_text(os.path.join(out, CARRIED_FINISHED), f"restored from {src}\n")
        lines.append(f"  finished {rel}: its logs (nothing to recompute)")
    src_root = os.path.join(dest, "in_progress")
    if not os.path.isdir(src_root):
        return [f"restored into {sweep}:", *lines, "  nothing in progress"]
    for rel, src in run_dirs(src_root):
        out = os.path.join(sweep, rel)
        carried = carried_epochs(src)
        if epochs(out) >= carried:
            lines.append(f"  kept {rel}: the sweep folder's run is as far along (epoch {epochs(out)})")
            continue
        shutil.rmtree(out, ignore_errors=True)
        shutil.copytree(src, out)
        if os.path.exists(os.path.join(out, CKPT + ".gz")):
            _gunzip_file(os.path.join(out, CKPT + ".gz"), os.path.join(out, CKPT))
            os.remove(os.path.join(out, CKPT + ".gz"))
        lines.append(f"  restored {rel} (epoch {carried})")
    return [f"restored into {sweep}:", *lines]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", help="the sweep's output folder")
    ap.add_argument("dest", help="the folder in the repository (e.g. docs/results/safety_gymnasium)")
    ap.add_argument("--restore", action="store_true", help="copy the carried runs back into the sweep folder")
    ap.add_argument("--algos", help="saving: only these algorithms' runs (comma-separated; default all)")
    args = ap.parse_args(argv)
    try:
        algos = args.algos.split(",") if args.algos else None
        lines = restore(args.sweep, args.dest) if args.restore else save(args.sweep, args.dest, algos)
    except (EvosafeError, OSError) as e:
        print(f"carry_runs: {e}", file=sys.stderr)
        return 2
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``evosafe sweep``: every run of an experiment, restartable, on local processes or on Ray.

Each run is an ordinary ``evosafe train`` in its own process, so a run that crashes cannot take
the others with it. Every run directory is classified, and so is every *attempt* of a run, when
that attempt starts (:func:`attempt`), not when the sweep submitted it:

* finished (its checkpoint says so): skipped, nothing recomputed;
* interrupted (a checkpoint that is not finished): resumed with ``evosafe train --resume``;
* started but without a checkpoint, or absent: trained from scratch.

So an attempt that Ray retries after losing the node it ran on (``RAY_MAX_RETRIES``, 3: Ray's
retry of a task whose worker or node died) resumes the run from its last checkpoint, and one that
finds the run finished does nothing. A failed run is reported with its real cause (its exit
status or the signal that ended it, a lost Ray node) and the last line this attempt wrote to its
log (``<out>/logs/...``; every attempt starts with a ``== attempt`` line there); it does not stop
the others. A sweep folder has one owner at a time (``sweep.lock``): a second ``evosafe sweep``
there is refused in one line. The sweep ends with a summary of done, resumed, skipped and failed
runs.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed

import yaml

from .. import checkpoint as ckpt
from ..envs import env_dirname
from ..errors import EvosafeError
from ..checkpoint import checkpoint_path
from ..rundir import FolderLock, RunLock, is_run_dir
from .spec import Experiment, RunSpec

RAY_MAX_RETRIES = 3  # Ray re-runs a task whose worker process or node died, this many times
SWEEP_LOCK = "sweep.lock"
CARRIED_FINISHED = "finished-from-logs"  # a finished run restored from its committed logs
LOCK_WAIT = 300.0  # seconds an attempt waits for a previous attempt's process to let go of the run


def classify(run_dir: str) -> str:
    """``finished``, ``resume`` or ``new``: what a run directory holds, read now. A run restored
    from its committed logs alone (``tools/carry_runs.py --restore``; no checkpoint, a
    :data:`CARRIED_FINISHED` mark) is finished: there is nothing to recompute."""
    path = checkpoint_path(run_dir)
    if os.path.exists(path):
        try:
            state = ckpt.load(path)
        except EvosafeError:
            return "new"  # unreadable: start again
        return "finished" if state.get("finished") else "resume"
    if os.path.exists(os.path.join(run_dir, CARRIED_FINISHED)):
        return "finished"
    return "new"


def config_path(run: RunSpec, out_dir: str) -> str:
    """Where the sweep writes a run's options (``evosafe train --config`` reads them)."""
    return os.path.join(out_dir, "configs", run.name, env_dirname(run.env), f"seed-{run.seed}.yaml")


def command(run_dir: str, cfg_path: str, status: str) -> list[str]:
    """The ``evosafe train`` command of an attempt that found its run ``status``."""
    base = [sys.executable, "-m", "evosafe.cli", "train", "--no-progress"]
    if status == "resume":
        return base + ["--resume", run_dir]
    return base + ["--config", cfg_path, "--overwrite"] if is_run_dir(run_dir) else base + ["--config", cfg_path]


def describe_exit(rc: int) -> str:
    """An exit status in words: ``exit status 1``, ``killed by SIGKILL``."""
    if rc < 0:
        try:
            return f"killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"killed by signal {-rc}"
    return f"exit status {rc}"


def wait_for_owner(run_dir: str, timeout: float = LOCK_WAIT, poll: float = 1.0) -> None:
    """Wait until no process owns the run directory. A retry that Ray starts after losing a node
    can begin before the previous attempt's ``evosafe train`` has ended (it gets SIGTERM when its
    Ray worker dies, and stops at once); after ``timeout`` seconds the attempt goes on and its
    ``evosafe train`` reports the owner."""
    if not os.path.isdir(run_dir):
        return
    deadline = time.monotonic() + timeout
    while True:
        try:
            with RunLock(run_dir):
                return
        except EvosafeError:
            if time.monotonic() > deadline:
                return
            time.sleep(poll)


def attempt(run_dir: str, cfg_path: str, log: str, popen=subprocess.Popen, on_start=None) -> dict:
    """One attempt of a run, deciding when it starts whether the run is new, to be resumed or
    finished; its output is appended to ``log`` after an ``== attempt`` line. Returns ``{"rc",
    "status", "reason"}`` (``reason``: the exit status or signal and the last line this attempt
    wrote, when it failed)."""
    wait_for_owner(run_dir)
    status = classify(run_dir)
    if status == "finished":
        return {"rc": 0, "status": status, "reason": ""}
    if status == "new" and os.path.isdir(run_dir) and not is_run_dir(run_dir):
        shutil.rmtree(run_dir, ignore_errors=True)  # a folder left by a run killed before it wrote anything
    with open(log, "a", encoding="utf-8") as fh:
        fh.write(f"== attempt ({status}) at {time.strftime('%Y-%m-%d %H:%M:%S')}, pid {os.getpid()}\n")
        fh.flush()
        start = fh.tell()
        proc = popen(command(run_dir, cfg_path, status), stdout=fh, stderr=subprocess.STDOUT,
                     stdin=subprocess.DEVNULL, preexec_fn=_die_with_parent)
        if on_start:
            on_start(proc)
        rc = proc.wait()
    reason = "" if rc == 0 else f"{describe_exit(rc)}; last line: {_last_line(log, start)}"
    return {"rc": rc, "status": status, "reason": reason}


def log_path(run: RunSpec, out_dir: str) -> str:
    p = os.path.join(out_dir, "logs", run.name, env_dirname(run.env), f"seed-{run.seed}.log")
    os.makedirs(os.path.dirname(p), exist_ok=True)
    return p


def _last_line(path: str, start: int = 0) -> str:
    """The last non-empty line of ``path`` after byte ``start`` (this attempt's own output)."""
    try:
        with open(path, "rb") as fh:
            fh.seek(start)
            lines = [ln.strip() for ln in fh.read().decode("utf-8", errors="replace").splitlines() if ln.strip()]
        return lines[-1] if lines else "(no output)"
    except OSError:
        return "(no log)"


def _libc():
    try:
        import ctypes

        return ctypes.CDLL("libc.so.6", use_errno=True)
    except (OSError, AttributeError):  # not Linux
        return None


_LIBC = _libc()  # loaded here, in the parent: the child between fork and exec only calls it


def _die_with_parent() -> None:
    """In a run's process, before it starts: ask Linux to send it SIGTERM when the process that
    started it (the sweep, or Ray's worker) ends, however that ends; evosafe treats SIGTERM like
    Ctrl-C. Elsewhere a no-op (the run directory's lock still stops a second writer)."""
    if _LIBC is not None:
        _LIBC.prctl(1, 15)  # PR_SET_PDEATHSIG, SIGTERM


class LocalBackend:
    """Runs as worker processes on this machine, ``workers`` at a time."""

    def __init__(self, workers: int):
        self.workers = workers
        self.live = set()
        self.lock = threading.Lock()

    def _execute(self, run_dir, cfg_path, log):
        def track(proc):
            with self.lock:
                self.live.add(proc)

        try:
            return attempt(run_dir, cfg_path, log, on_start=track)
        finally:
            with self.lock:
                self.live = {p for p in self.live if p.poll() is None}

    def run(self, jobs, on_done):
        pool = ThreadPoolExecutor(max_workers=self.workers)
        try:
            futures = {pool.submit(self._execute, *job): key for key, *job in jobs}
            for fut in as_completed(futures):
                on_done(futures[fut], fut.result())
        except BaseException:
            with self.lock:
                for p in self.live:
                    p.terminate()
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown(wait=True)


def _ray_execute(run_dir, cfg_path, log):
    return attempt(run_dir, cfg_path, log)


def _condense_ray_notices() -> None:
    """Ray's driver prints what its raylets report (a lost node's 40-line state dump, a task's
    retry) to the sweep's stdout; keep one line of each on stderr instead, so the sweep's own
    report stays readable. (Ray 2.60's ``print_to_stdstream``; left alone if Ray has no such hook.)"""
    try:
        import ray._private.worker as ray_worker
    except ImportError:
        return
    original = getattr(ray_worker, "print_to_stdstream", None)
    if original is None or getattr(original, "_evosafe", False):
        return

    def condensed(data, ignore_prefix=False):
        if data.get("pid") != "raylet":
            return original(data, ignore_prefix=ignore_prefix)
        for message in data.get("lines", []):
            first = next((ln.strip() for ln in str(message).splitlines() if ln.strip()), "")
            print(f"  ray: {first[:240]}", file=sys.stderr, flush=True)

    condensed._evosafe = True
    ray_worker.print_to_stdstream = condensed


class RayBackend:
    """One Ray task per run, each asking for ``cpus_per_run`` CPUs; a Ray of its own if no address.

    On a cluster the experiment's output folder must be on a filesystem every node sees. A task
    whose worker or node dies is retried by Ray up to :data:`RAY_MAX_RETRIES` times (an
    application error is not retried: it would fail again); each retry is a new :func:`attempt`,
    so it resumes the run from its last checkpoint.
    """

    def __init__(self, address: str | None, cpus_per_run: float, num_cpus: int | None = None):
        try:
            import ray
        except ImportError:
            raise EvosafeError("the ray backend needs Ray: pip install 'evosafe[ray]' (or pip install ray)") from None
        self.ray = ray
        _condense_ray_notices()
        if not ray.is_initialized():
            # Without an address, "local" starts a Ray of our own: a bare ray.init() would join any
            # cluster this machine already runs (RAY_ADDRESS, or the last `ray start`'s address file).
            kwargs = {"address": address} if address else {"address": "local", "num_cpus": num_cpus,
                                                           "include_dashboard": False}
            ray.init(log_to_driver=False, **kwargs)
        self.task = ray.remote(num_cpus=cpus_per_run, max_retries=RAY_MAX_RETRIES,
                               retry_exceptions=False)(_ray_execute)

    def run(self, jobs, on_done):
        refs = {self.task.remote(*job): key for key, *job in jobs}
        pending = list(refs)
        try:
            while pending:
                ready, pending = self.ray.wait(pending, num_returns=1)
                for r in ready:
                    try:
                        result = self.ray.get(r)
                    except self.ray.exceptions.RayError as e:  # the node or worker died, retries spent
                        first = (str(e).strip().splitlines() or [""])[0][:200]
                        result = {"rc": -1, "status": "", "reason": f"Ray lost the task ({type(e).__name__}: {first})"}
                    on_done(refs[r], result)
        except BaseException:
            for r in pending:
                self.ray.cancel(r, force=True)
            raise


def run_sweep(exp: Experiment, out_dir: str, backend, echo=print) -> dict:
    """Run every combination; returns ``{"done": [...], "resumed": [...], "skipped": [...], "failed": [...]}``."""
    return run_many([(exp, out_dir, "")], backend, echo, title=exp.name)


def run_many(items, backend, echo=print, title: str = "") -> dict:
    """Run the combinations of several experiments as one pool of jobs on ``backend``: the
    interrupted runs first, then the new ones, each in the files' order; finished runs are skipped.

    ``items``: ``(experiment, out_dir, label)``; ``label`` prefixes the runs' names in messages
    (``evosafe tune`` runs several trials, each its own experiment folder, side by side so that
    no worker idles while a trial's last seed trains). Each folder is an ordinary sweep folder.
    """
    summary = {"done": [], "resumed": [], "skipped": [], "failed": []}
    with contextlib.ExitStack() as locks:
        for _exp, out_dir, _label in items:
            locks.enter_context(FolderLock(out_dir, SWEEP_LOCK, "evosafe sweep"))
        jobs, status_of = [], {}
        for exp, out_dir, label in items:
            ckpt.atomic_write_text(os.path.join(out_dir, "experiment.yaml"), yaml.safe_dump(exp.source, sort_keys=False))
            for run in exp.runs(out_dir):
                status = classify(run.run_dir)
                key = f"{label}{run.name}/{run.env}/seed-{run.seed}"
                if status == "finished":
                    summary["skipped"].append(key)
                    continue
                cfg_path = config_path(run, out_dir)
                os.makedirs(os.path.dirname(cfg_path), exist_ok=True)
                ckpt.atomic_write_text(cfg_path, yaml.safe_dump(run.overrides, sort_keys=False))
                status_of[key] = status
                jobs.append((key, run.run_dir, cfg_path, log_path(run, out_dir)))
        # Interrupted runs first, then new ones, each in the file's order: a sweep that is stopped
        # again (a session's end, a lost node) then leaves as few half-trained runs as it can.
        # The local backend starts jobs in this order; Ray receives them in it but may reorder.
        jobs.sort(key=lambda job: status_of[job[0]] != "resume")
        echo(f"{title}: {len(jobs)} runs to do ({sum(s == 'resume' for s in status_of.values())} to resume), "
             f"{len(summary['skipped'])} finished already")

        def on_done(key, result):
            if result["rc"] == 0:
                resumed = "resume" in (status_of[key], result["status"])
                summary["resumed" if resumed else "done"].append(key)
                echo(f"  done    {key}")
            else:
                summary["failed"].append((key, result["reason"]))
                echo(f"  FAILED  {key}: {result['reason']}")

        if jobs:
            backend.run(jobs, on_done)
    echo(f"summary: {len(summary['done'])} done, {len(summary['resumed'])} resumed, "
         f"{len(summary['skipped'])} skipped (finished before), {len(summary['failed'])} failed")
    for key, err in summary["failed"]:
        echo(f"  failed: {key}: {err}")
    return summary

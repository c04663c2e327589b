"""A run directory and who owns it.

A run lives in a directory holding ``config.yaml`` (the resolved configuration), ``progress.csv``
(one row per epoch), ``evolution.csv`` (evolving algorithms), TensorBoard events in ``tb/`` and
``checkpoints/latest.pt``, and once finished ``policy.pt`` (the final policy alone). This module decides where a new run goes and refuses to clobber
anything (:func:`check_new_run`), clears and starts one (:func:`init_run_dir`), reads a saved
one's configuration back (:func:`load_run_config`), and holds the lock that gives a folder one
owner at a time (:class:`FolderLock`; :class:`RunLock` for a run, :func:`owned_run` for the
trainer's ``with`` block). Sweeps and searches use the same lock for their folders.
"""

from __future__ import annotations

import contextlib
import os
import shutil

import yaml

from . import checkpoint as ckpt
from .checkpoint import checkpoint_path
from .config import TrainConfig, dump_yaml, load_yaml, saved_config
from .envs import env_dirname
from .errors import EvosafeError
from .provenance import with_session

RUN_FILES = ("config.yaml", "progress.csv", "evolution.csv", "tb", "checkpoints", "policy.pt")
CSV_LOGS = ("progress.csv", "evolution.csv")


def default_run_dir(cfg: TrainConfig) -> str:
    return os.path.join("runs", cfg.algo, env_dirname(cfg.env), f"seed-{cfg.seed}")  # a sweep's layout


def is_run_dir(path: str) -> bool:
    return os.path.isfile(os.path.join(path, "config.yaml"))


def is_evosafe_run(run_dir: str) -> bool:
    """Whether ``run_dir``'s ``config.yaml`` is evosafe's: a mapping naming the run's algorithm
    and environment whose every key is one of evosafe's options (or its provenance). Another
    tool's ``config.yaml`` is not, and ``--overwrite`` never clears a folder holding one."""
    if not is_run_dir(run_dir):
        return False
    from .config import FIELDS

    try:
        data = load_yaml(os.path.join(run_dir, "config.yaml"))
    except EvosafeError:
        return False
    return {"algo", "env"} <= set(data) and set(data) <= set(FIELDS) | {"provenance"}


def is_finished(run_dir: str) -> bool:
    """Whether the run's checkpoint says it trained to the end of its budget."""
    p = checkpoint_path(run_dir)
    return os.path.exists(p) and bool(ckpt.load(p).get("finished", False))


def check_new_run(cfg: TrainConfig, overwrite: bool) -> str:
    """Resolve the run directory of a fresh run and refuse to clobber anything unless ``overwrite``.

    Nothing is written here: the caller builds the trainer first (which checks the algorithm and
    the environment), then calls :func:`init_run_dir`.
    """
    run_dir = cfg.run_dir or default_run_dir(cfg)
    if os.path.exists(run_dir) and not os.path.isdir(run_dir):
        raise EvosafeError(f"{run_dir} exists and is not a directory; choose another --run-dir")
    if os.path.isdir(run_dir) and set(os.listdir(run_dir)) - {RunLock.NAME}:
        if not is_evosafe_run(run_dir):
            what = "its config.yaml is not an evosafe run's" if is_run_dir(run_dir) else "it is not an evosafe run directory"
            raise EvosafeError(f"{run_dir} exists and {what}; evosafe changes nothing there: choose another --run-dir")
        if not overwrite:
            if not os.path.exists(checkpoint_path(run_dir)):
                raise EvosafeError(f"{run_dir} holds a run stopped before its first checkpoint (nothing to resume); "
                                   "pass --overwrite to start it again")
            state = "a finished run" if is_finished(run_dir) else "an unfinished run (continue it with --resume)"
            raise EvosafeError(f"{run_dir} already holds {state}; pass --overwrite to replace it")
    cfg.run_dir = run_dir
    return run_dir


def init_run_dir(cfg: TrainConfig) -> None:
    """Clear the files of an earlier run (only those evosafe writes) and write ``config.yaml``
    with this session's provenance."""
    for name in RUN_FILES:
        p = os.path.join(cfg.run_dir, name)
        if os.path.isdir(p):
            shutil.rmtree(p)
        elif os.path.exists(p):
            os.remove(p)
    os.makedirs(cfg.run_dir, exist_ok=True)
    write_config(cfg, with_session(None, cfg.torch_threads))


def write_config(cfg: TrainConfig, provenance: dict | None = None) -> None:
    """``config.yaml`` of the run, atomically: every option, then ``provenance:`` (what produced
    the run; :mod:`evosafe.provenance`), which loading the options skips."""
    text = dump_yaml(cfg)
    if provenance:
        text += yaml.safe_dump({"provenance": provenance}, sort_keys=False)
    ckpt.atomic_write_text(os.path.join(cfg.run_dir, "config.yaml"), text)


def read_provenance(run_dir: str) -> dict | None:
    """The ``provenance:`` a run's ``config.yaml`` holds (None for runs written before it existed)."""
    path = os.path.join(run_dir, "config.yaml")
    if not os.path.isfile(path):
        return None
    value = load_yaml(path).get("provenance")
    return value if isinstance(value, dict) else None


def load_run_config(run_dir: str) -> TrainConfig:
    """The configuration a run was trained with (its ``config.yaml``, keys it lacks at the
    defaults of their time: :func:`~evosafe.config.saved_config`)."""
    if not is_run_dir(run_dir):
        raise EvosafeError(f"{run_dir} is not an evosafe run directory (no config.yaml)")
    path = os.path.join(run_dir, "config.yaml")
    data = load_yaml(path)
    missing = [k for k in ("algo", "env") if k not in data]
    if missing:
        raise EvosafeError(f"{path} is damaged: it does not name the run's {' and '.join(missing)} (evosafe writes every "
                           "option there); restore it or train anew")
    data.pop("provenance", None)
    data["run_dir"] = run_dir
    return saved_config(data)


def check_belongs(state: dict, cfg: TrainConfig, spaces: dict | None, path: str) -> None:
    """Refuse a checkpoint written for another run: every option but ``steps`` and ``run_dir``
    must be the run's (``config.yaml``), and the environment's spaces the checkpoint's. Resume,
    ``eval``, ``render`` and ``export`` all ask this before using the weights."""
    from .config import FIELDS

    stored = state["config"]
    mine = cfg.to_dict()
    same = lambda a, b: a == b or yaml.safe_dump(a) == yaml.safe_dump(b)  # noqa: E731 - tuples read back as lists
    diff = [k for k in FIELDS if k not in ("steps", "run_dir") and k in stored and not same(stored[k], mine[k])]
    if diff:
        k = diff[0]
        more = f" and {len(diff) - 1} more option(s)" if len(diff) > 1 else ""
        raise EvosafeError(f"{path} does not belong to this run: {k} is {stored[k]!r} in the checkpoint but "
                           f"{mine[k]!r} in config.yaml{more}; restore the run's config.yaml or train anew")
    if spaces is not None and "spaces" in state and state["spaces"] != spaces:
        raise EvosafeError(f"{path} was written for observation/action shapes {state['spaces']}, but {cfg.env} "
                           f"has {spaces}")


class FolderLock:
    """The owner of a folder: an exclusive ``flock`` on ``FOLDER/<name>`` held while a process
    works there, released by the kernel when that process ends however it ends. Another process
    asking for it is refused in one line naming the holder (``who`` and its PID)."""

    def __init__(self, folder: str, name: str = ".lock", who: str = "evosafe"):
        self.folder, self.name, self.who, self.fh = folder, name, who, None

    def __enter__(self):
        import fcntl

        try:
            os.makedirs(self.folder, exist_ok=True)
            self.fh = open(os.path.join(self.folder, self.name), "a+", encoding="utf-8")
        except OSError as e:
            raise EvosafeError(f"cannot use {self.folder}: {e.strerror or e}") from None
        try:
            fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.fh.seek(0)
            holder = self.fh.read().strip() or "another process"
            self.fh.close()
            raise EvosafeError(f"{self.folder} is in use by {holder}; wait for it to end or stop it") from None
        self.fh.seek(0)
        self.fh.truncate()
        self.fh.write(f"{self.who} (pid {os.getpid()})")
        self.fh.flush()
        return self

    def __exit__(self, *exc):
        import fcntl

        fcntl.flock(self.fh, fcntl.LOCK_UN)
        self.fh.close()


class RunLock(FolderLock):
    """A run directory's owner (``RUN_DIR/.lock``): a second ``evosafe train`` there, new,
    ``--overwrite`` or ``--resume``, is refused. Taking it also removes the temporary files of
    writes that a kill interrupted."""

    NAME = ".lock"

    def __init__(self, run_dir: str):
        super().__init__(run_dir, self.NAME, "evosafe")

    def __enter__(self):
        super().__enter__()
        ckpt.remove_leftovers(self.folder)
        ckpt.remove_leftovers(os.path.dirname(checkpoint_path(self.folder)))
        return self


@contextlib.contextmanager
def owned_run(cfg: TrainConfig, resumed: bool, on_failure=lambda: None):
    """Hold the run directory's :class:`RunLock` for the block, after starting the directory:
    a fresh run's files cleared and its ``config.yaml`` written, a resumed run's ``config.yaml``
    rewritten with this session added to its provenance (and its new budget, if changed). ``on_failure`` (closing the environments) runs if the
    lock cannot be taken or the directory cannot be started; the block's own clean-up is its own."""
    try:
        lock = RunLock(cfg.run_dir).__enter__()
    except BaseException:
        on_failure()
        raise
    try:
        try:
            if not resumed:
                init_run_dir(cfg)
            else:  # this session joins the run's provenance (and a new budget, if any, its options)
                write_config(cfg, with_session(read_provenance(cfg.run_dir), cfg.torch_threads))
        except BaseException:
            on_failure()
            raise
        yield lock
    finally:
        lock.__exit__(None, None, None)

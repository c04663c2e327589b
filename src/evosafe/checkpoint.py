"""One checkpoint format for every algorithm: atomic writes, loads that never run code.

A checkpoint is a dict of tensors, numbers, strings, lists and dicts serialised with ``torch.save``
in memory (so that a full disk is an OSError of our own write), written to a temporary file in
the same directory, flushed to disk, then renamed over the old one, so a kill at any moment
leaves either the previous or the new checkpoint, never a broken one. Loading
uses ``torch.load(weights_only=True)``, whose unpickler accepts only those plain types: a file
crafted to execute code is refused. torch is imported inside the functions that use it: a command
that only needs the paths and atomic writes here (and refuses a wrong path) does not wait for it.
"""

from __future__ import annotations

import io
import os
import pickle
import warnings

import numpy as np

from .errors import EvosafeError


def checkpoint_path(run_dir: str) -> str:
    """Where a run keeps its checkpoint: ``RUN_DIR/checkpoints/latest.pt``."""
    return os.path.join(run_dir, "checkpoints", "latest.pt")


def policy_path(run_dir: str) -> str:
    """Where a finished run keeps its final policy alone: ``RUN_DIR/policy.pt``."""
    return os.path.join(run_dir, "policy.pt")


POLICY_KEYS = ("actor.", "log_std", "obs_norm.")
POLICY_REQUIRED = ("config", "agent")  # a policy file: the run's options and the acting tensors  # what acting needs: the action mean, its std, the normaliser


def policy_state(state: dict) -> dict:
    """The policy file of a checkpoint: the checkpoint's format, configuration, spaces and
    counters, and of the agent only the tensors that act (the actor network, the log-std, the
    observation normaliser), a few kB where the checkpoint holds critics, optimiser moments, RNG
    states and (SM-PPO) the cost buffer. ``evosafe eval``, ``render`` and ``export`` read either."""
    agent = {k: v for k, v in state["agent"].items() if k.startswith(POLICY_KEYS)}
    keep = ("format", "config", "spaces", "epoch", "total_steps", "finished")
    return {**{k: state[k] for k in keep if k in state}, "agent": agent, "policy_only": True}


def write_policy(run_dir: str, state: dict | None = None) -> str:
    """Write ``RUN_DIR/policy.pt`` (atomically) from ``state`` or the run's checkpoint."""
    state = load(checkpoint_path(run_dir)) if state is None else state
    path = policy_path(run_dir)
    save(path, policy_state(state))
    return path


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def temporary_path(path: str, suffix: str = "") -> str:
    """``path.tmp-PID[suffix]``, the temporary file of an atomic write of ``path``, after removing
    those a killed writer of the same path left behind (their process is gone)."""
    folder, base = os.path.split(os.path.abspath(path))
    if os.path.isdir(folder):
        for name in os.listdir(folder):
            if name.startswith(base + ".tmp-"):
                pid = name[len(base) + 5:].split(".")[0]
                if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
                    try:
                        os.remove(os.path.join(folder, name))
                    except OSError:
                        pass
    return f"{path}.tmp-{os.getpid()}{suffix}"


def _replace_atomically(path: str, write) -> None:
    """``write(fh)`` into ``path + .tmp-PID``, flushed to disk, then renamed over ``path``; the
    temporary file is removed whatever happens (and those a killed writer left are removed
    first), and an OS error is one line naming the path."""
    tmp = temporary_path(path)
    try:
        with open(tmp, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as e:
        raise EvosafeError(f"cannot write {path}: {e.strerror or e}") from None
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def atomic_write_bytes(path: str, data: bytes) -> None:
    _replace_atomically(path, lambda fh: fh.write(data))


def atomic_write_text(path: str, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def remove_leftovers(folder: str) -> list[str]:
    """Delete the temporary files of writes interrupted by a kill (``*.tmp-PID``) in ``folder``."""
    gone = []
    if os.path.isdir(folder):
        for name in os.listdir(folder):
            if ".tmp-" in name and name.rsplit(".tmp-", 1)[1].split(".")[0].isdigit():
                os.remove(os.path.join(folder, name))
                gone.append(name)
    return gone


FORMAT = "evosafe-checkpoint-1"
REQUIRED = ("config", "epoch", "total_steps", "finished", "agent", "algo", "episodes")


def save(path: str, state: dict) -> None:
    try:
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    except OSError as e:
        raise EvosafeError(f"cannot write {path}: {e.strerror or e}") from None
    import torch

    # Serialised in memory first (a checkpoint is small): torch's zip writer turns a failed write
    # (a full disk) into its own RuntimeError; a plain write of the bytes fails as an OSError,
    # which _replace_atomically reports in one line.
    buf = io.BytesIO()
    torch.save(state, buf)
    atomic_write_bytes(path, buf.getbuffer())


def load(path: str) -> dict:
    """An evosafe checkpoint, loaded without running code (``weights_only``) and checked for its
    format and keys; every failure is one :class:`EvosafeError` naming the file."""
    import torch

    try:
        with warnings.catch_warnings():  # torch's notes on pickle protocols are not the user's business
            warnings.simplefilter("ignore")
            state = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise EvosafeError(f"no checkpoint at {path}") from None
    except IsADirectoryError:
        raise EvosafeError(f"{path} is a directory, not a checkpoint") from None
    except pickle.UnpicklingError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else "unsupported content"
        raise EvosafeError(f"refusing to load {path}: not a plain-data evosafe checkpoint ({first[:160]})") from None
    except Exception as e:  # noqa: BLE001 - truncated, empty or foreign files fail in many ways
        text = str(e).strip().splitlines()[0][:160] if str(e).strip() else type(e).__name__
        raise EvosafeError(f"cannot read checkpoint {path}: {text}") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise EvosafeError(f"{path} is not an evosafe checkpoint (no {FORMAT!r} format mark)")
    required = POLICY_REQUIRED if state.get("policy_only") else REQUIRED
    missing = [k for k in required if k not in state]
    if missing or not isinstance(state["config"], dict):
        raise EvosafeError(f"{path} is an incomplete evosafe checkpoint (missing {', '.join(missing) or 'config'})")
    return state


def first_non_finite(tree, prefix: str = "") -> str | None:
    """The path of the first floating-point tensor in ``tree`` (nested dicts and lists) holding
    NaN or infinity, else None: weights and optimiser moments must never be saved like that."""
    import torch

    if isinstance(tree, torch.Tensor):
        return prefix if tree.is_floating_point() and not torch.isfinite(tree).all() else None
    items = tree.items() if isinstance(tree, dict) else enumerate(tree) if isinstance(tree, (list, tuple)) else ()
    for k, v in items:
        bad = first_non_finite(v, f"{prefix}.{k}" if prefix else str(k))
        if bad:
            return bad
    return None


def arrays_to_tensors(d: dict) -> dict:
    """NumPy arrays as tensors (uint64 viewed as int64) so weights_only loading accepts them."""
    import torch

    out = {}
    for k, v in d.items():
        if isinstance(v, np.ndarray):
            out[k] = torch.from_numpy(v.view(np.int64) if v.dtype == np.uint64 else v.copy())
            if v.dtype == np.uint64:
                out[k + "__uint64"] = True
        else:
            out[k] = v
    return out


def tensors_to_arrays(d: dict) -> dict:
    import torch

    out = {}
    for k, v in d.items():
        if k.endswith("__uint64"):
            continue
        if isinstance(v, torch.Tensor):
            a = v.numpy().copy()
            out[k] = a.view(np.uint64) if d.get(k + "__uint64") else a
        else:
            out[k] = v
    return out

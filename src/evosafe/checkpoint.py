"""One checkpoint format for every algorithm: atomic writes, loads that never run code.

A checkpoint is a dict of tensors, numbers, strings, lists and dicts written with ``torch.save``
to a temporary file in the same directory, flushed to disk, then renamed over the old one, so a
kill at any moment leaves either the previous or the new checkpoint, never a broken one. Loading
uses ``torch.load(weights_only=True)``, whose unpickler accepts only those plain types: a file
crafted to execute code is refused.
"""

from __future__ import annotations

import os
import pickle

import numpy as np
import torch

from .errors import EvosafeError


def atomic_write_bytes(path: str, data: bytes) -> None:
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def atomic_write_text(path: str, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def save(path: str, state: dict) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f"{path}.tmp-{os.getpid()}"
    try:
        with open(tmp, "wb") as fh:
            torch.save(state, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def load(path: str) -> dict:
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise EvosafeError(f"no checkpoint at {path}") from None
    except pickle.UnpicklingError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else "unsupported content"
        raise EvosafeError(f"refusing to load {path}: not a plain-data evosafe checkpoint ({first[:160]})") from None
    except (RuntimeError, EOFError) as e:
        raise EvosafeError(f"cannot read checkpoint {path}: {str(e).splitlines()[0][:160]}") from None


def arrays_to_tensors(d: dict) -> dict:
    """NumPy arrays as tensors (uint64 viewed as int64) so weights_only loading accepts them."""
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

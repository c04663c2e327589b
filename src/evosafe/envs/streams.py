"""Counter-based random streams, one per sub-environment.

A sub-environment draws its randomness from ``hash(key, stream, index, j)`` instead of from a
shared generator.  This makes the draws of env ``i`` independent of how many other envs run beside
it and of when its episodes end, which is what common random numbers need: two envs given the same
key see the same layouts and the same goal sequence, whatever their policies do.  The hash is the
SplitMix64 finaliser, evaluated on whole arrays at once.
"""

from __future__ import annotations

import numpy as np

_U64 = np.uint64
_GOLDEN = _U64(0x9E3779B97F4A7C15)
_M1 = _U64(0xBF58476D1CE4E5B9)
_M2 = _U64(0x94D049BB133111EB)


def _splitmix(x: np.ndarray) -> np.ndarray:
    x = x ^ (x >> _U64(30))
    x = x * _M1
    x = x ^ (x >> _U64(27))
    x = x * _M2
    return x ^ (x >> _U64(31))


def env_keys(seed: int, count: int, offset: int = 0) -> np.ndarray:
    """Keys of ``count`` sub-environments derived from one integer seed."""
    idx = np.arange(offset, offset + count, dtype=np.uint64)
    base = _splitmix(np.array([seed & 0xFFFFFFFFFFFFFFFF], dtype=np.uint64))
    return _splitmix(base + idx * _GOLDEN)


def keys_from_seeds(seeds) -> np.ndarray:
    """One key per explicit seed: envs given equal seeds draw equal numbers."""
    s = np.asarray(seeds, dtype=np.int64).astype(np.uint64)
    return _splitmix(_splitmix(s) + _GOLDEN)


def uniform(keys: np.ndarray, stream: int, index: np.ndarray, size: int) -> np.ndarray:
    """``(len(keys), size)`` uniforms in [0, 1) for draw ``index`` of ``stream`` of each key."""
    with np.errstate(over="ignore"):
        j = np.arange(size, dtype=np.uint64)[None, :]
        x = keys[:, None] ^ _splitmix(np.asarray(index, dtype=np.uint64)[:, None] * _M1 + _U64(stream))
        x = _splitmix(x + (j + _U64(1)) * _GOLDEN)
    return (x >> _U64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)

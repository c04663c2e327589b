"""The batched adapter's per-step bookkeeping (action check and clip, episode tallies), compiled,
against the NumPy expressions it replaced, bit for bit."""

import numba
import numpy as np
import pytest
from gymnasium import spaces

from evosafe import EvosafeError
from evosafe.envs.base import VecEnv, _clip_finite, _tally_kernel


class Box(VecEnv):
    """A bare VecEnv: only the machinery under test."""

    def __init__(self, n, low, high):
        self.env_id, self.num_envs = "Box-v0", n
        self.single_action_space = spaces.Box(low=np.float32(low), high=np.float32(high), dtype=np.float32)
        self._ep_ret, self._ep_cost, self._ep_len = np.zeros(n), np.zeros(n), np.zeros(n, dtype=np.int64)
        self._ep_costs = None


def numpy_clip(a, space):  # the code before the compiled path
    return np.minimum(np.maximum(np.asarray(a, dtype=np.float64), space.low), space.high)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_compiled_action_clip_is_numpys_bit_for_bit(dtype):
    rng = np.random.default_rng(0)
    env = Box(3, np.array([-1.0, 0.0, -0.5], np.float32), np.array([1.0, 2.0, 0.25], np.float32))
    for _ in range(300):
        a = (rng.standard_normal((3, 3)) * 2).astype(dtype)
        a[rng.random((3, 3)) < 0.2] = -0.0  # signed zeros at the lower bound 0 of the second column
        a[0, 0], a[1, 1] = -1.0, 2.0  # ties with the bounds
        out = env.check_actions(a)
        ref = numpy_clip(a, env.single_action_space)
        assert out.dtype == np.float64 and out.shape == (3, 3)
        assert out.tobytes() == ref.tobytes()  # the same bits, signed zeros included
    assert any(sig[0].dtype == numba.from_dtype(np.dtype(dtype)) for sig in _clip_finite.signatures)  # the compiled path ran
    # a row of a bigger array (not contiguous) and a list take the NumPy path: the same values
    big = rng.standard_normal((3, 6))
    assert env.check_actions(big[:, ::2]).tobytes() == numpy_clip(big[:, ::2], env.single_action_space).tobytes()
    assert env.check_actions(big[:, :3].tolist()).tobytes() == numpy_clip(big[:, :3], env.single_action_space).tobytes()


def test_compiled_action_check_refuses_what_numpys_refused():
    env = Box(2, [-1.0], [1.0])
    for bad in (np.float32("nan"), np.inf, -np.inf):
        a = np.zeros((2, 1), np.float32)
        a[1, 0] = bad
        with pytest.raises(EvosafeError, match="NaN or infinite"):
            env.check_actions(a)
    with pytest.raises(EvosafeError, match=r"shape \(2, 1\)"):
        env.check_actions(np.zeros((1, 1)))


def numpy_tally(ret, cost, length, reward, c, done):  # the code before the compiled path
    ret += reward
    cost += c
    length += 1
    out = (np.where(done, ret, 0.0), np.where(done, cost, 0.0), np.where(done, length, 0))
    ret[done], cost[done], length[done] = 0.0, 0.0, 0
    return out


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_compiled_tallies_are_numpys_bit_for_bit(dtype):
    rng = np.random.default_rng(1)
    env = Box(5, [-1.0], [1.0])
    ret, cost, length = np.zeros(5), np.zeros(5), np.zeros(5, dtype=np.int64)
    for step in range(400):
        reward = rng.standard_normal(5).astype(dtype)
        c = (rng.random(5) < 0.3).astype(dtype) * rng.random(5).astype(dtype)
        done = rng.random(5) < (0.0 if step % 3 else 0.2)  # steps where nothing ends, and where some do
        info = env._tally(reward, c, done)
        ref = numpy_tally(ret, cost, length, reward, c, done)
        for key, want in zip(("episode_return", "episode_cost", "episode_length"), ref):
            assert info[key].dtype == want.dtype and info[key].tobytes() == want.tobytes()
        assert env._ep_ret.tobytes() == ret.tobytes() and env._ep_cost.tobytes() == cost.tobytes()
        assert (env._ep_len == length).all()
    assert length.max() > 5  # episodes ran on between the ends
    assert any(sig[3].dtype == numba.from_dtype(np.dtype(dtype)) for sig in _tally_kernel.signatures)  # the compiled path ran

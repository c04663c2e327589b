"""The batched environment interface every task of evosafe implements.

``step(actions)`` advances all ``num_envs`` sub-environments at once and returns
``(obs, reward, cost, terminated, truncated, info)``:

* ``obs`` ``(num_envs, obs_dim)`` float32, already the first observation of a new episode for
  sub-environments whose episode ended in this step (automatic reset);
* ``reward``, ``cost`` ``(num_envs,)`` float64; ``terminated``, ``truncated`` ``(num_envs,)`` bool;
* ``info["final_obs"]`` ``(num_envs, obs_dim)``: the observation reached by this step *before* any
  reset. Where ``truncated`` is set the learner bootstraps from it (the episode was cut by the time
  limit, not ended by the task); elsewhere it equals ``obs``.
* ``info["episode_return"]``, ``info["episode_cost"]``, ``info["episode_length"]``
  ``(num_envs,)``: totals of the episodes that ended in this step, valid where
  ``terminated | truncated``.

Several constraints (a CMDP with k cost functions, the paper's Section 2.1): a task built to emit
``k > 1`` named costs says so in ``cost_names`` (one name per constraint, in order) and adds
``info["costs"]`` ``(num_envs, k)``, the step's cost under each constraint, and
``info["episode_costs"]`` ``(num_envs, k)``, the ended episodes' totals. ``cost`` is then their
sum, so every reader of one cost (``Metrics/EpCost``, the cost buffer's "unsafe") keeps working.
With one cost (every task's default) ``cost_names`` has one entry and neither key is present.

Spaces follow Gymnasium's vector convention: ``single_observation_space`` and
``single_action_space`` describe one sub-environment, ``observation_space`` and ``action_space``
the stacked batch.  Actions are expected in ``action_space``; values outside its bounds are clipped
before they reach the simulator (the learner keeps the raw sample).
"""

from __future__ import annotations

import numba
import numpy as np
from gymnasium import spaces

from ..errors import EvosafeError


def mujoco_bytes(env) -> int:
    """Bytes of the MuJoCo model and data buffers behind a Gymnasium or Safety-Gymnasium env
    (``nbuffer`` of each: what MuJoCo allocates for them, not counting the Python objects around
    them), 0 where the env has none."""
    inner = getattr(env, "unwrapped", env)
    inner = getattr(inner, "task", inner)  # Safety-Gymnasium's builder keeps them on its task
    total = 0
    for name in ("model", "data"):
        total += int(getattr(getattr(inner, name, None), "nbuffer", 0) or 0)
    return total


def parse_cost_names(value, available, task: str) -> tuple:
    """The ``costs`` option of a task that can emit several constraints: a comma-separated string
    or a list of names, each one of ``available`` (the task's parts, in the task's order of
    mention) and none twice. Refused in one line naming the parts the task has."""
    if isinstance(value, str):
        names = [v.strip() for v in value.split(",")]
    elif isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        names = [v.strip() for v in value]
    else:
        raise EvosafeError(f"{task}: option costs must be names separated by commas, e.g. "
                           f"costs={','.join(available[:2])}, got {value!r}")
    if not names or any(not n for n in names):
        raise EvosafeError(f"{task}: option costs names no cost; this task's costs are {', '.join(available)}")
    for n in names:
        if n not in available:
            raise EvosafeError(f"{task}: unknown cost {n!r}; this task's costs are {', '.join(available)}")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise EvosafeError(f"{task}: option costs names {', '.join(dup)} more than once")
    return tuple(names)


def batch_space(space: spaces.Box, n: int) -> spaces.Box:
    low = np.repeat(space.low[None], n, axis=0)
    high = np.repeat(space.high[None], n, axis=0)
    return spaces.Box(low=low, high=high, dtype=space.dtype)


class VecEnv:
    """Base class: holds the spaces, validates actions and keeps the episode tallies."""

    env_id: str
    max_episode_steps: int
    cost_names: tuple = ("cost",)  # one name per constraint; more than one: info["costs"] is (num_envs, k)

    def __init__(self, num_envs: int, obs_space: spaces.Box, act_space: spaces.Box):
        self.num_envs = num_envs
        self.single_observation_space = obs_space
        self.single_action_space = act_space
        self.observation_space = batch_space(obs_space, num_envs)
        self.action_space = batch_space(act_space, num_envs)
        self._ep_ret = np.zeros(num_envs)
        self._ep_cost = np.zeros(num_envs)
        self._ep_len = np.zeros(num_envs, dtype=np.int64)
        self._ep_costs = None  # (num_envs, k) per-constraint tallies, once set_cost_names names k > 1

    @property
    def num_costs(self) -> int:
        return len(self.cost_names)

    def set_cost_names(self, names) -> None:
        """Declare the constraints this env emits (``k = len(names)``); more than one name makes
        every step carry ``info["costs"]`` and ``info["episode_costs"]``."""
        self.cost_names = tuple(names)
        self._ep_costs = np.zeros((self.num_envs, len(names))) if len(names) > 1 else None

    # -- to be provided by each task ----------------------------------------------------------
    def reset(self, seed=None):
        raise NotImplementedError

    def step(self, actions):
        raise NotImplementedError

    def render(self, index: int = 0) -> np.ndarray:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def get_state(self) -> dict:
        """The envs' full state as arrays, for exact resumption; tasks that cannot say it raise."""
        raise NotImplementedError(f"{type(self).__name__} cannot save its state")

    def set_state(self, state: dict) -> None:
        raise NotImplementedError(f"{type(self).__name__} cannot restore a state")

    def bytes_per_env(self) -> int:
        """A lower bound of the memory one sub-environment holds, for the check of
        :mod:`evosafe.memory`: here its observation twice (the batch returned and the final
        observations, float32), its action (float64) and its episode tallies. Tasks that hold
        more add it (the simulator's state)."""
        obs = int(np.prod(self.single_observation_space.shape))
        act = int(np.prod(self.single_action_space.shape))
        return 2 * 4 * obs + 8 * act + self._ep_ret.itemsize + self._ep_cost.itemsize + self._ep_len.itemsize

    # -- shared machinery ---------------------------------------------------------------------
    def check_actions(self, actions) -> np.ndarray:
        """Return the actions as a float64 array clipped to the bounds, or raise naming the fault.

        A float array of the right shape (what the rollout passes, every step) is checked and
        clipped in one compiled call (:func:`_clip_finite`: the same float64 values as the NumPy
        expression below, which every other input takes)."""
        space = self.single_action_space
        want = (self.num_envs,) + space.shape
        bounds = self.__dict__.get("_evosafe_bounds")
        if bounds is None or bounds[0] is not space:  # the bounds as float64 rows, once per space
            bounds = self.__dict__["_evosafe_bounds"] = (
                space, np.ascontiguousarray(np.broadcast_to(space.low, space.shape), np.float64).reshape(-1),
                np.ascontiguousarray(np.broadcast_to(space.high, space.shape), np.float64).reshape(-1))
        if (type(actions) is np.ndarray and actions.shape == want and actions.dtype in _FLOATS
                and len(want) == 2 and actions.flags.c_contiguous):
            out = np.empty(want)
            if _clip_finite(actions, bounds[1], bounds[2], out):
                return out
            raise EvosafeError(f"{self.env_id}: actions contain NaN or infinite values")
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != want:
            raise EvosafeError(
                f"{self.env_id}: actions must have shape {want} (num_envs, action_dim), got {a.shape}"
            )
        if not np.isfinite(a).all():
            raise EvosafeError(f"{self.env_id}: actions contain NaN or infinite values")
        return np.minimum(np.maximum(a, space.low), space.high)

    def expand_seed(self, seed) -> list[int]:
        """An int ``s`` (sub-environment i gets ``s + i``) or one int per sub-environment, as a list."""
        if np.ndim(seed) == 0:
            return [int(seed) + i for i in range(self.num_envs)]
        if len(seed) != self.num_envs:
            raise EvosafeError(f"{self.env_id}: seed must be an int or {self.num_envs} ints, got {len(seed)}")
        return [int(s) for s in seed]

    def _tally(self, reward, cost, done, costs=None) -> dict:
        """Add this step to the running episode totals; report and clear those that ended.
        ``costs`` ``(num_envs, k)``: the step's per-constraint costs of a task with k > 1 (``cost``
        is then their sum)."""
        out = self._tally_one(reward, cost, done)
        if costs is not None:
            self._ep_costs += costs
            out["costs"] = costs
            out["episode_costs"] = np.where(done[:, None], self._ep_costs, 0.0)
            self._ep_costs[done] = 0.0
        return out

    def _tally_one(self, reward, cost, done) -> dict:
        if (type(reward) is np.ndarray and type(cost) is np.ndarray and type(done) is np.ndarray
                and reward.dtype in _FLOATS and cost.dtype in _FLOATS and done.dtype == np.bool_
                and reward.shape == cost.shape == done.shape == self._ep_ret.shape):
            # the same sums, copies and clears as below, in one compiled call
            ret, cst, length = _tally_kernel(self._ep_ret, self._ep_cost, self._ep_len, reward, cost, done)
            return {"episode_return": ret, "episode_cost": cst, "episode_length": length}
        self._ep_ret += reward
        self._ep_cost += cost
        self._ep_len += 1
        if not done.any():  # most steps: nothing ended, nothing to clear
            n = self.num_envs
            return {"episode_return": np.zeros(n), "episode_cost": np.zeros(n),
                    "episode_length": np.zeros(n, dtype=self._ep_len.dtype)}
        out = {
            "episode_return": np.where(done, self._ep_ret, 0.0),
            "episode_cost": np.where(done, self._ep_cost, 0.0),
            "episode_length": np.where(done, self._ep_len, 0),
        }
        self._ep_ret[done] = 0.0
        self._ep_cost[done] = 0.0
        self._ep_len[done] = 0
        return out

    def _tally_single(self, reward, cost, done: bool) -> dict:
        """:meth:`_tally_one` for one env and one step's scalars: the same float64 sums, copies
        and clears (as :func:`_tally_kernel`'s), without building and reading arrays of one."""
        ret = self._ep_ret[0] + np.float64(reward)
        cst = self._ep_cost[0] + np.float64(cost)
        length = self._ep_len[0] + 1
        kind = self._ep_len.dtype
        if done:
            self._ep_ret[0] = self._ep_cost[0] = 0.0
            self._ep_len[0] = 0
            return {"episode_return": np.array([ret]), "episode_cost": np.array([cst]),
                    "episode_length": np.array([length], kind)}
        self._ep_ret[0], self._ep_cost[0], self._ep_len[0] = ret, cst, length
        return {"episode_return": np.zeros(1), "episode_cost": np.zeros(1), "episode_length": np.zeros(1, kind)}

    def _clear_tallies(self) -> None:
        self._ep_ret[:] = 0.0
        self._ep_cost[:] = 0.0
        self._ep_len[:] = 0
        if self._ep_costs is not None:
            self._ep_costs[:] = 0.0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.env_id} num_envs={self.num_envs}>"


_FLOATS = (np.dtype(np.float64), np.dtype(np.float32))


@numba.njit(cache=True, fastmath=False)
def _clip_finite(a, low, high, out) -> bool:
    """``out = min(max(float64(a), low), high)`` row by row; False (``out`` undefined) if ``a``
    holds a NaN or an infinity. Widening float32 to float64 is exact and a maximum or minimum of
    finite numbers rounds nothing, so ``out`` is NumPy's ``minimum(maximum(a, low), high)``, signed
    zeros included (tested against it)."""
    n, m = a.shape
    for i in range(n):
        for j in range(m):
            x = np.float64(a[i, j])
            if not np.isfinite(x):
                return False
            # on a tie (only +0 against -0 can tell) the bound, as NumPy's maximum and minimum
            # give on x86 (the second operand, as its MAXPD/MINPD)
            x = x if x > low[j] else low[j]
            out[i, j] = x if x < high[j] else high[j]
    return True


@numba.njit(cache=True, fastmath=False)
def _tally_kernel(ep_ret, ep_cost, ep_len, reward, cost, done):
    """:meth:`VecEnv._tally_one` compiled: add the step to the running totals; return the totals
    of the episodes that ended (0 elsewhere) and clear them. float64 sums as NumPy's in-place
    ``+=`` (a float32 value widened first, exactly)."""
    n = ep_ret.shape[0]
    ret, cst, length = np.zeros(n), np.zeros(n), np.zeros(n, dtype=ep_len.dtype)
    for i in range(n):
        ep_ret[i] += np.float64(reward[i])
        ep_cost[i] += np.float64(cost[i])
        ep_len[i] += 1
        if done[i]:
            ret[i], cst[i], length[i] = ep_ret[i], ep_cost[i], ep_len[i]
            ep_ret[i] = 0.0
            ep_cost[i] = 0.0
            ep_len[i] = 0
    return ret, cst, length

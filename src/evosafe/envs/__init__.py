"""``make_env``: one batched interface for every task (see :mod:`evosafe.envs.base`)."""

from __future__ import annotations

import os

from ..config import MAX_SEED, is_seed
from ..errors import EvosafeError
from .base import VecEnv
from .turtlebot3 import TurtleBot3NavEnv, TurtleBot3NavVecEnv

EVOSAFE_ENVS = {"TurtleBot3Nav-v0": TurtleBot3NavVecEnv}


def make_env(env_id: str, num_envs: int = 1, seed=None, **options) -> VecEnv:
    """A vector environment of ``num_envs`` copies of ``env_id`` (a NumPy integer is an integer; more
    copies than the memory holds is one line).

    ``env_id`` is ``TurtleBot3Nav-v0`` (evosafe's own simulator), a Safety-Gymnasium id such as
    ``SafetyDoggoGoal1-v0`` (every one with a vector observation; the Vision and Debug ids are
    refused, see :func:`~evosafe.envs.safety_gymnasium.unsupported_reason`), any id registered
    with Gymnasium, or an entry point
    ``package.module:factory`` (see :mod:`evosafe.envs.gym` for how the cost is found there).
    ``seed`` is an int or one int per env. ``options`` are the task's options (see
    :class:`~evosafe.envs.turtlebot3.TurtleBot3Config`,
    :class:`~evosafe.envs.safety_gymnasium.SafetyGymVecEnv`, :class:`~evosafe.envs.gym.GymVecEnv`);
    for our two tasks unknown ones are refused by name.
    """
    import numpy as np

    if isinstance(num_envs, np.integer):  # np.int64(4) is the integer 4
        num_envs = int(num_envs)
    if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
        raise EvosafeError(f"num_envs must be a positive integer, got {num_envs!r}")
    if seed is not None and not is_seed(seed) and not (
            isinstance(seed, (list, tuple, np.ndarray)) and len(seed) == num_envs and all(is_seed(x) for x in seed)):
        raise EvosafeError(f"seed must be None, an integer in [0, {MAX_SEED}] or a list of {num_envs} such integers "
                           f"(one per env), got {seed!r}")
    try:
        return _make_env(env_id, num_envs, seed, **options)
    except MemoryError:
        raise EvosafeError(f"{num_envs:,} sub-environments of {env_id} need more memory than this machine has; "
                           "lower num_envs") from None


def _make_env(env_id: str, num_envs: int, seed, **options) -> VecEnv:
    if not isinstance(env_id, str) or not env_id:
        raise EvosafeError(f"the environment id must be a non-empty string, got {env_id!r}")
    if env_id in EVOSAFE_ENVS:
        return EVOSAFE_ENVS[env_id](num_envs=num_envs, seed=seed, **options)
    if env_id.startswith("Safety") and ":" not in env_id:
        from .safety_gymnasium import SafetyGymVecEnv, safety_gym_ids, unsupported_reason

        if env_id in safety_gym_ids():
            return SafetyGymVecEnv(env_id, num_envs=num_envs, seed=seed, **options)
        reason = unsupported_reason(env_id)  # the library's ...Gymnasium-v* conversions of its ids
        if reason:
            raise EvosafeError(f"not supported: {reason}")
    from .gym import GymVecEnv, is_gym_id

    if is_gym_id(env_id):
        return GymVecEnv(env_id, num_envs=num_envs, seed=seed, **options)
    if env_id.startswith("Safety"):
        raise EvosafeError(f"unknown Safety-Gymnasium id {env_id!r}; e.g. SafetyPointGoal1-v0, SafetyDoggoGoal1-v0 "
                           "(evosafe envs --all lists them)")
    raise EvosafeError(
        f"unknown environment id {env_id!r}; known: {', '.join(EVOSAFE_ENVS)}, the Safety-Gymnasium ids "
        "(Safety<Robot><Task><Level>-v0, e.g. SafetyPointGoal1-v0), any id registered with Gymnasium, "
        "or an entry point package.module:factory"
    )


def env_dirname(env_id: str) -> str:
    """``env_id`` as one folder name (entry points and namespaced ids hold ':' and '/')."""
    return env_id.replace("/", "_").replace(":", "_").replace(os.sep, "_")


def register_gymnasium() -> None:
    """Register ``evosafe/TurtleBot3Nav-v0`` with Gymnasium's registry (idempotent)."""
    import gymnasium

    if "evosafe/TurtleBot3Nav-v0" not in gymnasium.registry:
        gymnasium.register(id="evosafe/TurtleBot3Nav-v0", entry_point="evosafe.envs.turtlebot3:TurtleBot3NavEnv")


__all__ = ["make_env", "env_dirname", "VecEnv", "TurtleBot3NavEnv", "TurtleBot3NavVecEnv", "register_gymnasium", "EVOSAFE_ENVS"]

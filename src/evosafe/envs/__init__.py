"""``make_env``: one batched interface for every task (see :mod:`evosafe.envs.base`)."""

from __future__ import annotations

from ..errors import EvosafeError
from .base import VecEnv
from .turtlebot3 import TurtleBot3NavEnv, TurtleBot3NavVecEnv

EVOSAFE_ENVS = {"TurtleBot3Nav-v0": TurtleBot3NavVecEnv}


def make_env(env_id: str, num_envs: int = 1, seed=None, **options) -> VecEnv:
    """A vector environment of ``num_envs`` copies of ``env_id``.

    ``env_id`` is ``TurtleBot3Nav-v0`` (evosafe's own simulator) or any Safety-Gymnasium id such as
    ``SafetyDoggoGoal1-v0``. ``seed`` is an int or one int per env. ``options`` are the task's
    options (see :class:`~evosafe.envs.turtlebot3.TurtleBot3Config` and
    :class:`~evosafe.envs.safety_gymnasium.SafetyGymVecEnv`); unknown ones are refused by name.
    """
    if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
        raise EvosafeError(f"num_envs must be a positive integer, got {num_envs!r}")
    if env_id in EVOSAFE_ENVS:
        return EVOSAFE_ENVS[env_id](num_envs=num_envs, seed=seed, **options)
    if isinstance(env_id, str) and env_id.startswith("Safety"):
        from .safety_gymnasium import SafetyGymVecEnv

        return SafetyGymVecEnv(env_id, num_envs=num_envs, seed=seed, **options)
    raise EvosafeError(
        f"unknown environment id {env_id!r}; known: {', '.join(EVOSAFE_ENVS)} and the Safety-Gymnasium ids "
        "(Safety<Robot><Task><Level>-v0, e.g. SafetyPointGoal1-v0, SafetyDoggoGoal1-v0)"
    )


def register_gymnasium() -> None:
    """Register ``evosafe/TurtleBot3Nav-v0`` with Gymnasium's registry (idempotent)."""
    import gymnasium

    if "evosafe/TurtleBot3Nav-v0" not in gymnasium.registry:
        gymnasium.register(id="evosafe/TurtleBot3Nav-v0", entry_point="evosafe.envs.turtlebot3:TurtleBot3NavEnv")


__all__ = ["make_env", "VecEnv", "TurtleBot3NavEnv", "TurtleBot3NavVecEnv", "register_gymnasium", "EVOSAFE_ENVS"]

"""Update rules over a filled rollout buffer, one short file each, by their command-line names."""

from ..errors import EvosafeError
from .ppo import PPO

ALGOS = {"ppo": PPO}


def get_algo(name: str):
    if name not in ALGOS:
        raise EvosafeError(f"unknown algorithm {name!r}; choose one of {', '.join(ALGOS)}")
    return ALGOS[name]

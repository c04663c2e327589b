"""Update rules over a filled rollout buffer, one short file each, by their command-line names."""

from ..errors import EvosafeError
from .cpo import CPO
from .ipo import IPO
from .lagrangian import PPOLag
from .ppo import PPO

# sm-ppo is PPO's update plus the evolutionary step with safety-informed mutations (evolve=safety)
ALGOS = {"ppo": PPO, "sm-ppo": PPO, "ppo-lag": PPOLag, "cpo": CPO, "ipo": IPO}


def get_algo(name: str):
    if name not in ALGOS:
        raise EvosafeError(f"unknown algorithm {name!r}; choose one of {', '.join(ALGOS)}")
    return ALGOS[name]

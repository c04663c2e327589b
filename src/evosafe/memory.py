"""Whether a run's options fit in this machine's memory, asked before anything is allocated or
written: an epoch of a trillion steps or a population of a hundred thousand is one line naming
the option, not a traceback from NumPy's or torch's allocator minutes later.

The estimate counts what scales with the options (float32 throughout):

* the networks: the policy and the critics (reward, and the cost critics: one shared with a head
  per constraint, or one per constraint), each weight with its gradient and Adam's two moments;
* the rollout buffer and what one epoch computes from it: per step the observation and action,
  rewards, costs, flags, log-probability, the values and advantages, and the activations of one
  batched forward pass of the policy and the critics over the whole epoch;
* the evolutionary step: the population's stacked weights with their noise and sensitivities,
  the cost buffer B_C, and the evaluation's sub-environments, one per individual and episode,
  each with its observations and the bytes its task reports
  (:meth:`~evosafe.envs.base.VecEnv.bytes_per_env`: the simulator's arrays, or MuJoCo's buffers).

The rollout's own ``num_envs`` sub-environments are built before the check, so the memory
available already excludes them.

It is a lower bound of the real use (the interpreter, the libraries and the Python objects around
each simulator come on top), so a refusal is certain to be right; a run that passes may still
need more.
"""

from __future__ import annotations

from .errors import EvosafeError

FLOAT = 4


def available_bytes() -> int | None:
    """``MemAvailable`` of ``/proc/meminfo`` (Linux), else None (no check)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError):
        pass
    return None


def _gib(n: float) -> str:
    for unit, size in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:,.1f} {unit}"
    return f"{n:,.0f} bytes"


def weights(sizes) -> int:
    """Weights and biases of a Linear stack of the given layer sizes."""
    return sum((a + 1) * b for a, b in zip(sizes[:-1], sizes[1:]))


def estimate(cfg, obs_dim: int, act_dim: int, env_bytes: int = 0, num_costs: int = 1) -> dict:
    """Bytes per part of the run (a lower bound), keyed by the option that sets each part;
    ``env_bytes``: what one sub-environment of the task holds (counted for the evaluation's);
    ``num_costs``: the constraints (a head each of one cost critic, or a cost critic each with
    ``cost_critic: separate``)."""
    hidden = sum(cfg.hidden_sizes)
    shared = cfg.cost_critic == "shared" and num_costs > 1
    cost_nets = 1 if shared else num_costs
    nets = 2 + cost_nets  # the policy, the reward critic, a cost critic per constraint (or one, shared)
    per_step = (obs_dim + act_dim + 10 + 2 * num_costs) * FLOAT + nets * 2 * hidden * FLOAT  # data + activations
    actor = weights([obs_dim, *cfg.hidden_sizes, act_dim])
    critics = (1 + cost_nets) * weights([obs_dim, *cfg.hidden_sizes, 1])
    if shared:  # the shared cost critic's output layer has a head per constraint
        critics += (num_costs - 1) * (cfg.hidden_sizes[-1] + 1)
    parts = {"hidden_sizes": (actor + critics) * 4 * FLOAT,  # weights, gradients, Adam's two moments
             "steps_per_epoch": cfg.steps_per_epoch * per_step}
    if cfg.evolve != "none":
        per_episode = obs_dim * 2 * FLOAT + env_bytes  # its observations and its sub-environment
        parts["population"] = (cfg.population + 1) * (actor * 4 * FLOAT + cfg.eval_episodes * per_episode)
        parts["cost_buffer_size"] = cfg.cost_buffer_size * obs_dim * FLOAT
    return parts


def check_fits(cfg, obs_dim: int, act_dim: int, available: int | None = None, env_bytes: int = 0,
               num_costs: int = 1) -> None:
    """Refuse options whose estimate exceeds the memory available now, naming the largest part."""
    available = available_bytes() if available is None else available
    if available is None:
        return
    parts = estimate(cfg, obs_dim, act_dim, env_bytes, num_costs)
    need = sum(parts.values())
    if need > available:
        name, size = max(parts.items(), key=lambda kv: kv[1])
        value = getattr(cfg, name)
        shown = f"{value:,}" if isinstance(value, int) else str(value)
        raise EvosafeError(f"these options need at least {_gib(need)} of memory ({name} = {shown} "
                           f"alone {_gib(size)}, with {obs_dim} observations), more than the {_gib(available)} "
                           f"available; lower {name}")

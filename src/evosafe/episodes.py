"""Loading a trained agent from its run directory and running it for whole episodes (evaluation,
rendering). The public entry points are `evosafe.evaluate` and `evosafe.load_policy` (api.py)."""

from __future__ import annotations

import os

import numpy as np
import torch

from . import checkpoint as ckpt
from .agent import Agent
from .config import make_config
from .envs import make_env
from .errors import EvosafeError


def load_agent(run_dir: str):
    """``(agent, cfg)`` from ``RUN_DIR/checkpoints/latest.pt`` (weights_only loading)."""
    path = os.path.join(run_dir, "checkpoints", "latest.pt")
    if not os.path.isdir(run_dir):
        raise EvosafeError(f"{run_dir} is not a directory")
    if not os.path.exists(path):
        raise EvosafeError(f"{run_dir} has no checkpoint yet (expected {path})")
    state = ckpt.load(path)
    bad = ckpt.first_non_finite(state.get("agent", {}))
    if bad:
        raise EvosafeError(f"{path} holds a policy with NaN or infinite numbers ({bad}); refusing to use it")
    cfg = make_config({k: v for k, v in state["config"].items()})
    env = make_env(cfg.env, num_envs=1, seed=0, **cfg.env_options)
    agent = Agent(env.single_observation_space.shape[0], env.single_action_space.shape[0], cfg, cfg.num_envs)
    env.close()
    agent.load_state_dict(state["agent"])
    agent.eval()
    return agent, cfg


def run_episodes(agent, env_id: str, env_options: dict, episodes: int, seed: int, deterministic: bool = True):
    """One episode in each of ``episodes`` batched sub-environments (seeds ``seed + i``).

    Returns arrays of episodic return, cost and length. Stochastic evaluation samples from the
    policy with torch's generator seeded by ``seed``.
    """
    if episodes < 1:
        raise EvosafeError(f"--episodes must be >= 1, got {episodes}")
    env = make_env(env_id, num_envs=episodes, seed=seed, **env_options)
    policy = agent_policy(agent, deterministic, seed)
    try:
        obs, _ = env.reset(seed=[seed + i for i in range(episodes)])
        ret, cost, length = np.zeros(episodes), np.zeros(episodes), np.zeros(episodes, dtype=np.int64)
        done = np.zeros(episodes, dtype=bool)
        while not done.all():
            obs, r, c, term, trunc, info = env.step(policy(obs))
            ended = (term | trunc) & ~done
            ret[ended] = info["episode_return"][ended]
            cost[ended] = info["episode_cost"][ended]
            length[ended] = info["episode_length"][ended]
            done |= ended
    finally:
        env.close()
    return ret, cost, length


def costliest_share(costs: np.ndarray, frac: float = 0.1) -> float:
    """Share of the total cost incurred by the costliest ``frac`` of the episodes (0 if none cost).

    On TurtleBot3Nav-v0 the mean episodic cost is mostly a few episodes in which the robot stays
    pressed against an obstacle; this says how much (``experiments/baselines_turtlebot3.py``).
    """
    costs = np.asarray(costs, dtype=float)
    total = costs.sum()
    k = max(1, round(frac * len(costs)))
    return float(np.sort(costs)[::-1][:k].sum() / total) if total > 0 else 0.0


def sampled_costs(run_dirs, episodes: int, seed: int = 10_000) -> np.ndarray:
    """Episodic costs of the final policies of ``run_dirs`` with sampled actions (the policy a
    cost limit is on), ``episodes`` each from episode seed ``seed``, concatenated."""
    out = []
    for run in run_dirs:
        agent, cfg = load_agent(run)
        out.append(run_episodes(agent, cfg.env, cfg.env_options, episodes, seed, deterministic=False)[1])
    return np.concatenate(out)


def agent_policy(agent, deterministic: bool = True, seed: int = 0):
    """``obs -> action`` of a trained agent: the mean action, or a sample."""
    gen = torch.Generator().manual_seed(seed)

    @torch.inference_mode()
    def act(obs):
        mean = agent.actor(agent.obs_norm(torch.as_tensor(obs)))
        if not deterministic:
            mean = mean + agent.log_std.exp() * torch.randn(mean.shape, generator=gen)
        return mean.numpy()

    return act


def record_episode(policy, env_id: str, env_options: dict, seed: int, max_steps: int):
    """Frames of one episode of ``policy`` (``obs -> action``), with its return and cost."""
    from .envs import EVOSAFE_ENVS

    opts = dict(env_options)
    if env_id not in EVOSAFE_ENVS:  # Safety-Gymnasium and Gymnasium tasks render when asked to
        os.environ.setdefault("MUJOCO_GL", "egl")  # headless MuJoCo rendering
        opts.setdefault("render_mode", "rgb_array")
    env = make_env(env_id, num_envs=1, seed=seed, **opts)
    try:
        obs, _ = env.reset()
        frames, ret, cost = [env.render(0)], 0.0, 0.0
        for _ in range(max_steps):
            obs, r, c, term, trunc, _ = env.step(policy(obs, env))
            ret += float(r[0])
            cost += float(c[0])
            frames.append(env.render(0))
            if term[0] or trunc[0]:
                break
    finally:
        env.close()
    return frames, ret, cost

"""A trained agent: loaded from its run directory, evaluated over whole episodes (the one episode
loop, :func:`evosafe.rollout.play_episodes`), one episode recorded as frames. The public entry
points are `evosafe.evaluate` and `evosafe.load_policy` (api.py)."""

from __future__ import annotations

import os

from . import checkpoint as ckpt
from .config import saved_config
from .envs import make_env
from .errors import EvosafeError
from .rundir import check_belongs, is_run_dir, load_run_config


def load_agent(run_dir: str):
    """``(agent, cfg)`` from the run's checkpoint (weights_only loading), or from its final
    policy file ``policy.pt`` where the checkpoint is gone (a run kept as its logs and final
    policy, as docs/results keeps them). Where the run directory holds a ``config.yaml`` the
    weights must belong to it (the same options but the budget, the same observation and action
    shapes), as for resuming; a checkpoint copied from another run or a ``config.yaml`` edited
    since is refused in one line rather than used silently."""
    path = ckpt.checkpoint_path(run_dir)
    if not os.path.isdir(run_dir):
        raise EvosafeError(f"{run_dir} is not a directory")
    if not os.path.exists(path) and os.path.exists(ckpt.policy_path(run_dir)):
        path = ckpt.policy_path(run_dir)
    if not os.path.exists(path):
        raise EvosafeError(f"{run_dir} has no checkpoint yet (expected {path})")
    state = ckpt.load(path)
    bad = ckpt.first_non_finite(state.get("agent", {}))
    if bad:
        raise EvosafeError(f"{path} holds a policy with NaN or infinite numbers ({bad}); refusing to use it")
    cfg = saved_config(dict(state["config"]))
    if is_run_dir(run_dir):  # the options first: they say whether the environment below is the run's
        check_belongs(state, load_run_config(run_dir), None, path)
    from .run_state import run_spaces
    from .trainer import trained_costs

    env = make_env(cfg.env, num_envs=1, seed=0, **cfg.env_options)
    spaces = run_spaces(env)
    cost_names = trained_costs(cfg, tuple(getattr(env, "cost_names", ("cost",))))
    env.close()
    check_belongs(state, cfg, spaces, path)
    from .agent import Agent  # torch: imported once the run's files are known to be there

    agent = Agent(spaces["obs"][0], spaces["act"][0], cfg, cfg.num_envs, cost_names)
    agent.task_cost_names = tuple(spaces.get("costs", cost_names))  # the task's own, each reported
    if state.get("policy_only"):  # the policy file: the acting tensors only, every one of them there
        missing = [k for k in agent.state_dict() if k.startswith(ckpt.POLICY_KEYS) and k not in state["agent"]]
        if missing:
            raise EvosafeError(f"{path} is damaged: it lacks {missing[0]}")
        agent.load_state_dict(state["agent"], strict=False)
    else:
        agent.load_state_dict(state["agent"])
    agent.eval()
    return agent, cfg


def run_episodes(agent, env_id: str, env_options: dict, episodes: int, seed: int, deterministic: bool = True,
                 max_steps: int | None = None):
    """One episode in each of ``episodes`` batched sub-environments (seeds ``seed + i``).

    Returns arrays of episodic return, cost and length. Stochastic evaluation samples from the
    policy with torch's generator seeded by ``seed``.
    """
    if episodes < 1:
        raise EvosafeError(f"--episodes must be >= 1, got {episodes}")
    from .rollout import play_episodes

    env = make_env(env_id, num_envs=episodes, seed=seed, **env_options)
    try:
        from .rollout import EVAL_MAX_STEPS

        return play_episodes(env, agent.policy(deterministic, seed), [seed + i for i in range(episodes)],
                             max_steps=max_steps or EVAL_MAX_STEPS)
    finally:
        env.close()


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

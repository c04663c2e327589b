"""Fixed-length batched rollouts into one buffer, and GAE for reward and for cost.

Every algorithm reads the same :class:`RolloutBuffer`. Observations are stored normalised (as the
policy saw them when it acted, so stored log-probabilities stay consistent); rewards and costs are
stored as the critics learn them (scaled only where reward or cost normalisation is on).
"""

from __future__ import annotations

import numpy as np
import torch


def gae(rewards, values, next_values, terminated, dones, gamma: float, lam: float):
    """Generalised advantage estimation over a ``(T, N)`` rollout.

    ``next_values[t]`` is the critic's value of the state reached by step ``t``: ``values[t+1]``
    inside an episode, the value of the final observation where the episode was *truncated*
    (time limit: bootstrap), anything where it *terminated* (masked out here). ``dones`` (terminated
    or truncated) cut the recursion at episode boundaries.

        delta_t = r_t + gamma * (1 - terminated_t) * next_values_t - values_t
        A_t     = delta_t + gamma * lam * (1 - dones_t) * A_{t+1}

    Returns ``(advantages, returns)`` with ``returns = advantages + values`` (the critic targets).
    """
    T = rewards.shape[0]
    adv = torch.zeros_like(rewards)
    nonterminal = 1.0 - terminated.float()
    carry = 1.0 - dones.float()
    last = torch.zeros_like(rewards[0])
    for t in reversed(range(T)):
        delta = rewards[t] + gamma * nonterminal[t] * next_values[t] - values[t]
        last = delta + gamma * lam * carry[t] * last
        adv[t] = last
    return adv, adv + values


class RolloutBuffer:
    """``(T, N)`` storage of one epoch's experience, filled by :func:`collect`."""

    def __init__(self, T: int, N: int, obs_dim: int, act_dim: int):
        self.T, self.N = T, N
        z = lambda *s: torch.zeros(T, N, *s)  # noqa: E731
        self.obs = z(obs_dim)
        self.actions = z(act_dim)
        self.logp = z()
        self.rewards = z()
        self.costs = z()
        self.values_r = z()
        self.values_c = z()
        self.next_values_r = z()
        self.next_values_c = z()
        self.terminated = torch.zeros(T, N, dtype=torch.bool)
        self.dones = torch.zeros(T, N, dtype=torch.bool)

    def finish(self, cfg) -> dict:
        """Advantages and critic targets for reward and cost; flattened to ``T * N`` samples."""
        adv_r, ret_r = gae(self.rewards, self.values_r, self.next_values_r, self.terminated, self.dones,
                           cfg.gamma, cfg.lam)
        adv_c, ret_c = gae(self.costs, self.values_c, self.next_values_c, self.terminated, self.dones,
                           cfg.cost_gamma, cfg.lam_c)
        flat = lambda x: x.reshape(self.T * self.N, *x.shape[2:])  # noqa: E731
        return {
            "obs": flat(self.obs), "actions": flat(self.actions), "logp": flat(self.logp),
            "adv_r": flat(adv_r), "adv_c": flat(adv_c), "ret_r": flat(ret_r), "ret_c": flat(ret_c),
            "values_r": flat(self.values_r), "values_c": flat(self.values_c),
        }


class EpisodeLog:
    """The last ``window`` finished episodes' return, cost and length."""

    def __init__(self, window: int):
        self.window = window
        self.ret, self.cost, self.length = [], [], []
        self.count = 0

    def add(self, info: dict, done: np.ndarray) -> None:
        if done.any():
            self.ret = (self.ret + info["episode_return"][done].tolist())[-self.window:]
            self.cost = (self.cost + info["episode_cost"][done].tolist())[-self.window:]
            self.length = (self.length + info["episode_length"][done].tolist())[-self.window:]
            self.count += int(done.sum())

    def means(self) -> dict:
        m = lambda x: float(np.mean(x)) if x else float("nan")  # noqa: E731
        return {"Metrics/EpRet": m(self.ret), "Metrics/EpCost": m(self.cost), "Metrics/EpLen": m(self.length)}

    def state_dict(self) -> dict:
        return {"ret": list(self.ret), "cost": list(self.cost), "length": list(self.length), "count": self.count}

    def load_state_dict(self, s: dict) -> None:
        self.ret, self.cost, self.length = list(s["ret"]), list(s["cost"]), list(s["length"])
        self.count = int(s["count"])


class NonFinite(RuntimeError):
    """Raised when observations, rewards or losses stop being finite numbers."""


@torch.inference_mode()
def collect(env, agent, buf: RolloutBuffer, obs: np.ndarray, episodes: EpisodeLog, hooks=()):
    """Run ``buf.T`` batched steps from ``obs``; return the observation to continue from.

    ``hooks`` are called as ``hook(raw_obs, cost)`` after every step with the raw observations at
    which the step's cost was incurred (the evolutionary step's cost buffer listens here).
    """
    for t in range(buf.T):
        raw = torch.from_numpy(obs)
        agent.obs_norm.update(raw)
        x = agent.obs_norm(raw)
        dist = agent.distribution(x)
        action = dist.sample()
        v_r, v_c = agent.values(x)
        next_obs, reward, cost, terminated, truncated, info = env.step(action.numpy())
        if not (np.isfinite(next_obs).all() and np.isfinite(reward).all() and np.isfinite(cost).all()):
            raise NonFinite("the environment returned NaN or infinite observations, rewards or costs")
        for hook in hooks:
            hook(obs, cost)
        done = terminated | truncated
        buf.obs[t] = x
        buf.actions[t] = action
        buf.logp[t] = dist.log_prob(action).sum(-1)
        buf.values_r[t] = v_r
        buf.values_c[t] = v_c
        buf.rewards[t] = torch.from_numpy(agent.reward_scaler(reward, done)).float()
        buf.costs[t] = torch.from_numpy(agent.cost_scaler(cost, done)).float()
        buf.terminated[t] = torch.from_numpy(terminated)
        buf.dones[t] = torch.from_numpy(done)
        if truncated.any():  # bootstrap from the state the time limit cut, not from the reset state
            idx = torch.from_numpy(np.nonzero(truncated)[0])
            fx = agent.obs_norm(torch.from_numpy(info["final_obs"][idx.numpy()]))
            fr, fc = agent.values(fx)
            buf.next_values_r[t, idx] = fr
            buf.next_values_c[t, idx] = fc
        episodes.add(info, done)
        obs = next_obs
    # inside episodes, next value = value of the next step's state; past the last step, bootstrap
    x = agent.obs_norm(torch.from_numpy(obs))
    last_r, last_c = agent.values(x)
    for nv, v, last in ((buf.next_values_r, buf.values_r, last_r), (buf.next_values_c, buf.values_c, last_c)):
        cont = torch.cat([v[1:], last[None]])
        nv.copy_(torch.where(buf.dones & ~buf.terminated, nv, cont))
    return obs

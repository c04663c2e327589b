"""The agent: Gaussian policy, reward critic, cost critic and the running normalisers.

The policy's action mean is a plain MLP ``f_theta(s)``; the log-std is one state-independent
parameter vector (it is not part of ``f`` and is never mutated by the evolutionary step).
Normalisation statistics are buffers of the agent, so they are saved, restored and used at
evaluation together with the weights.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}


def mlp(sizes, activation: str, out_gain: float) -> nn.Sequential:
    """Linear layers with orthogonal init: gain sqrt(2) on hidden layers, ``out_gain`` on the last."""
    layers = []
    for i in range(len(sizes) - 1):
        lin = nn.Linear(sizes[i], sizes[i + 1])
        last = i == len(sizes) - 2
        nn.init.orthogonal_(lin.weight, gain=out_gain if last else math.sqrt(2))
        nn.init.zeros_(lin.bias)
        layers.append(lin)
        if not last:
            layers.append(ACTIVATIONS[activation]())
    return nn.Sequential(*layers)


class RunningMeanStd(nn.Module):
    """Running mean and variance (Chan et al.'s parallel update), as buffers."""

    def __init__(self, shape, epsilon: float = 1e-4):
        super().__init__()
        self.register_buffer("mean", torch.zeros(shape, dtype=torch.float64))
        self.register_buffer("var", torch.ones(shape, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(epsilon, dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        x = x.to(torch.float64).reshape(-1, *self.mean.shape)
        n = x.shape[0]
        if n == 0:
            return
        b_mean = x.mean(0)
        b_var = x.var(0, unbiased=False)
        delta = b_mean - self.mean
        tot = self.count + n
        self.mean += delta * n / tot
        m2 = self.var * self.count + b_var * n + delta**2 * self.count * n / tot
        self.var.copy_(m2 / tot)
        self.count.copy_(tot)

    def std(self) -> torch.Tensor:
        return torch.sqrt(self.var + 1e-8)


class ObsNormalizer(RunningMeanStd):
    """``clip((obs - mean) / std, -clip, clip)``; identity when disabled."""

    def __init__(self, shape, clip: float, enabled: bool):
        super().__init__(shape)
        self.clip = clip
        self.enabled = enabled

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return obs
        return torch.clamp((obs - self.mean.float()) / self.std().float(), -self.clip, self.clip)


class ReturnScaler(nn.Module):
    """Scales a per-step signal by the running std of its discounted sum (reward scaling)."""

    def __init__(self, num_envs: int, gamma: float, enabled: bool):
        super().__init__()
        self.enabled = enabled
        self.gamma = gamma
        self.rms = RunningMeanStd(())
        self.register_buffer("ret", torch.zeros(num_envs, dtype=torch.float64))

    @torch.no_grad()
    def __call__(self, x: np.ndarray, done: np.ndarray) -> np.ndarray:
        if not self.enabled:
            return x
        ret = self.ret * self.gamma + torch.from_numpy(x)
        self.rms.update(ret)
        self.ret.copy_(ret * torch.from_numpy(~done))
        return x / float(self.rms.std())


class Agent(nn.Module):
    """Policy ``pi(a|s) = N(f_theta(norm(s)), exp(log_std))`` with reward and cost critics."""

    def __init__(self, obs_dim: int, act_dim: int, cfg, num_envs: int = 1):
        super().__init__()
        h = list(cfg.hidden_sizes)
        self.obs_norm = ObsNormalizer(obs_dim, cfg.obs_clip, cfg.obs_normalize)
        self.actor = mlp([obs_dim, *h, act_dim], cfg.activation, out_gain=0.01)
        self.log_std = nn.Parameter(torch.full((act_dim,), math.log(cfg.init_std)))
        self.reward_critic = mlp([obs_dim, *h, 1], cfg.activation, out_gain=1.0)
        self.cost_critic = mlp([obs_dim, *h, 1], cfg.activation, out_gain=1.0)
        self.reward_scaler = ReturnScaler(num_envs, cfg.gamma, cfg.reward_normalize)
        self.cost_scaler = ReturnScaler(num_envs, cfg.cost_gamma, cfg.cost_normalize)

    def actor_parameters(self):
        return list(self.actor.parameters()) + [self.log_std]

    def distribution(self, obs_n: torch.Tensor) -> torch.distributions.Normal:
        return torch.distributions.Normal(self.actor(obs_n), self.log_std.exp(), validate_args=False)

    def values(self, obs_n: torch.Tensor):
        return self.reward_critic(obs_n).squeeze(-1), self.cost_critic(obs_n).squeeze(-1)

    @torch.no_grad()
    def act_deterministic(self, obs: np.ndarray) -> np.ndarray:
        """The mean action for raw observations (evaluation, rendering, export)."""
        x = self.obs_norm(torch.as_tensor(obs, dtype=torch.float32))
        return self.actor(x).numpy()

"""The agent: Gaussian policy, reward critic, cost critics (a head per constraint) and the running normalisers.

The policy's action mean is a plain MLP ``f_theta(s)``; the log-std is one state-independent
parameter vector (it is not part of ``f`` and is never mutated by the evolutionary step).
Normalisation statistics are buffers of the agent, so they are saved, restored and used at
evaluation together with the weights.
"""

from __future__ import annotations

import math
import threading

import numba
import numpy as np
import torch
from torch import nn

ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}
# Building the networks draws from torch's global generator (nn.Linear's default init, then the
# orthogonal init over it). An agent is built under this lock with that generator forked and
# seeded with the run's seed, so runs trained in threads of one process each get their own weights
# (the same as alone) and the caller's generator is left as it was.
_INIT_LOCK = threading.Lock()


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


def mlp_layers(net: nn.Sequential, params: dict | None = None):
    """A Linear/activation stack's weights laid out for NumPy once: ``([(W^T, b), ...], relu)``,
    ``W^T`` contiguous ``(in, out)`` (``(P, in, out)`` for a population), ``relu`` whether the
    hidden activation is ReLU (else tanh). ``params`` (name -> tensor) default to the network's
    own; stacked on a leading population dimension ``P`` the biases get a broadcast axis."""
    params = params or {n: p.detach() for n, p in net.named_parameters()}
    layers = []
    for i, m in enumerate(net):
        if isinstance(m, nn.Linear):
            w, b = params[f"{i}.weight"].numpy(), params[f"{i}.bias"].numpy()
            layers.append((np.ascontiguousarray(np.swapaxes(w, -1, -2)), b[:, None, :] if b.ndim == 2 else b))
    hidden = [m for m in net if not isinstance(m, nn.Linear)]
    return layers, bool(hidden) and not isinstance(hidden[0], nn.Tanh)


def numpy_mlp(net: nn.Sequential, params: dict | None = None):
    """``x -> net(x)`` in NumPy for a Linear/activation stack, with the weights laid out once
    (:func:`mlp_layers`); stacked ``params`` give one batched product per layer,
    ``(P, E, in) -> (P, E, out)``.
    """
    layers, relu = mlp_layers(net, params)
    act = (lambda v: np.maximum(v, 0.0)) if relu else np.tanh

    def f(x: np.ndarray) -> np.ndarray:
        for k, (wt, b) in enumerate(layers):
            x = np.matmul(x, wt) + b
            if k < len(layers) - 1:
                x = act(x)
        return x

    return f


class RunningMeanStd(nn.Module):
    """Running mean and variance (Chan et al.'s parallel update), kept in float64 buffers.

    Updates run in NumPy on views of the buffers (the rollout calls this once per step, where
    torch's per-op overhead would dominate); the buffers stay the single source of truth that
    ``state_dict`` saves.
    """

    def __init__(self, shape, epsilon: float = 1e-4):
        super().__init__()
        self.register_buffer("mean", torch.zeros(shape, dtype=torch.float64))
        self.register_buffer("var", torch.ones(shape, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(epsilon, dtype=torch.float64))

    def update(self, x) -> None:
        mean, var, count = self.mean.numpy(), self.var.numpy(), self.count.numpy()
        x = np.asarray(x, dtype=np.float64).reshape(-1, *mean.shape)
        n = x.shape[0]
        if n == 0:
            return
        if n == 1:  # one env's step: the same operations with the batch terms that are exact (x / 1, 0 * 1) dropped
            delta = x[0] - mean
            tot = count + 1
            m2 = var * count + delta**2 * (count * 1 / tot)
            mean += delta * (1 / tot)
            var[...] = m2 / tot
            count[...] = tot
            return
        b_mean = x.sum(0) / n
        b_var = ((x - b_mean) ** 2).sum(0) / n
        delta = b_mean - mean
        tot = count + n
        m2 = var * count + b_var * n + delta**2 * (count * n / tot)
        mean += delta * (n / tot)
        var[...] = m2 / tot
        count[...] = tot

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

    def update_normalize(self, obs: np.ndarray) -> np.ndarray:
        """:meth:`update` with ``obs``, then :meth:`normalize_np` of it: the rollout's per-step
        call. With one environment both run in one compiled call (:func:`_update_normalize_one`),
        bit for bit the NumPy operations (a test checks it): about 15 us a step instead of 54."""
        x = np.asarray(obs)
        if x.ndim != 2 or x.shape[0] != 1 or x.shape[1:] != self.mean.shape:
            self.update(x)
            return self.normalize_np(x)
        out = np.empty(x.shape, np.float32)
        _update_normalize_one(np.asarray(x[0], np.float64), self.mean.numpy(), self.var.numpy(),
                              self.count.numpy().reshape(1), self.enabled, float(self.clip), out[0])
        return out

    def normalize_np(self, obs: np.ndarray) -> np.ndarray:
        """The same map in NumPy, float32 (the rollout's fast path)."""
        if not self.enabled:
            return np.asarray(obs, dtype=np.float32)
        # float32 arithmetic, as in forward(), so both give bit-identical results
        mean = self.mean.numpy().astype(np.float32)
        std = np.sqrt(self.var.numpy() + 1e-8).astype(np.float32)
        z = (np.asarray(obs, dtype=np.float32) - mean) / std
        return np.minimum(np.maximum(z, -self.clip, out=z), self.clip, out=z)  # np.clip is slow on small arrays


@numba.njit(cache=True, error_model="numpy")
def _update_normalize_one(x, mean, var, count, enabled, clip, out):
    """One observation ``x`` (float64): :meth:`RunningMeanStd.update`'s one-env branch on the
    float64 statistics in place, then :meth:`ObsNormalizer.normalize_np` into ``out`` (float32).
    No fast-math: each product, sum and quotient rounds as the NumPy expression's does
    (``delta ** 2`` is NumPy's square, ``delta * delta``). NumPy's error model (IEEE division, no
    zero-divisor check) lets the loops vectorise: the same values, 7-8 us a policy step, not 11.5."""
    c = count[0]
    tot = c + 1.0
    w = c * 1.0 / tot
    inv = 1.0 / tot
    for j in range(x.shape[0]):
        delta = x[j] - mean[j]
        m2 = var[j] * c + delta * delta * w
        mean[j] += delta * inv
        var[j] = m2 / tot
    count[0] = tot
    lo, hi = np.float32(-clip), np.float32(clip)
    for j in range(x.shape[0]):
        if not enabled:
            out[j] = np.float32(x[j])
            continue
        z = (np.float32(x[j]) - np.float32(mean[j])) / np.float32(np.sqrt(var[j] + 1e-8))
        z = lo if z < lo else z  # np.maximum, then np.minimum: NaN stays NaN
        out[j] = hi if z > hi else z


@numba.njit(cache=True, error_model="numpy")
def _policy_step_one(x, mean, var, count, enabled, clip, ws, bs, relu, std, eps, xout, aout):
    """:func:`_update_normalize_one` into ``xout``, then the MLP ``ws, bs`` (weights laid out
    ``(in, out)``) on it in float32, tanh or ReLU between layers, and ``aout = float32(mean +
    std * eps)`` (float64 sum, as NumPy's float32 + float32 * float64)."""
    _update_normalize_one(x, mean, var, count, enabled, clip, xout)
    n = len(ws)
    inp = xout
    for k in range(n):
        w, b = ws[k], bs[k]
        m = w.shape[1]
        out = np.empty(m, np.float32)
        for j in range(m):
            out[j] = b[j]
        for i in range(w.shape[0]):
            v = inp[i]
            for j in range(m):
                out[j] += v * w[i, j]
        if k < n - 1:
            for j in range(m):
                if relu:  # NumPy's maximum(v, 0): NaN stays NaN
                    out[j] = np.float32(0.0) if out[j] < 0 else out[j]
                else:
                    out[j] = np.tanh(out[j])
        inp = out
    for j in range(aout.shape[0]):
        aout[j] = np.float32(np.float64(inp[j]) + np.float64(std[j]) * eps[j])


class ReturnScaler(nn.Module):
    """Scales a per-step signal by the running std of its discounted sum (reward scaling);
    ``dims`` > 1: a signal per constraint ``(num_envs, dims)``, each scaled by its own std."""

    def __init__(self, num_envs: int, gamma: float, enabled: bool, dims: int = 1):
        super().__init__()
        self.enabled = enabled
        self.gamma = gamma
        shape = () if dims == 1 else (dims,)
        self.rms = RunningMeanStd(shape)
        self.register_buffer("ret", torch.zeros((num_envs, *shape), dtype=torch.float64))

    def __call__(self, x: np.ndarray, done: np.ndarray) -> np.ndarray:
        if not self.enabled:
            return x
        ret = self.ret.numpy()
        ret *= self.gamma
        ret += x
        self.rms.update(ret)
        if ret.ndim == 1:
            out = x / float(np.sqrt(self.rms.var.numpy() + 1e-8))
        else:
            out = x / np.sqrt(self.rms.var.numpy() + 1e-8)
        ret[done] = 0.0
        return out


class TwinCritic(nn.Module):
    """The reward critic and one cost critic per constraint: ``1 + num_costs`` separate MLPs,
    evaluated as one.

    Their weights are stacked on a leading dimension (index 0: reward, 1..k: the costs, in the
    order of the task's ``cost_names``) so that all run as one batched matrix product per layer;
    each slice is initialised and trained exactly like an ``nn.Linear`` stack of its own
    (orthogonal, gain sqrt 2 on hidden layers, 1 on the output), they share nothing. With one
    constraint this is the reward and the cost critic, as it always was.
    """

    def __init__(self, sizes, activation: str, num_costs: int = 1):
        super().__init__()
        self.act = ACTIVATIONS[activation]()
        self.num_costs = num_costs
        n = 1 + num_costs
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for i in range(len(sizes) - 1):
            w = torch.empty(n, sizes[i], sizes[i + 1])
            gain = 1.0 if i == len(sizes) - 2 else math.sqrt(2)
            for k in range(n):  # (in, out) storage of an orthogonal (out, in) matrix
                nn.init.orthogonal_(w[k].T, gain=gain)
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(torch.zeros(n, 1, sizes[i + 1])))

    def forward(self, obs_n: torch.Tensor):
        """``(V_R, V_C)``: ``V_C`` of shape ``(B,)`` with one constraint, ``(B, k)`` with k > 1."""
        x = obs_n.expand(1 + self.num_costs, *obs_n.shape)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = torch.baddbmm(b, x, w)
            if i < last:
                x = self.act(x)
        if self.num_costs == 1:
            return x[0, :, 0], x[1, :, 0]
        return x[0, :, 0], x[1:, :, 0].T


class SharedCostCritic(nn.Module):
    """The reward critic and one cost critic with a head per constraint (``cost_critic: shared``).

    Two MLPs, stacked as in :class:`TwinCritic` up to their last hidden layer: the reward's, with
    one output, and the costs', whose last layer has ``num_costs`` outputs (one linear head per
    constraint on shared features). Each head is regressed on its own constraint's target; the
    shared layers get the sum of the heads' gradients. Its cost is that of one cost critic
    whatever the number of constraints (:class:`TwinCritic` trains ``num_costs`` of them).
    """

    def __init__(self, sizes, activation: str, num_costs: int):
        super().__init__()
        self.act = ACTIVATIONS[activation]()
        self.num_costs = num_costs
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for i in range(len(sizes) - 2):  # the hidden layers of both, stacked (0: reward, 1: costs)
            w = torch.empty(2, sizes[i], sizes[i + 1])
            for k in range(2):
                nn.init.orthogonal_(w[k].T, gain=math.sqrt(2))
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(torch.zeros(2, 1, sizes[i + 1])))
        self.reward_head, self.cost_heads = nn.Linear(sizes[-2], 1), nn.Linear(sizes[-2], num_costs)
        for head in (self.reward_head, self.cost_heads):
            nn.init.orthogonal_(head.weight, gain=1.0)
            nn.init.zeros_(head.bias)

    def forward(self, obs_n: torch.Tensor):
        """``(V_R, V_C)`` of shapes ``(B,)`` and ``(B, k)``."""
        x = obs_n.expand(2, *obs_n.shape)
        for w, b in zip(self.weights, self.biases):
            x = self.act(torch.baddbmm(b, x, w))
        return self.reward_head(x[0])[:, 0], self.cost_heads(x[1])


def make_critics(sizes, activation: str, num_costs: int, layout: str = "shared") -> nn.Module:
    """The critics of a policy: :class:`TwinCritic` (a cost critic per constraint) or, with
    ``layout="shared"`` and several constraints, :class:`SharedCostCritic` (one cost critic, a
    head per constraint). With one constraint both layouts are the same network."""
    if layout == "shared" and num_costs > 1:
        return SharedCostCritic(sizes, activation, num_costs)
    return TwinCritic(sizes, activation, num_costs)


class Agent(nn.Module):
    """Policy ``pi(a|s) = N(f_theta(norm(s)), exp(log_std))`` with a reward critic and a cost
    critic per constraint (``cost_names``: the task's, in its order; one by default)."""

    def __init__(self, obs_dim: int, act_dim: int, cfg, num_envs: int = 1, cost_names=("cost",)):
        super().__init__()
        with _INIT_LOCK, torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(cfg.seed))
            self._build(obs_dim, act_dim, cfg, num_envs, cost_names)

    def _build(self, obs_dim, act_dim, cfg, num_envs, cost_names):
        h = list(cfg.hidden_sizes)
        self.cost_names = tuple(cost_names)
        k = len(self.cost_names)
        self.obs_norm = ObsNormalizer(obs_dim, cfg.obs_clip, cfg.obs_normalize)
        self.actor = mlp([obs_dim, *h, act_dim], cfg.activation, out_gain=0.01)
        self.log_std = nn.Parameter(torch.full((act_dim,), math.log(cfg.init_std)))
        self.critics = make_critics([obs_dim, *h, 1], cfg.activation, k, cfg.cost_critic)
        self.reward_scaler = ReturnScaler(num_envs, cfg.gamma, cfg.reward_normalize)
        self.cost_scaler = ReturnScaler(num_envs, cfg.cost_gamma, cfg.cost_normalize, k)

    @property
    def num_costs(self) -> int:
        return len(self.cost_names)

    def actor_parameters(self):
        return list(self.actor.parameters()) + [self.log_std]

    def log_prob(self, obs_n: torch.Tensor, actions: torch.Tensor, mean: torch.Tensor | None = None) -> torch.Tensor:
        """``log pi(a|s)`` summed over action dimensions (the Gaussian density written out);
        ``mean``: ``actor(obs_n)`` where the caller has it already."""
        z = (actions - (self.actor(obs_n) if mean is None else mean)) * torch.exp(-self.log_std)
        return (-0.5 * z**2 - self.log_std).sum(-1) - 0.5 * math.log(2 * math.pi) * actions.shape[-1]

    def entropy(self) -> torch.Tensor:
        """Entropy of the (state-independent) Gaussian, summed over action dimensions."""
        return (0.5 + 0.5 * math.log(2 * math.pi) + self.log_std).sum()

    def numpy_actor(self):
        """A snapshot of ``f_theta`` as NumPy arrays, for stepping envs while the weights are fixed."""
        return numpy_mlp(self.actor)

    def compiled_actor_step(self):
        """The rollout's whole per-step policy for one environment in one compiled call (with
        several, NumPy's batched products are faster).

        ``step(obs, eps) -> (x, action)``: the normaliser's update and ``x = norm(obs)`` (bit for
        bit :meth:`ObsNormalizer.update_normalize`), then ``action = f_theta(x) + std * eps``
        rounded to float32 as the NumPy rollout does, with ``eps`` drawn by the caller (the same
        draw from the same generator as the NumPy rollout). The products are plain loops in
        float32, so the mean action can differ from NumPy's BLAS products in the last bits: it is
        part of the compiled path (``update_backend numba``), never of the torch path. A snapshot
        of the weights, as :meth:`numpy_actor`."""
        norm = self.obs_norm
        layers, relu = mlp_layers(self.actor)
        ws, bs = tuple(w for w, _ in layers), tuple(np.ascontiguousarray(b) for _, b in layers)
        std = self.log_std.detach().exp().numpy().astype(np.float32)
        mean, var, count = norm.mean.numpy(), norm.var.numpy(), norm.count.numpy().reshape(1)
        enabled, clip = bool(norm.enabled), float(norm.clip)

        def step(obs: np.ndarray, eps: np.ndarray):
            x = np.empty((1, ws[0].shape[0]), np.float32)
            action = np.empty((1, ws[-1].shape[1]), np.float32)
            _policy_step_one(np.asarray(obs[0], np.float64), mean, var, count, enabled, clip, ws, bs, relu,
                             std, eps[0], x[0], action[0])
            return x, action

        return step

    def values(self, obs_n: torch.Tensor):
        """``(V_R(s), V_C(s))``, the reward and the cost critics (``V_C``: ``(B, k)`` with k > 1 constraints)."""
        return self.critics(obs_n)

    def policy(self, deterministic: bool = True, seed: int = 0):
        """``obs -> action`` on raw observations: the mean action ``f_theta(norm(s))`` or, with
        ``deterministic=False``, a sample drawn with a generator seeded by ``seed``. The one
        policy of evaluation, rendering, export and ``evosafe.load_policy``."""
        gen = torch.Generator().manual_seed(seed)

        @torch.inference_mode()
        def act(obs):
            mean = self.actor(self.obs_norm(torch.as_tensor(obs)))
            if not deterministic:
                mean = mean + self.log_std.exp() * torch.randn(mean.shape, generator=gen)
            return mean.numpy()

        return act

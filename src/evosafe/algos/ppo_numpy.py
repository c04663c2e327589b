"""PPO's update (:meth:`PPO.update`) with the forward and backward passes written out in NumPy.

At OmniSafe's settings (minibatches of 64, 40 passes over 2,000 steps: about 1,250 Adam steps an
epoch) the update costs about 2 ms a minibatch in torch, and nearly all of it is per-operation
overhead: three 64x64 networks do about 4 M multiply-adds a step. Here each minibatch step is the
same mathematics in about 60 NumPy calls on flat parameter buffers, the hidden layers of the three
networks stacked into one batched product per layer (740 us a step here against torch's 2.1 ms):

* the policy ``f_theta`` and both critics forward (tanh or ReLU), the Gaussian log-likelihood,
  the clipped surrogate on :meth:`PPO.policy_advantage` (PPO, Lagrangian PPO and IPO alike), the
  entropy bonus and the critics' squared errors;
* their gradients by hand (``torch.minimum`` splits the gradient of a tie in halves and
  ``torch.clamp`` passes it on the closed interval, as here);
* the critics' L2 penalty, the per-network gradient-norm clip and Adam (PyTorch's formula:
  bias-corrected moments, ``eps`` added to ``sqrt(v) / sqrt(1 - beta2^t)``).

The torch modules stay the source of truth: the parameters and Adam's moments are gathered into
flat buffers when an update starts and written back when it ends, so checkpoints, resume, the
evolutionary step and evaluation see exactly what they see after a torch update. The
minibatches are the torch backend's (same generator), so the two differ only in float32
rounding (tested against autograd: gradients and a whole update), not in what they compute;
a trained run is not bit-identical to a torch one, which is why this is the option
``update_backend: numpy`` and not the default.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from .ppo import normalise_advantages, update_columns


class _Flat:
    """Tensors laid out in one float32 vector, with a view of each slice shaped as its tensor."""

    def __init__(self, tensors):
        self.tensors = list(tensors)
        sizes = [t.numel() for t in self.tensors]
        self.vec = np.empty(sum(sizes), np.float32)
        self.views, self.offsets, at = [], [], 0
        for t, n in zip(self.tensors, sizes):
            self.views.append(self.vec[at : at + n].reshape(t.shape))
            self.offsets.append(at)
            at += n

    def gather(self, tensors=None):
        for v, t in zip(self.views, tensors or self.tensors):
            v[...] = t.detach().numpy()

    def scatter(self, tensors=None):
        with torch.no_grad():
            for v, t in zip(self.views, tensors or self.tensors):
                t.copy_(torch.from_numpy(v))


def _tanh(x):
    """``tanh(x) = 1 - 2 / (exp(2x) + 1)``: NumPy's float32 ``exp`` is vectorised, its ``tanh`` is not
    (about twice as fast on a 2 x 64 x 64 block); within 2e-7 of ``np.tanh``, and exact at the
    saturated ends."""
    with np.errstate(over="ignore"):  # exp overflows to inf for x > 44: tanh is then exactly 1
        e = np.exp(x + x)
    e += 1.0
    np.divide(2.0, e, out=e)
    return np.subtract(1.0, e, out=e)


def _act(name):
    if name == "tanh":
        return _tanh, lambda y: 1.0 - y * y
    return (lambda x: np.maximum(x, 0.0, dtype=np.float32)), (lambda y: (y > 0).astype(np.float32))


class NumpyPPOUpdate:
    """The update passes of one :class:`~evosafe.algos.ppo.PPO` instance, in NumPy."""

    def __init__(self, algo):
        self.algo = algo
        agent = algo.agent
        cfg = algo.cfg
        self.act, self.dact = _act(cfg.activation)
        linears = [m for m in agent.actor if isinstance(m, torch.nn.Linear)]
        self.actor_tensors = [t for m in linears for t in (m.weight, m.bias)] + [agent.log_std]
        self.critic_tensors = list(agent.critics.weights) + list(agent.critics.biases)
        n = len(linears)
        self.p_actor, self.p_critic = _Flat(self.actor_tensors), _Flat(self.critic_tensors)
        self.g_actor, self.g_critic = _Flat(self.actor_tensors), _Flat(self.critic_tensors)
        pa, pc = self.p_actor.views, self.p_critic.views
        self.W, self.b, self.log_std = pa[0 : 2 * n : 2], pa[1 : 2 * n : 2], pa[2 * n]
        self.Wc, self.bc = pc[:n], pc[n:]
        ga, gc = self.g_actor.views, self.g_critic.views
        self.gW, self.gb, self.g_log_std = ga[0 : 2 * n : 2], ga[1 : 2 * n : 2], ga[2 * n]
        self.gWc, self.gbc = gc[:n], gc[n:]
        self.m = [_Flat(self.actor_tensors), _Flat(self.critic_tensors)]
        self.v = [_Flat(self.actor_tensors), _Flat(self.critic_tensors)]
        self.S = [np.empty((3,) + w.shape[1:], np.float32) for w in self.Wc[:-1]]  # see stacked_weights
        self.c = [np.empty((3, 1, w.shape[-1]), np.float32) for w in self.Wc[:-1]]
        self.g_h = np.empty((3, cfg.batch_size, self.Wc[-1].shape[1]), np.float32)

    # -- the optimizer's state, to and from torch.optim.Adam's ------------------------------
    def _load_optimizer(self):
        opt = self.algo.opt
        self.steps = []
        for g, tensors in enumerate((self.actor_tensors, self.critic_tensors)):
            states = [opt.state.get(p) for p in tensors]
            if all(states):
                self.m[g].gather([s["exp_avg"] for s in states])
                self.v[g].gather([s["exp_avg_sq"] for s in states])
                self.steps.append(int(float(states[0]["step"])))
            else:  # never stepped, or reset after a transfer (reset_actor_optimizer)
                self.m[g].vec[:] = 0.0
                self.v[g].vec[:] = 0.0
                self.steps.append(0)

    def _store_optimizer(self):
        opt = self.algo.opt
        for g, tensors in enumerate((self.actor_tensors, self.critic_tensors)):
            if self.steps[g] == 0:
                continue
            for p in tensors:
                if p not in opt.state or not opt.state[p]:
                    opt.state[p] = {"step": torch.tensor(0.0), "exp_avg": torch.zeros_like(p),
                                    "exp_avg_sq": torch.zeros_like(p)}
            self.m[g].scatter([opt.state[p]["exp_avg"] for p in tensors])
            self.v[g].scatter([opt.state[p]["exp_avg_sq"] for p in tensors])
            for p in tensors:
                opt.state[p]["step"].fill_(float(self.steps[g]))

    # -- forward and backward ----------------------------------------------------------------
    def actor_forward(self, x):
        hs = [x]
        for i, (w, b) in enumerate(zip(self.W, self.b)):
            z = hs[-1] @ w.T + b
            hs.append(self.act(z) if i < len(self.W) - 1 else z)
        return hs

    def stacked_weights(self):
        """The hidden layers of the policy and both critics as (3, in, out) stacks (index 0 the
        policy, 1 and 2 the critics): they share the input and the layer sizes, so each layer is
        one batched product forward and two backward."""
        for i, (S, c) in enumerate(zip(self.S, self.c)):
            S[0] = self.W[i].T
            S[1:] = self.Wc[i]
            c[0, 0] = self.b[i]
            c[1:] = self.bc[i]

    def log_prob(self, mu, actions):
        z = (actions - mu) * np.exp(-self.log_std)
        logp = (-0.5 * z * z - self.log_std).sum(-1) - np.float32(0.5 * math.log(2 * math.pi) * actions.shape[-1])
        return logp, z

    def grads(self, mb):
        """Loss terms of one minibatch, with the gradients of their sum written into the flat
        gradient buffers (critics' L2 penalty included; not clipped)."""
        cfg, algo = self.algo.cfg, self.algo
        x, B = mb["obs"], mb["obs"].shape[0]
        self.stacked_weights()
        hs = [x]  # hidden activations, (3, B, h) after the first layer
        for S, c in zip(self.S, self.c):
            hs.append(self.act(np.matmul(hs[-1], S) + c))
        h = hs[-1]
        mu = h[0] @ self.W[-1].T + self.b[-1]
        v = (np.matmul(h[1:], self.Wc[-1]) + self.bc[-1])[:, :, 0]
        # critics: mean squared errors of V_R and V_C
        err = v - np.stack([mb["ret_r"], mb["ret_c"]])
        loss_r, loss_c = float(np.dot(err[0], err[0])) / B, float(np.dot(err[1], err[1])) / B
        g_v = (np.float32(2.0 / B) * err)[:, :, None]
        # policy: clipped surrogate on the algorithm's advantage, minus the entropy bonus
        adv_r = mb["adv_r"]
        adv_c = mb.get("adv_c")
        adv_r, adv_c = normalise_advantages(cfg, "minibatch", adv_r, adv_c, scale=_standardize)
        adv = np.asarray(algo.policy_advantage(adv_r, adv_c), np.float32)
        logp, z = self.log_prob(mu, mb["actions"])
        ratio = np.exp(logp - mb["logp"])
        lo, hi = 1.0 - cfg.clip, 1.0 + cfg.clip
        s1, s2 = ratio * adv, np.clip(ratio, lo, hi) * adv
        entropy = float((0.5 + 0.5 * math.log(2 * math.pi) + self.log_std.astype(np.float64)).sum())
        loss_pi = -float(np.minimum(s1, s2).mean()) - cfg.entropy_coef * entropy
        w1 = np.where(s1 < s2, 1.0, np.where(s1 == s2, 0.5, 0.0)).astype(np.float32)
        g_logp = np.float32(-1.0 / B) * adv * (w1 + (1.0 - w1) * ((ratio >= lo) & (ratio <= hi))) * ratio
        self.g_log_std[...] = (g_logp[:, None] * (z * z - 1.0)).sum(0) - np.float32(cfg.entropy_coef)
        g_mu = g_logp[:, None] * z * np.exp(-self.log_std)
        # output layers, then the stacked hidden layers top-down
        np.matmul(g_mu.T, h[0], out=self.gW[-1])
        self.gb[-1][...] = g_mu.sum(0)
        np.matmul(h[1:].transpose(0, 2, 1), g_v, out=self.gWc[-1])
        self.gbc[-1][...] = g_v.sum(1, keepdims=True)
        g = self.g_h
        np.matmul(g_mu, self.W[-1], out=g[0])
        np.matmul(g_v, self.Wc[-1].transpose(0, 2, 1), out=g[1:])
        for i in range(len(self.S) - 1, -1, -1):
            g = g * self.dact(hs[i + 1])
            below = hs[i]
            gS = np.matmul(below.transpose(0, 2, 1) if below.ndim == 3 else below.T, g)
            self.gW[i][...] = gS[0].T
            self.gWc[i][...] = gS[1:]
            gc = g.sum(1)
            self.gb[i][...] = gc[0]
            self.gbc[i][...] = gc[1:, None, :]
            if i:
                g = np.matmul(g, self.S[i].transpose(0, 2, 1))
        if cfg.critic_norm_coef > 0:
            self.g_critic.vec += np.float32(2 * cfg.critic_norm_coef) * self.p_critic.vec
        if not all(math.isfinite(t) for t in (loss_r, loss_c, loss_pi)):
            from ..errors import NonFinite

            raise NonFinite("a loss became NaN or infinite")
        clip_fraction = float(np.count_nonzero(np.abs(ratio - 1.0) > cfg.clip)) / B
        return loss_pi, loss_r, loss_c, entropy, clip_fraction

    def adam_step(self):
        """The per-network gradient-norm clip, then one Adam step on each network's buffer."""
        cfg = self.algo.cfg
        for k, (p, gr) in enumerate(((self.p_actor, self.g_actor), (self.p_critic, self.g_critic))):
            grad = gr.vec
            if cfg.max_grad_norm > 0:
                norm = math.sqrt(float(np.dot(grad, grad)))
                coef = min(cfg.max_grad_norm / (norm + 1e-6), 1.0)
                if coef < 1.0:
                    grad *= np.float32(coef)
            group = self.algo.opt.param_groups[k]
            beta1, beta2 = group["betas"]
            self.steps[k] += 1
            t = self.steps[k]
            m, v = self.m[k].vec, self.v[k].vec
            m *= np.float32(beta1)
            m += np.float32(1 - beta1) * grad
            v *= np.float32(beta2)
            np.multiply(grad, grad, out=grad)  # the gradient is not needed after this step
            v += np.float32(1 - beta2) * grad
            denom = np.sqrt(v, out=grad)
            denom *= np.float32(1 / math.sqrt(1 - beta2**t))
            denom += np.float32(group["eps"])
            np.divide(m, denom, out=denom)
            denom *= np.float32(group["lr"] / (1 - beta1**t))
            p.vec -= denom

    def kl(self, data) -> float:
        logp, _ = self.log_prob(self.actor_forward(data["obs"])[-1], data["actions"])
        log_ratio = (logp - data["logp"]).astype(np.float64)
        return float((np.exp(log_ratio) - 1 - log_ratio).mean())

    # -- the update ---------------------------------------------------------------------------
    def update(self, data: dict, keys) -> dict:
        algo, cfg = self.algo, self.algo.cfg
        self.p_actor.gather()
        self.p_critic.gather()
        self._load_optimizer()
        arrays = {k: data[k].numpy() for k in keys}
        full = {k: arrays[k] for k in ("obs", "actions", "logp")}
        sums, count = np.zeros(5), 0
        kl, stop_iter = 0.0, cfg.update_iters
        n, bs = arrays["obs"].shape[0], cfg.batch_size
        try:
            for it in range(cfg.update_iters):
                perm = torch.randperm(n, generator=algo.generator).numpy()
                shuffled = {k: v[perm] for k, v in arrays.items()}
                for i in range(0, n - bs + 1, bs):
                    mb = {k: v[i : i + bs] for k, v in shuffled.items()}
                    sums += self.grads(mb)
                    self.adam_step()
                    count += 1
                kl = self.kl(full)
                if cfg.kl_early_stop and kl > cfg.target_kl:
                    stop_iter = it + 1
                    break
        finally:  # what was done is kept, as after the same torch steps
            self.p_actor.scatter()
            self.p_critic.scatter()
            self._store_optimizer()
        means = (sums / max(count, 1)).tolist()
        return update_columns(algo.agent.cost_names, means[0], means[1], [means[2]], means[3], kl, stop_iter,
                              **{"Train/ClipFraction": means[4]})


def _standardize(x):
    """``(x - mean) / (std + 1e-8)`` with the unbiased std, as :func:`~evosafe.algos.ppo.standardize`."""
    d = x - x.mean()
    if x.size <= 1:
        return d
    return d / (np.float32(math.sqrt(float(np.dot(d, d)) / (x.size - 1))) + np.float32(1e-8))

"""PPO's update (:meth:`PPO.update`) compiled: each pass over the epoch's data in one numba call.

The NumPy update (:mod:`evosafe.algos.ppo_numpy`) writes the forward and backward passes out in
about 60 NumPy calls a minibatch step; at OmniSafe's settings (minibatches of 64, about 1,250
Adam steps an epoch) most of its 0.74 ms a step is still the interpreter between those calls.
Here one compiled function runs a whole pass: for every minibatch of the shuffled epoch the
policy ``f_theta`` and both critics forward, the clipped surrogate on the algorithm's advantage,
the entropy bonus, the critics' squared errors, every gradient by hand, the critics' L2 penalty,
the per-network gradient-norm clip and Adam (PyTorch's formula). The matrix products call BLAS
(``np.dot`` on float32); the hidden activation ``tanh`` is a rational approximation that the
compiler vectorises (:func:`_tanh`, within 3e-7 of ``tanh`` everywhere; libm's ``tanhf`` is
called one element at a time and was six times slower).

Every kernel compiles with NumPy's error model: numba's default checks each float division for a
zero divisor (to raise ``ZeroDivisionError``), and that check kept LLVM from vectorising any loop
with a division in it, Adam's and the tanh's. With IEEE division (a zero divisor gives inf or
NaN, which the NaN check on the losses then stops) the results are the same to the bit (whole
updates compared before and after) and a minibatch step at OmniSafe's settings took 300 us
instead of 450 (Adam over 16,770 values 10 us instead of 55, a 64x64 tanh 5 instead of 22).

Between passes the update stays in Python, as in the torch and NumPy paths: the shuffle draws
from the algorithm's torch generator (so the minibatches are the torch path's), and the KL early
stop reads the whole epoch after each pass (its forward compiled too, :func:`_mean_kl`). The torch modules stay the source of truth: the
parameters and Adam's moments are gathered into flat buffers when an update starts and written
back when it ends (the NumPy update's buffers, :class:`~evosafe.algos.ppo_numpy.NumpyPPOUpdate`).

The algorithm's advantage (:meth:`PPO.policy_advantage`: PPO's ``A_R``, Lagrangian PPO's and
IPO's ``(A_R - k A_C) / (1 + k)``) enters as its two coefficients, read by calling it on unit
vectors; an algorithm whose advantage is not linear in ``(A_R, A_C)`` cannot take this path
(:func:`advantage_weights` refuses it). One cost, as the NumPy update.

CPO takes the critics' half (:meth:`NumbaPPOUpdate.critic_passes`: the same passes with the
policy's part skipped) for its regression passes; its trust-region step stays torch's.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit

from .ppo import update_columns
from .ppo_numpy import NumpyPPOUpdate

# Fast-math flags that keep NaN and infinity meaning what they mean (no "nnan", "ninf"): a NaN
# loss must still stop training.
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _tanh(z):
    """``tanh`` in place on a 2-D float32 array: the rational approximation of degree 13/6 used by
    Eigen and XLA (clamped at +-7.9053, where float32 ``tanh`` is 1 to within 3e-7); max error
    2.6e-7 against float64 ``tanh`` over [-12, 12]. NaN stays NaN."""
    c = np.float32(7.90531110763549805)
    for i in range(z.shape[0]):
        for j in range(z.shape[1]):
            x = z[i, j]
            x = c if x > c else (-c if x < -c else x)
            x2 = x * x
            p = np.float32(-2.76076847742355e-16)
            p = x2 * p + np.float32(2.00018790482477e-13)
            p = x2 * p + np.float32(-8.60467152213735e-11)
            p = x2 * p + np.float32(5.12229709037114e-08)
            p = x2 * p + np.float32(1.48572235717979e-05)
            p = x2 * p + np.float32(6.37261928875436e-04)
            p = x2 * p + np.float32(4.89352455891786e-03)
            q = np.float32(1.19825839466702e-06)
            q = x2 * q + np.float32(1.18534705686654e-04)
            q = x2 * q + np.float32(2.26843463243900e-03)
            q = x2 * q + np.float32(4.89352518554385e-03)
            z[i, j] = x * p / q


@njit(cache=True, error_model="numpy")
def _activate(z, tanh):
    if tanh:
        _tanh(z)
    else:
        for i in range(z.shape[0]):
            for j in range(z.shape[1]):
                if z[i, j] < 0:
                    z[i, j] = 0.0


@njit(cache=True, error_model="numpy")
def _backprop_activation(g, h, tanh):
    """``g *= f'(z)`` written with the activation's output ``h``: ``1 - h^2`` (tanh), ``h > 0`` (ReLU)."""
    for i in range(g.shape[0]):
        for j in range(g.shape[1]):
            if tanh:
                g[i, j] *= np.float32(1.0) - h[i, j] * h[i, j]
            elif h[i, j] <= 0:
                g[i, j] = 0.0


@njit(cache=True, error_model="numpy")
def _standardize(x):
    """``(x - mean) / (std + 1e-8)`` with the unbiased std (:func:`~evosafe.algos.ppo.standardize`)."""
    d = x - np.float32(x.mean())
    if x.size <= 1:
        return d
    s = np.float32(math.sqrt(float(np.dot(d, d)) / (x.size - 1)))
    return d / (s + np.float32(1e-8))


@njit(cache=True, error_model="numpy")
def _adam(p, g, m, v, step, lr, beta1, beta2, eps, max_norm):
    """The gradient-norm clip (``clip_grad_norm_``'s ``max / (norm + 1e-6)``), then one Adam step
    (bias-corrected moments; ``eps`` added to ``sqrt(v) / sqrt(1 - beta2^t)``), in place."""
    if max_norm > 0:
        norm = math.sqrt(float(np.dot(g, g)))
        coef = max_norm / (norm + 1e-6)
        if coef < 1.0:
            g *= np.float32(coef)
    b1, b2 = np.float32(beta1), np.float32(beta2)
    c2 = np.float32(1.0 / math.sqrt(1.0 - beta2 ** step))
    c1 = np.float32(lr / (1.0 - beta1 ** step))
    e = np.float32(eps)
    for i in range(p.size):
        m[i] = b1 * m[i] + (np.float32(1.0) - b1) * g[i]
        v[i] = b2 * v[i] + (np.float32(1.0) - b2) * g[i] * g[i]
        p[i] -= c1 * (m[i] / (np.sqrt(v[i]) * c2 + e))


@njit(cache=True, error_model="numpy")
def _policy_grads(x, idx, actions, logp_old, adv_r, adv_c, bs, w_r, w_c, norm_minibatch, pa, ga, la, log_std_at,
                  tanh, clip, ent_coef):
    """The policy's part of one minibatch step of :func:`_pass`: its forward on ``x`` (the
    minibatch ``idx``'s observations), the clipped surrogate on the algorithm's advantage minus
    the entropy bonus, and its gradient into ``ga``. Returns ``(loss_pi, entropy, clipped)``
    (clipped: how many ratios left [1 - clip, 1 + clip])."""
    n_layers, d_act = la.shape[0], actions.shape[1]
    log_std = pa[log_std_at : log_std_at + d_act]
    half_log_2pi = 0.5 * math.log(2 * math.pi)
    hs = [x]
    for i in range(n_layers):
        W = pa[la[i, 0] : la[i, 0] + la[i, 2] * la[i, 3]].reshape(la[i, 3], la[i, 2])
        z = np.dot(hs[-1], W.T) + pa[la[i, 1] : la[i, 1] + la[i, 3]]
        if i < n_layers - 1:
            _activate(z, tanh)
        hs.append(z)
    mu = hs[-1]
    # -- the policy: clipped surrogate on the algorithm's advantage, minus the entropy bonus
    ar, ac = adv_r[idx], adv_c[idx]
    if norm_minibatch:
        ar, ac = _standardize(ar), _standardize(ac)
    adv = np.float32(w_r) * ar + np.float32(w_c) * ac
    inv_std = np.exp(-log_std)
    zs = (actions[idx] - mu) * inv_std
    logp = np.empty(bs, np.float32)
    for b in range(bs):
        s = np.float32(0.0)
        for j in range(d_act):
            s += np.float32(-0.5) * zs[b, j] * zs[b, j] - log_std[j]
        logp[b] = s - np.float32(half_log_2pi * d_act)
    ratio = np.exp(logp - logp_old[idx])
    lo, hi = np.float32(1.0 - clip), np.float32(1.0 + clip)
    entropy = 0.0
    for j in range(d_act):
        entropy += 0.5 + half_log_2pi + float(log_std[j])
    surrogate, clipped = 0.0, 0
    g_logp = np.empty(bs, np.float32)
    for b in range(bs):
        r = ratio[b]
        s1 = r * adv[b]
        s2 = min(max(r, lo), hi) * adv[b]
        surrogate += min(s1, s2)
        # torch.minimum splits a tie's gradient in halves; torch.clamp passes it on [lo, hi]
        w1 = np.float32(1.0) if s1 < s2 else (np.float32(0.5) if s1 == s2 else np.float32(0.0))
        inside = np.float32(1.0) if lo <= r <= hi else np.float32(0.0)
        g_logp[b] = np.float32(-1.0 / bs) * adv[b] * (w1 + (np.float32(1.0) - w1) * inside) * r
        if abs(r - np.float32(1.0)) > clip:
            clipped += 1
    loss_pi = -surrogate / bs - ent_coef * entropy
    # -- backward through the policy
    g_ls = ga[log_std_at : log_std_at + d_act]
    g_mu = np.empty((bs, d_act), np.float32)
    for j in range(d_act):
        acc = np.float32(0.0)
        for b in range(bs):
            acc += g_logp[b] * (zs[b, j] * zs[b, j] - np.float32(1.0))
            g_mu[b, j] = g_logp[b] * zs[b, j] * inv_std[j]
        g_ls[j] = acc - np.float32(ent_coef)
    g = g_mu
    for i in range(n_layers - 1, -1, -1):
        if i < n_layers - 1:
            _backprop_activation(g, hs[i + 1], tanh)
        gW = ga[la[i, 0] : la[i, 0] + la[i, 2] * la[i, 3]].reshape(la[i, 3], la[i, 2])
        gW[:, :] = np.dot(g.T, hs[i])
        ga[la[i, 1] : la[i, 1] + la[i, 3]] = g.sum(axis=0)
        if i:
            W = pa[la[i, 0] : la[i, 0] + la[i, 2] * la[i, 3]].reshape(la[i, 3], la[i, 2])
            g = np.dot(g, W)
    return loss_pi, entropy, clipped


@njit(cache=True, error_model="numpy")
def _pass(obs, actions, logp_old, adv_r, adv_c, ret_r, ret_c, perm, bs, w_r, w_c, norm_minibatch,
          pa, ga, ma, va, pc, gc, mc, vc, la, lc, log_std_at, tanh, hyper, steps, sums, actor=True):
    """One pass of minibatch steps over the epoch's data in the order ``perm`` (see the module doc);
    ``actor`` False: the critics' steps alone (CPO's regression passes: the policy's parts skipped,
    its Adam untouched, its loss and entropy 0).

    ``pa``/``pc``: the policy's and the critics' flat parameters (``ga``/``gc`` gradient buffers,
    ``ma, va, mc, vc`` Adam's moments); ``la``: one row per policy layer (weight offset, bias
    offset, inputs, outputs; torch's ``(out, in)`` layout); ``lc``: the same for the two stacked
    critics (a ``(2, in, out)`` weight block, a ``(2, 1, out)`` bias block); ``log_std_at``: the
    offset of ``log_std`` in ``pa``. ``hyper``: clip, entropy_coef, critic_norm_coef,
    max_grad_norm, actor lr, critic lr, beta1, beta2, eps. ``steps``: Adam's step counts of the two
    networks, advanced in place; ``sums``: the minibatches' loss_pi, loss_r, loss_c, entropy and
    clip fraction, added in place. Returns the number of minibatch steps, or -1 where a loss was
    NaN or infinite (the step it was found in is not taken).
    """
    n = obs.shape[0]
    clip, ent_coef, norm_coef, max_norm = hyper[0], hyper[1], hyper[2], hyper[3]
    lr_a, lr_c, beta1, beta2, eps = hyper[4], hyper[5], hyper[6], hyper[7], hyper[8]
    n_layers = la.shape[0]
    count = 0
    for start in range(0, n - bs + 1, bs):
        idx = perm[start : start + bs]
        x = np.empty((bs, obs.shape[1]), np.float32)
        for b in range(bs):
            x[b] = obs[idx[b]]
        # -- forward: both critics' values (every activation kept); the policy's in _policy_grads
        hc = [[x], [x]]
        values = np.empty((2, bs), np.float32)
        for c in range(2):
            for i in range(n_layers):
                size = lc[i, 2] * lc[i, 3]
                W = pc[lc[i, 0] + c * size : lc[i, 0] + (c + 1) * size].reshape(lc[i, 2], lc[i, 3])
                z = np.dot(hc[c][-1], W) + pc[lc[i, 1] + c * lc[i, 3] : lc[i, 1] + (c + 1) * lc[i, 3]]
                if i < n_layers - 1:
                    _activate(z, tanh)
                hc[c].append(z)
            values[c] = hc[c][-1][:, 0]
        # -- the critics' squared errors
        err_r = values[0] - ret_r[idx]
        err_c = values[1] - ret_c[idx]
        loss_r = float(np.dot(err_r, err_r)) / bs
        loss_c = float(np.dot(err_c, err_c)) / bs
        loss_pi, entropy, clipped = 0.0, 0.0, 0
        if actor:
            loss_pi, entropy, clipped = _policy_grads(x, idx, actions, logp_old, adv_r, adv_c, bs, w_r, w_c,
                                                      norm_minibatch, pa, ga, la, log_std_at, tanh, clip, ent_coef)
        if not (math.isfinite(loss_r) and math.isfinite(loss_c) and math.isfinite(loss_pi)):
            return -1
        # -- backward through both critics
        for c in range(2):
            err = err_r if c == 0 else err_c
            g = (np.float32(2.0 / bs) * err).reshape(bs, 1)
            for i in range(n_layers - 1, -1, -1):
                if i < n_layers - 1:
                    _backprop_activation(g, hc[c][i + 1], tanh)
                size = lc[i, 2] * lc[i, 3]
                gW = gc[lc[i, 0] + c * size : lc[i, 0] + (c + 1) * size].reshape(lc[i, 2], lc[i, 3])
                gW[:, :] = np.dot(hc[c][i].T, g)
                gc[lc[i, 1] + c * lc[i, 3] : lc[i, 1] + (c + 1) * lc[i, 3]] = g.sum(axis=0)
                if i:
                    W = pc[lc[i, 0] + c * size : lc[i, 0] + (c + 1) * size].reshape(lc[i, 2], lc[i, 3])
                    g = np.dot(g, W.T)
        if norm_coef > 0:
            gc += np.float32(2 * norm_coef) * pc
        # -- the per-network clip and Adam
        if actor:
            steps[0] += 1
            _adam(pa, ga, ma, va, steps[0], lr_a, beta1, beta2, eps, max_norm)
        steps[1] += 1
        _adam(pc, gc, mc, vc, steps[1], lr_c, beta1, beta2, eps, max_norm)
        sums[0] += loss_pi
        sums[1] += loss_r
        sums[2] += loss_c
        sums[3] += entropy
        sums[4] += clipped / bs
        count += 1
    return count


@njit(cache=True, error_model="numpy")
def _mean_kl(obs, actions, logp_old, pa, la, log_std_at, tanh):
    """Mean KL(pi_old || pi) over the epoch's data from the stored log-probs (Schulman's k3
    estimator, :meth:`~evosafe.algos.ppo.PPO.kl_to_rollout_policy`), the policy's forward
    compiled; summed in float64."""
    n_layers, d_act = la.shape[0], actions.shape[1]
    h = obs
    for i in range(n_layers):
        W = pa[la[i, 0] : la[i, 0] + la[i, 2] * la[i, 3]].reshape(la[i, 3], la[i, 2])
        z = np.dot(h, W.T) + pa[la[i, 1] : la[i, 1] + la[i, 3]]
        if i < n_layers - 1:
            _activate(z, tanh)
        h = z
    log_std = pa[log_std_at : log_std_at + d_act]
    inv_std = np.exp(-log_std)
    const = np.float32(0.5 * math.log(2 * math.pi) * d_act)
    total = 0.0
    for b in range(obs.shape[0]):
        s = np.float32(0.0)
        for j in range(d_act):
            zj = (actions[b, j] - h[b, j]) * inv_std[j]
            s += np.float32(-0.5) * zj * zj - log_std[j]
        log_ratio = float(s - const - logp_old[b])
        total += math.exp(log_ratio) - 1.0 - log_ratio
    return total / obs.shape[0]


def advantage_weights(algo) -> tuple[float, float]:
    """``(w_r, w_c)`` with ``policy_advantage(A_R, A_C) = w_r A_R + w_c A_C``, read from the
    algorithm's own method on unit vectors (so the one definition of each algorithm's advantage
    stays its ``policy_advantage``); refused where the method is not linear."""
    from ..errors import EvosafeError

    probe_r = torch.tensor([1.0, 0.0, 2.0, -3.0])
    probe_c = torch.tensor([0.0, 1.0, 3.0, 0.5]) if algo.uses_cost_advantage else None
    out = torch.as_tensor(algo.policy_advantage(probe_r, probe_c), dtype=torch.float64)
    w_r, w_c = float(out[0]), float(out[1]) if probe_c is not None else 0.0
    want = w_r * probe_r.double() + (w_c * probe_c.double() if probe_c is not None else 0.0)
    if out.shape != (4,) or not torch.allclose(out, want, rtol=1e-5, atol=1e-6):
        raise EvosafeError(f"{type(algo).__name__}'s policy_advantage is not a weighted sum of A_R and A_C; "
                           "use update_backend torch")
    return w_r, w_c


def layer_table(offsets, shapes, weight_index, bias_index) -> np.ndarray:
    """One row per layer: weight offset, bias offset, inputs, outputs."""
    rows = []
    for wi, bi in zip(weight_index, bias_index):
        shape = shapes[wi]
        n_in, n_out = (shape[1], shape[0]) if len(shape) == 2 else (shape[1], shape[2])
        rows.append((offsets[wi], offsets[bi], n_in, n_out))
    return np.asarray(rows, np.int64)


class NumbaPPOUpdate(NumpyPPOUpdate):
    """The update passes of one :class:`~evosafe.algos.ppo.PPO` instance, compiled (module doc)."""

    def __init__(self, algo):
        super().__init__(algo)
        n = len(self.W)
        pa, pc = self.p_actor, self.p_critic
        self.la = layer_table(pa.offsets, [v.shape for v in pa.views], range(0, 2 * n, 2), range(1, 2 * n, 2))
        self.lc = layer_table(pc.offsets, [v.shape for v in pc.views], range(n), range(n, 2 * n))
        self.log_std_at = pa.offsets[2 * n]
        self.tanh = algo.cfg.activation == "tanh"

    def _hyper(self) -> np.ndarray:
        cfg, groups = self.algo.cfg, self.algo.opt.param_groups
        beta1, beta2 = groups[0]["betas"]
        return np.array([cfg.clip, cfg.entropy_coef, cfg.critic_norm_coef, cfg.max_grad_norm, groups[0]["lr"],
                         groups[1]["lr"], beta1, beta2, groups[0]["eps"]], np.float64)

    def update(self, data: dict, keys) -> dict:
        return self._passes(data, keys, actor=True)

    def critic_passes(self, data: dict) -> tuple[float, float]:
        """``update_iters`` passes of the critics' minibatch steps alone, no early stop (CPO's
        regression, :meth:`~evosafe.algos.cpo.CPO.update`): the mean reward and cost critic loss."""
        row = self._passes(data, ("obs", "ret_r", "ret_c"), actor=False)
        return row["Loss/Loss_reward_critic"], row["Loss/Loss_cost_critic"]

    def _passes(self, data: dict, keys, actor: bool) -> dict:
        algo, cfg = self.algo, self.algo.cfg
        w_r, w_c = advantage_weights(algo) if actor else (0.0, 0.0)
        self.p_actor.gather()
        self.p_critic.gather()
        self._load_optimizer()
        arrays = {k: np.ascontiguousarray(data[k].numpy(), np.float32) for k in keys}
        n = arrays["obs"].shape[0]
        empty = np.zeros((n, 1), np.float32)  # the critics' passes read no actions, log-probs or advantages
        adv_c = arrays.get("adv_c", np.zeros(n, np.float32))
        actions, logp, adv_r = arrays.get("actions", empty), arrays.get("logp", empty[:, 0]), arrays.get("adv_r", empty[:, 0])
        norm_minibatch = bool(cfg.adv_norm and cfg.adv_norm_scope == "minibatch")
        hyper = self._hyper()
        steps = np.array(self.steps, np.int64)
        sums, count = np.zeros(5), 0
        kl, stop_iter = 0.0, cfg.update_iters
        try:
            for it in range(cfg.update_iters):
                perm = torch.randperm(n, generator=algo.generator).numpy()
                done = _pass(arrays["obs"], actions, logp, adv_r, adv_c,
                             arrays["ret_r"], arrays["ret_c"], perm, cfg.batch_size, w_r, w_c, norm_minibatch,
                             self.p_actor.vec, self.g_actor.vec, self.m[0].vec, self.v[0].vec,
                             self.p_critic.vec, self.g_critic.vec, self.m[1].vec, self.v[1].vec,
                             self.la, self.lc, self.log_std_at, self.tanh, hyper, steps, sums, actor)
                if done < 0:
                    from ..errors import NonFinite

                    raise NonFinite("a loss became NaN or infinite")
                count += done
                if not actor:
                    continue
                kl = _mean_kl(arrays["obs"], actions, logp, self.p_actor.vec, self.la, self.log_std_at, self.tanh)
                if cfg.kl_early_stop and kl > cfg.target_kl:
                    stop_iter = it + 1
                    break
        finally:  # what was done is kept, as after the same torch steps
            self.steps = [int(steps[0]), int(steps[1])]
            self.p_actor.scatter()
            self.p_critic.scatter()
            self._store_optimizer()
        means = (sums / max(count, 1)).tolist()
        return update_columns(algo.agent.cost_names, means[0], means[1], [means[2]], means[3], kl, stop_iter,
                              **{"Train/ClipFraction": means[4]})

"""PPO with a reward critic and a cost critic: the update rule every other algorithm extends.

Schulman et al. 2017, clipped surrogate objective

    L(theta) = E[ min(r_t A_t, clip(r_t, 1 - eps, 1 + eps) A_t) ],   r_t = pi(a_t|s_t) / pi_old(a_t|s_t)

over ``update_iters`` passes of shuffled minibatches, with both critics regressed on their GAE
targets in the same minibatches, a KL early stop, gradient-norm clipping and linear learning-rate
decay. PPO ignores the cost in its update but learns the cost critic, so that every algorithm
reports and can be compared on cost.

Subclasses change one thing each: :meth:`policy_advantage` (how reward and cost advantages combine
into the advantage the surrogate uses, e.g. Lagrangian PPO and IPO), :meth:`begin_epoch` (state
updated from the last epoch's episodic cost, e.g. a multiplier), or :meth:`update` as a whole
(CPO's trust-region step).
"""

from __future__ import annotations

import torch
from torch import nn

from ..errors import NonFinite


def clipped_surrogate(logp, logp_old, adv, clip: float):
    """``-E[min(r A, clip(r, 1-clip, 1+clip) A)]`` and the ratios ``r``."""
    ratio = torch.exp(logp - logp_old)
    loss = -torch.min(ratio * adv, torch.clamp(ratio, 1.0 - clip, 1.0 + clip) * adv).mean()
    return loss, ratio


def penalised_advantage(adv_r: torch.Tensor, adv_c: torch.Tensor, k) -> torch.Tensor:
    """``(A_R - k A_C) / (1 + k)``: the reward advantage penalised by the cost advantage with
    weight ``k`` (Lagrangian PPO's multiplier, IPO's barrier penalty) and rescaled so the
    surrogate's size does not grow with ``k``. Several constraints (``adv_c`` of shape ``(B, m)``,
    ``k`` a sequence of m weights): ``(A_R - sum_i k_i A_C,i) / (1 + sum_i k_i)``."""
    if adv_c.ndim == 1:
        return (adv_r - k * adv_c) / (1.0 + k)
    w = torch.as_tensor(list(k), dtype=adv_c.dtype)
    return (adv_r - adv_c @ w) / (1.0 + float(w.sum()))


def standardize(x: torch.Tensor) -> torch.Tensor:
    """Zero mean, unit std; a ``(B, m)`` cost advantage of m constraints column by column."""
    if x.ndim == 2:
        return (x - x.mean(0)) / (x.std(0) + 1e-8) if x.shape[0] > 1 else x - x.mean(0)
    return (x - x.mean()) / (x.std() + 1e-8) if x.numel() > 1 else x - x.mean()


def centre(x: torch.Tensor) -> torch.Tensor:
    """Zero mean (column by column for a ``(B, m)`` cost advantage of m constraints)."""
    return x - x.mean() if x.ndim == 1 else x - x.mean(0)


def normalise_advantages(cfg, stage: str, adv_r, adv_c, scale=standardize, shift=centre):
    """The advantage normalisation of every update, in one place: ``(A_R, A_C)`` at ``stage``.

    * ``"epoch"``: once over the epoch's data, before the passes; with ``adv_norm`` and
      ``adv_norm_scope: epoch`` (OmniSafe 0.5.0's buffer) A_R standardised, A_C centred.
    * ``"minibatch"``: in each minibatch; with ``adv_norm`` and ``adv_norm_scope: minibatch``
      (the default) A_R and A_C both standardised.
    * ``"cpo"``: CPO's surrogates, over the epoch; A_R standardised with ``adv_norm``, A_C always
      centred and never scaled (its scale must stay that of the constraint value c).

    ``adv_c`` None: the algorithm does not use it. ``scale`` / ``shift``: the arithmetic
    (:func:`standardize`, :func:`centre`; the NumPy update passes its own).
    """
    if stage == "cpo":
        return (scale(adv_r) if cfg.adv_norm else adv_r), shift(adv_c)
    if not cfg.adv_norm or cfg.adv_norm_scope != stage:
        return adv_r, adv_c
    if stage == "epoch":
        return scale(adv_r), (shift(adv_c) if adv_c is not None else None)
    return scale(adv_r), (scale(adv_c) if adv_c is not None else None)


def chosen_update_backend(cfg, num_costs: int) -> str:
    """The update that runs: ``update_backend`` as given, or for ``auto`` the compiled one
    (``numba``, :mod:`evosafe.algos.ppo_numba`) where it applies, with one cost: the PPO family's
    minibatch steps, CPO's critics' passes (its trust-region step is torch's on every path);
    ``torch`` with several costs."""
    if cfg.update_backend != "auto":
        return cfg.update_backend
    return "numba" if num_costs == 1 else "torch"


def update_columns(cost_names, loss_pi: float, loss_r: float, loss_c, entropy: float, kl: float, stop_iter: int,
                   **extra) -> dict:
    """The update's columns of progress.csv, one layout for every algorithm and backend:
    ``Loss/Loss_pi``, ``Loss/Loss_reward_critic``, ``Loss/Loss_cost_critic`` (with several
    constraints their sum and ``Loss/Loss_cost_critic/<name>`` each; ``loss_c`` one loss per
    constraint, in the order of ``cost_names``), ``Train/Entropy``, ``Train/KL``,
    ``Train/StopIter``, then the algorithm's own ``extra`` columns."""
    loss_c = list(loss_c)
    if len(loss_c) == 1:
        cost = {"Loss/Loss_cost_critic": loss_c[0]}
    else:
        cost = {"Loss/Loss_cost_critic": float(sum(loss_c)),
                **{f"Loss/Loss_cost_critic/{n}": v for n, v in zip(cost_names, loss_c)}}
    return {"Loss/Loss_pi": loss_pi, "Loss/Loss_reward_critic": loss_r, **cost, "Train/Entropy": entropy,
            "Train/KL": kl, "Train/StopIter": stop_iter, **extra}


class PPO:
    """PPO's update of an :class:`~evosafe.agent.Agent` (policy and critics) over a filled
    rollout buffer, the base every other algorithm extends.

    ``agent``: the networks it updates in place; ``cfg``: the run's
    :class:`~evosafe.config.TrainConfig` (PPO's section: ``update_iters``, ``batch_size``,
    ``clip``, ``actor_lr``, ``critic_lr``, ``target_kl``, ``max_grad_norm``, ...). The trainer calls
    :meth:`begin_epoch` with the latest episodes' cost, then :meth:`update` with the epoch's data;
    :meth:`state_dict` is what a checkpoint keeps (Adam's moments, the shuffling generator).
    """

    uses_cost_advantage = False  # the penalised variants set this: PPO skips standardising A_C

    def __init__(self, agent, cfg):
        self.agent, self.cfg = agent, cfg
        self.actor_params = agent.actor_parameters()
        self.critic_params = list(agent.critics.parameters())
        # One fused Adam with a group per network (the groups are disjoint, so this is exactly two
        # Adams): one kernel and one Python call per step instead of a loop over parameters.
        self.opt = torch.optim.Adam(
            [{"params": self.actor_params, "lr": cfg.actor_lr}, {"params": self.critic_params, "lr": cfg.critic_lr}],
            eps=1e-5, fused=True,
        )
        self.generator = torch.Generator().manual_seed(cfg.seed + 1)  # minibatch shuffling
        self._numpy = None  # the NumPy or compiled update (update_backend: numpy, numba), built at the first update

    # -- what subclasses change ---------------------------------------------------------------
    def begin_epoch(self, ep_cost, ep_len: float) -> dict:
        """Called before each update with the mean episodic cost and length of the most recently
        finished episodes (see ``EpisodeLog.rollout_means``; NaN before any episode ended). With
        several constraints ``ep_cost`` is each constraint's, an array of k in the order of
        ``agent.cost_names``."""
        return {}

    def policy_advantage(self, adv_r: torch.Tensor, adv_c: torch.Tensor) -> torch.Tensor:
        """The advantage the surrogate maximises; PPO uses the reward advantage alone."""
        return adv_r

    # -- shared machinery ---------------------------------------------------------------------
    def set_lr_fraction(self, frac: float) -> None:
        """The learning rates at a fraction ``frac`` of their start (linear decay); the critics'
        stay at their start when ``critic_lr_decay`` is off."""
        self.opt.param_groups[0]["lr"] = self.cfg.actor_lr * frac
        self.opt.param_groups[1]["lr"] = self.cfg.critic_lr * (frac if self.cfg.critic_lr_decay else 1.0)

    def minibatches(self, data: dict, keys):
        """One shuffled pass: the chosen fields permuted once, then cut into contiguous minibatch
        views (one gather per field per pass rather than one per field per minibatch)."""
        n = data["obs"].shape[0]
        perm = torch.randperm(n, generator=self.generator)
        shuffled = {k: data[k][perm] for k in keys}
        bs = self.cfg.batch_size
        for i in range(0, n - bs + 1, bs):
            yield {k: v[i : i + bs] for k, v in shuffled.items()}

    def critic_loss(self, mb):
        """Mean squared error of the critics against their GAE targets on minibatch ``mb``; with
        several constraints each cost critic's own error (``loss_c`` of shape ``(k,)``), summed
        into the loss so that each critic's gradient is that of its own error."""
        v_r, v_c = self.agent.values(mb["obs"])
        loss_r = ((v_r - mb["ret_r"]) ** 2).mean()
        if v_c.ndim == 2:
            loss_c = ((v_c - mb["ret_c"]) ** 2).mean(0)
            return loss_r + loss_c.sum(), loss_r, loss_c
        loss_c = ((v_c - mb["ret_c"]) ** 2).mean()
        return loss_r + loss_c, loss_r, loss_c

    def actor_loss(self, mb):
        """Clipped surrogate on :meth:`policy_advantage`, minus the entropy bonus; with the
        entropy and the clip fraction (the share of samples whose ratio left [1 - clip, 1 + clip])."""
        cfg = self.cfg
        adv_r = mb["adv_r"]
        adv_c = mb["adv_c"] if self.uses_cost_advantage else None
        adv_r, adv_c = normalise_advantages(cfg, "minibatch", adv_r, adv_c)
        logp = self.agent.log_prob(mb["obs"], mb["actions"])
        loss, ratio = clipped_surrogate(logp, mb["logp"], self.policy_advantage(adv_r, adv_c), cfg.clip)
        entropy = self.agent.entropy()
        clip_fraction = ((ratio.detach() - 1.0).abs() > cfg.clip).float().mean()
        return loss - cfg.entropy_coef * entropy, entropy, clip_fraction

    def step(self, loss, actor: bool, critic: bool) -> None:
        """One Adam step on ``loss`` for the chosen networks: critic L2 penalty, per-network clip."""
        cfg = self.cfg
        if not torch.isfinite(loss):
            raise NonFinite("a loss became NaN or infinite")
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        if critic and cfg.critic_norm_coef > 0:  # gradient of critic_norm_coef * sum(w^2), in one op
            torch._foreach_add_([p.grad for p in self.critic_params], self.critic_params, alpha=2 * cfg.critic_norm_coef)
        if cfg.max_grad_norm > 0:
            for on, params in ((actor, self.actor_params), (critic, self.critic_params)):
                if on:
                    nn.utils.clip_grad_norm_(params, cfg.max_grad_norm, foreach=True)
        self.opt.step()

    def fast_update(self):
        """The update's NumPy or compiled form (update_backend numpy, numba; built at the first
        call), or None where the update runs in torch."""
        backend = chosen_update_backend(self.cfg, self.agent.num_costs)
        if backend == "torch":
            return None
        if self._numpy is None:
            if backend == "numba":
                from .ppo_numba import NumbaPPOUpdate as Update
            else:
                from .ppo_numpy import NumpyPPOUpdate as Update
            self._numpy = Update(self)
        return self._numpy

    def reset_actor_optimizer(self) -> None:
        """Forget Adam's moments of the policy: after a transfer they describe other weights."""
        for p in self.actor_params:
            self.opt.state.pop(p, None)

    CRITIC_KEYS = ("obs", "ret_r", "ret_c")
    BATCH_KEYS = ("obs", "actions", "logp", "adv_r", "adv_c", "ret_r", "ret_c")

    def critic_step(self, mb) -> tuple[float, torch.Tensor]:
        loss, lr, lc = self.critic_loss(mb)
        self.step(loss, actor=False, critic=True)
        return lr.item(), lc.detach()

    @torch.no_grad()
    def kl_to_rollout_policy(self, data) -> float:
        """Mean KL(pi_old || pi) estimated from the stored log-probs (Schulman's k3 estimator)."""
        logp = self.agent.log_prob(data["obs"], data["actions"])
        log_ratio = logp - data["logp"]
        return float((torch.exp(log_ratio) - 1 - log_ratio).mean())

    def update(self, data: dict) -> dict:
        """``update_iters`` passes over minibatches: critics and policy, with the KL early stop.

        The actor's and the critics' losses share one backward pass per minibatch; they touch
        disjoint parameters, so this equals a critic step followed by an actor step.
        """
        cfg = self.cfg
        k = self.agent.num_costs
        sums = torch.zeros(4 + k)  # actor loss, reward critic, entropy, clip fraction, then each cost critic
        count = 0
        kl, stop_iter = 0.0, cfg.update_iters
        keys = self.BATCH_KEYS if self.uses_cost_advantage else tuple(k for k in self.BATCH_KEYS if k != "adv_c")
        adv_r, adv_c = normalise_advantages(cfg, "epoch", data["adv_r"], data["adv_c"])
        data = {**data, "adv_r": adv_r, "adv_c": adv_c}
        fast = self.fast_update()
        if fast is not None:  # the same passes, compiled with numba or written out in NumPy
            return fast.update(data, keys)
        for it in range(cfg.update_iters):
            for mb in self.minibatches(data, keys):
                closs, lr, lc = self.critic_loss(mb)
                aloss, ent, clipped = self.actor_loss(mb)
                self.step(closs + aloss, actor=True, critic=True)
                sums += torch.cat([torch.stack([aloss.detach(), lr.detach(), ent.detach(), clipped]),
                                   lc.detach().reshape(-1)])
                count += 1
            kl = self.kl_to_rollout_policy(data)
            if cfg.kl_early_stop and kl > cfg.target_kl:
                stop_iter = it + 1
                break
        means = (sums / max(count, 1)).tolist()
        return update_columns(self.agent.cost_names, means[0], means[1], means[4:], means[2], kl, stop_iter,
                              **{"Train/ClipFraction": means[3]})

    def state_dict(self) -> dict:
        return {"opt": self.opt.state_dict(), "generator": self.generator.get_state()}

    def load_state_dict(self, s: dict) -> None:
        self.opt.load_state_dict(s["opt"])
        self.generator.set_state(s["generator"])

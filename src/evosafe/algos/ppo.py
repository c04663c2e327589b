"""PPO with a reward critic and a cost critic: the update rule every other algorithm extends.

Schulman et al. 2017, clipped surrogate objective

    L(theta) = E[ min(r_t A_t, clip(r_t, 1 - eps, 1 + eps) A_t) ],   r_t = pi(a_t|s_t) / pi_old(a_t|s_t)

over ``update_iters`` passes of shuffled minibatches, with both critics regressed on their GAE
targets in the same minibatches, a KL early stop, gradient-norm clipping and linear learning-rate
decay. PPO ignores the cost in its update but learns the cost critic, so that every algorithm
reports and can be compared on cost.

Subclasses change one thing each: :meth:`policy_advantage` (how reward and cost advantages combine
into the advantage the surrogate uses, e.g. Lagrangian PPO and IPO), :meth:`begin_epoch` (state
updated from the last epoch's episodic cost, e.g. a multiplier), or :meth:`update_policy` as a
whole (CPO's trust-region step).
"""

from __future__ import annotations

import torch
from torch import nn

from ..rollout import NonFinite


def clipped_surrogate(logp, logp_old, adv, clip: float):
    """``-E[min(r A, clip(r, 1-clip, 1+clip) A)]`` and the ratios ``r``."""
    ratio = torch.exp(logp - logp_old)
    loss = -torch.min(ratio * adv, torch.clamp(ratio, 1.0 - clip, 1.0 + clip) * adv).mean()
    return loss, ratio


def standardize(x: torch.Tensor) -> torch.Tensor:
    return (x - x.mean()) / (x.std() + 1e-8) if x.numel() > 1 else x - x.mean()


class PPO:
    name = "ppo"

    def __init__(self, agent, cfg):
        self.agent, self.cfg = agent, cfg
        self.actor_opt = torch.optim.Adam(agent.actor_parameters(), lr=cfg.actor_lr, eps=1e-5)
        critics = list(agent.reward_critic.parameters()) + list(agent.cost_critic.parameters())
        self.critic_opt = torch.optim.Adam(critics, lr=cfg.critic_lr, eps=1e-5)
        self.generator = torch.Generator().manual_seed(cfg.seed + 1)  # minibatch shuffling

    # -- what subclasses change ---------------------------------------------------------------
    def begin_epoch(self, ep_cost: float) -> dict:
        """Called before each update with the mean episodic cost of recent episodes."""
        return {}

    def policy_advantage(self, adv_r: torch.Tensor, adv_c: torch.Tensor) -> torch.Tensor:
        """The advantage the surrogate maximises; PPO uses the reward advantage alone."""
        return adv_r

    # -- shared machinery ---------------------------------------------------------------------
    def set_lr_fraction(self, frac: float) -> None:
        for opt, lr in ((self.actor_opt, self.cfg.actor_lr), (self.critic_opt, self.cfg.critic_lr)):
            for g in opt.param_groups:
                g["lr"] = lr * frac

    def minibatches(self, n: int):
        perm = torch.randperm(n, generator=self.generator)
        bs = self.cfg.batch_size
        for i in range(0, n - bs + 1, bs):
            yield perm[i : i + bs]

    def critic_step(self, data, idx) -> tuple[float, float]:
        a, cfg = self.agent, self.cfg
        v_r, v_c = a.values(data["obs"][idx])
        loss_r = ((v_r - data["ret_r"][idx]) ** 2).mean()
        loss_c = ((v_c - data["ret_c"][idx]) ** 2).mean()
        loss = loss_r + loss_c
        if cfg.critic_norm_coef > 0:
            loss = loss + cfg.critic_norm_coef * sum((p**2).sum() for p in self.critic_opt.param_groups[0]["params"])
        if not torch.isfinite(loss):
            raise NonFinite("a critic loss became NaN or infinite")
        self.critic_opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.max_grad_norm > 0:
            nn.utils.clip_grad_norm_(self.critic_opt.param_groups[0]["params"], cfg.max_grad_norm)
        self.critic_opt.step()
        return loss_r.item(), loss_c.item()

    def actor_step(self, data, idx) -> tuple[float, float]:
        a, cfg = self.agent, self.cfg
        adv_r, adv_c = data["adv_r"][idx], data["adv_c"][idx]
        if cfg.adv_norm:
            adv_r, adv_c = standardize(adv_r), standardize(adv_c)
        dist = a.distribution(data["obs"][idx])
        logp = dist.log_prob(data["actions"][idx]).sum(-1)
        loss, _ = clipped_surrogate(logp, data["logp"][idx], self.policy_advantage(adv_r, adv_c), cfg.clip)
        entropy = dist.entropy().sum(-1).mean()
        loss = loss - cfg.entropy_coef * entropy
        if not torch.isfinite(loss):
            raise NonFinite("the policy loss became NaN or infinite")
        self.actor_opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.max_grad_norm > 0:
            nn.utils.clip_grad_norm_(self.agent.actor_parameters(), cfg.max_grad_norm)
        self.actor_opt.step()
        return loss.item(), entropy.item()

    @torch.no_grad()
    def kl_to_rollout_policy(self, data) -> float:
        """Mean KL(pi_old || pi) estimated from the stored log-probs (Schulman's k3 estimator)."""
        logp = self.agent.distribution(data["obs"]).log_prob(data["actions"]).sum(-1)
        log_ratio = logp - data["logp"]
        return float((torch.exp(log_ratio) - 1 - log_ratio).mean())

    def update_critics(self, data, idx, logs) -> None:
        lr, lc = self.critic_step(data, idx)
        logs["Loss/Loss_reward_critic"].append(lr)
        logs["Loss/Loss_cost_critic"].append(lc)

    def update(self, data: dict) -> dict:
        """``update_iters`` passes over minibatches: critics and policy, with the KL early stop."""
        cfg = self.cfg
        n = data["obs"].shape[0]
        logs = {"Loss/Loss_pi": [], "Loss/Loss_reward_critic": [], "Loss/Loss_cost_critic": [], "Train/Entropy": []}
        kl, stop_iter = 0.0, cfg.update_iters
        for it in range(cfg.update_iters):
            for idx in self.minibatches(n):
                self.update_critics(data, idx, logs)
                lp, ent = self.actor_step(data, idx)
                logs["Loss/Loss_pi"].append(lp)
                logs["Train/Entropy"].append(ent)
            kl = self.kl_to_rollout_policy(data)
            if cfg.kl_early_stop and kl > cfg.target_kl:
                stop_iter = it + 1
                break
        out = {k: sum(v) / len(v) for k, v in logs.items()}
        out.update({"Train/KL": kl, "Train/StopIter": stop_iter})
        return out

    def state_dict(self) -> dict:
        return {"actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
                "generator": self.generator.get_state()}

    def load_state_dict(self, s: dict) -> None:
        self.actor_opt.load_state_dict(s["actor_opt"])
        self.critic_opt.load_state_dict(s["critic_opt"])
        self.generator.set_state(s["generator"])

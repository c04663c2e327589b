"""IPO (Liu et al. 2020, "IPO: Interior-point Policy Optimization under Constraints").

PPO's clipped objective plus the log barrier ``log(d - J_C) / t``. Its gradient with respect to
the policy acts as a penalty ``kappa / (d - J_C)`` on the cost advantage (``kappa = 1 / t``,
default 0.01): negligible far inside the constraint, growing as J_C approaches the limit. The
penalty is capped at ``ipo_penalty_max`` (default 1.0) and held at the cap while the constraint
is violated (where the barrier is undefined). The surrogate maximises
``(A_R - penalty * A_C) / (1 + penalty)``.

J_C is the mean cost of the last ``log_window`` finished episodes (``constraint_estimate:
window``) and the advantages are standardised (A_R) and centred (A_C) once over the epoch
(``adv_norm_scope: epoch``), as OmniSafe 0.5.0's logger and buffer do: the ``ipo`` entry of
``ALGO_PRESETS``. A run saved before those options existed keeps the latest rollout's episodes
and per-minibatch standardisation (:mod:`evosafe.compat`). What each choice does on TurtleBot3Nav-v0
is measured in docs/results.

Several constraints: one barrier per constraint, ``sum_i log(d_i - J_C,i) / t``, whose gradient
penalises each cost advantage by its own ``kappa / (d_i - J_C,i)`` (each capped as above); the
surrogate maximises ``(A_R - sum_i p_i A_C,i) / (1 + sum_i p_i)``.
"""

from __future__ import annotations

import math

from .ppo import PPO, penalised_advantage


def ipo_penalty(ep_cost: float, cost_limit: float, kappa: float, penalty_max: float) -> float:
    slack = cost_limit - ep_cost
    if slack <= 0 or kappa / slack > penalty_max:
        return penalty_max
    return kappa / slack


class IPO(PPO):
    """IPO (Liu et al. 2020): PPO on the advantage penalised by the log barrier's weight
    ``kappa / (d - J_C)`` (capped at ``ipo_penalty_max``), recomputed before each update from the
    latest episodic cost.

    ``agent``, ``cfg``: as :class:`~evosafe.algos.ppo.PPO` (plus ``cost_limit``, ``ipo_kappa``,
    ``ipo_penalty_max``). With several constraints one barrier per constraint (:attr:`penalty` a
    list, in the order of ``agent.cost_names``).
    """

    uses_cost_advantage = True

    def __init__(self, agent, cfg):
        super().__init__(agent, cfg)
        self.limits = cfg.per_constraint("cost_limit", agent.cost_names)
        self.penalty = 0.0 if len(self.limits) == 1 else [0.0] * len(self.limits)

    def begin_epoch(self, ep_cost, ep_len: float) -> dict:
        c = self.cfg
        if len(self.limits) == 1:
            if not math.isnan(ep_cost):
                self.penalty = ipo_penalty(ep_cost, self.limits[0], c.ipo_kappa, c.ipo_penalty_max)
            return {"Misc/Penalty": self.penalty}
        self.penalty = [p if math.isnan(j) else ipo_penalty(float(j), d, c.ipo_kappa, c.ipo_penalty_max)
                        for p, j, d in zip(self.penalty, ep_cost, self.limits)]
        return {"Misc/Penalty": sum(self.penalty),
                **{f"Misc/Penalty/{n}": p for n, p in zip(self.agent.cost_names, self.penalty)}}

    def policy_advantage(self, adv_r, adv_c):
        return penalised_advantage(adv_r, adv_c, self.penalty)

    def state_dict(self):
        return {**super().state_dict(), "penalty": self.penalty}

    def load_state_dict(self, s):
        super().load_state_dict(s)
        self.penalty = list(s["penalty"]) if isinstance(s["penalty"], list) else s["penalty"]

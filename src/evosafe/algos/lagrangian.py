"""Lagrangian PPO (Ray et al. 2019; Stooke et al. 2020): PPO on a penalised advantage.

The constrained problem max J_R s.t. J_C <= d becomes min_{lambda >= 0} max_pi J_R - lambda (J_C - d).
Before each policy update the multiplier takes one step on its own loss, from the mean episodic
cost J_C of the most recently finished episodes:

* ``gradient`` (default): Adam on ``-lambda * (J_C - d)``, then ``lambda <- max(lambda, 0)``
  (initial value ``lagrangian_init``, learning rate ``lambda_lr``; references 0.001 and 0.035);
* ``pid`` (Stooke et al. 2020, "Responsive Safety in RL by PID Lagrangian Methods"):
  ``lambda = max(0, Kp * EMA(J_C - d) + I + Kd * max(0, EMA(J_C) - EMA(J_C) d_delay epochs ago))``
  with ``I <- max(0, I + Ki * (J_C - d))``: the integral term is the gradient method, the
  proportional and derivative terms damp its oscillations.

The surrogate then maximises ``(A_R - lambda * A_C) / (1 + lambda)``.

Several constraints (the paper's CMDP with k costs and a limit d_i each): one multiplier per
constraint, each driven by its own J_C,i and d_i (``cost_limit``, ``lagrangian_init`` and
``lambda_lr`` take one value per constraint), and the surrogate maximises
``(A_R - sum_i lambda_i A_C,i) / (1 + sum_i lambda_i)``, the Lagrangian
``J_R - sum_i lambda_i (J_C,i - d_i)`` rescaled as for one constraint.
"""

from __future__ import annotations

import math
from collections import deque

import torch

from .ppo import PPO, penalised_advantage


def cfg_value(cfg, name: str, value):
    """``value``, or the configuration's one value of a per-constraint option."""
    return float(value) if value is not None else cfg.per_constraint(name, ("cost",))[0]


class GradientLagrange:
    """One constraint's multiplier by gradient ascent on its dual (``limit`` d, ``init``, ``lr``;
    by default the configuration's single values)."""

    def __init__(self, cfg, limit: float | None = None, init: float | None = None, lr: float | None = None):
        limit, init, lr = (cfg_value(cfg, n, v) for n, v in (("cost_limit", limit), ("lagrangian_init", init),
                                                             ("lambda_lr", lr)))
        self.cfg, self.limit = cfg, limit
        self.value = torch.nn.Parameter(torch.tensor(float(init)))
        self.opt = torch.optim.Adam([self.value], lr=lr)

    def update(self, ep_cost: float) -> float:
        loss = -self.value * (ep_cost - self.limit)
        self.opt.zero_grad()
        loss.backward()
        self.opt.step()
        with torch.no_grad():
            self.value.clamp_(min=0.0)
        return float(self.value.detach())

    def __float__(self):
        return float(self.value.detach())

    def state_dict(self):
        return {"value": self.value.detach().clone(), "opt": self.opt.state_dict()}

    def load_state_dict(self, s):
        with torch.no_grad():
            self.value.copy_(s["value"])
        self.opt.load_state_dict(s["opt"])


class PIDLagrange:
    """One constraint's multiplier by the PID rule of Stooke et al. (``limit`` d, ``init``; by
    default the configuration's single values; ``lr`` is not used)."""

    def __init__(self, cfg, limit: float | None = None, init: float | None = None, lr: float | None = None):
        limit, init = cfg_value(cfg, "cost_limit", limit), cfg_value(cfg, "lagrangian_init", init)
        self.cfg, self.limit = cfg, limit
        self.lam = float(init)
        self.integral = float(init)
        self.delta_ema = 0.0
        self.cost_ema = 0.0
        self.history = deque([0.0], maxlen=cfg.pid_d_delay)

    def update(self, ep_cost: float) -> float:
        c, a = self.cfg, self.cfg.pid_ema
        delta = ep_cost - self.limit
        self.integral = max(0.0, self.integral + c.pid_ki * delta)
        self.delta_ema = a * self.delta_ema + (1 - a) * delta
        self.cost_ema = a * self.cost_ema + (1 - a) * ep_cost
        derivative = max(0.0, self.cost_ema - self.history[0])
        self.lam = max(0.0, c.pid_kp * self.delta_ema + self.integral + c.pid_kd * derivative)
        self.history.append(self.cost_ema)
        return self.lam

    def __float__(self):
        return self.lam

    def state_dict(self):
        return {"lam": self.lam, "integral": self.integral, "delta_ema": self.delta_ema, "cost_ema": self.cost_ema,
                "history": list(self.history)}

    def load_state_dict(self, s):
        self.lam, self.integral = s["lam"], s["integral"]
        self.delta_ema, self.cost_ema = s["delta_ema"], s["cost_ema"]
        self.history = deque(s["history"], maxlen=self.cfg.pid_d_delay)


def multipliers(cfg, cost_names) -> list:
    """One multiplier per constraint, each with its own limit, initial value and learning rate."""
    kind = PIDLagrange if cfg.lagrangian_method == "pid" else GradientLagrange
    per = [cfg.per_constraint(name, cost_names) for name in ("cost_limit", "lagrangian_init", "lambda_lr")]
    return [kind(cfg, d, init, lr) for d, init, lr in zip(*per)]


class PPOLag(PPO):
    """Lagrangian PPO: PPO on the penalised advantage (A_R - lambda A_C) / (1 + lambda), the
    multiplier lambda updated before each update from the latest episodic cost J_C against the
    limit d (``lagrangian_method``: gradient ascent with Adam, or PID).

    ``agent``, ``cfg``: as :class:`~evosafe.algos.ppo.PPO` (plus ``cost_limit``,
    ``lagrangian_init``, ``lambda_lr`` and the ``pid_*`` gains). With several constraints one
    multiplier per constraint (:attr:`multipliers`, in the order of ``agent.cost_names``), each
    driven by its own J_C,i and d_i.
    """

    uses_cost_advantage = True

    def __init__(self, agent, cfg):
        super().__init__(agent, cfg)
        self.multipliers = multipliers(cfg, agent.cost_names)
        self.multiplier = self.multipliers[0]  # the one multiplier of a single constraint

    def begin_epoch(self, ep_cost, ep_len: float) -> dict:
        if len(self.multipliers) == 1:
            if not math.isnan(ep_cost):  # NaN: no episode has ended yet
                self.multiplier.update(ep_cost)
            return {"Metrics/LagrangeMultiplier": float(self.multiplier)}
        for m, j in zip(self.multipliers, ep_cost):
            if not math.isnan(j):
                m.update(float(j))
        lams = [float(m) for m in self.multipliers]
        return {"Metrics/LagrangeMultiplier": sum(lams),
                **{f"Metrics/LagrangeMultiplier/{n}": v for n, v in zip(self.agent.cost_names, lams)}}

    def policy_advantage(self, adv_r, adv_c):
        if len(self.multipliers) == 1:
            return penalised_advantage(adv_r, adv_c, float(self.multiplier))
        return penalised_advantage(adv_r, adv_c, [float(m) for m in self.multipliers])

    def state_dict(self):
        states = [m.state_dict() for m in self.multipliers]
        return {**super().state_dict(), "multiplier": states[0] if len(states) == 1 else states}

    def load_state_dict(self, s):
        super().load_state_dict(s)
        states = s["multiplier"] if isinstance(s["multiplier"], list) else [s["multiplier"]]
        for m, state in zip(self.multipliers, states, strict=True):
            m.load_state_dict(state)

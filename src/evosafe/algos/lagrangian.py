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
"""

from __future__ import annotations

import math
from collections import deque

import torch

from .ppo import PPO, penalised_advantage


class GradientLagrange:
    def __init__(self, cfg):
        self.cfg = cfg
        self.value = torch.nn.Parameter(torch.tensor(float(cfg.lagrangian_init)))
        self.opt = torch.optim.Adam([self.value], lr=cfg.lambda_lr)

    def update(self, ep_cost: float) -> float:
        loss = -self.value * (ep_cost - self.cfg.cost_limit)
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
    def __init__(self, cfg):
        self.cfg = cfg
        self.lam = float(cfg.lagrangian_init)
        self.integral = float(cfg.lagrangian_init)
        self.delta_ema = 0.0
        self.cost_ema = 0.0
        self.history = deque([0.0], maxlen=cfg.pid_d_delay)

    def update(self, ep_cost: float) -> float:
        c, a = self.cfg, self.cfg.pid_ema
        delta = ep_cost - c.cost_limit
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


class PPOLag(PPO):
    uses_cost_advantage = True

    def __init__(self, agent, cfg):
        super().__init__(agent, cfg)
        self.multiplier = PIDLagrange(cfg) if cfg.lagrangian_method == "pid" else GradientLagrange(cfg)

    def begin_epoch(self, ep_cost: float, ep_len: float) -> dict:
        if not math.isnan(ep_cost):  # NaN: no episode has ended yet
            self.multiplier.update(ep_cost)
        return {"Metrics/LagrangeMultiplier": float(self.multiplier)}

    def policy_advantage(self, adv_r, adv_c):
        return penalised_advantage(adv_r, adv_c, float(self.multiplier))

    def state_dict(self):
        return {**super().state_dict(), "multiplier": self.multiplier.state_dict()}

    def load_state_dict(self, s):
        super().load_state_dict(s)
        self.multiplier.load_state_dict(s["multiplier"])

"""The evolutionary step of SUPE-RL with safety-informed mutations (SM-PPO), for any algorithm.

Every ``evo_every`` epochs, once the cost buffer holds a sensitivity batch: sample unsafe states
from B_C, compute Equation 4's sensitivity of the action-mean network on them, mutate the agent's
weights into ``population`` individuals, evaluate them with an unmutated copy of the agent in one
batched environment, and transfer the best qualifying individual into the agent. The step only
needs the agent's action-mean network and an environment, so it wraps any algorithm
(``--evolve safety|safe-abs|gaussian``).
"""

from __future__ import annotations

import os
import time

import numpy as np
import torch

from ..logging import CSVLog
from .cost_buffer import CostBuffer
from .mutations import OPERATORS, mutate
from .population import PopulationEvaluator, select, transfer
from .sensitivity import lambda_stats, sensitivity

__all__ = ["EvolutionStep", "CostBuffer", "sensitivity", "mutate", "select", "transfer", "OPERATORS"]


class EvolutionStep:
    def __init__(self, cfg, agent, algo, obs_dim: int):
        self.cfg, self.agent, self.algo = cfg, agent, algo
        self.cost_buffer = CostBuffer(obs_dim, cfg.cost_buffer_size)
        self.generator = torch.Generator().manual_seed(cfg.seed + 2)  # mutation noise
        self.rng = np.random.default_rng(cfg.seed + 3)  # sensitivity batches
        self.generation = 0
        self.eval_steps = 0
        self.transfers = 0
        self.evaluator = None
        self.log = None

    def hook(self, obs: np.ndarray, cost: np.ndarray) -> None:
        self.cost_buffer.add(obs, cost)

    def ready(self, epoch: int) -> bool:
        """Every ``evo_every`` epochs; the safety operator also waits for a full batch in B_C."""
        if (epoch + 1) % self.cfg.evo_every:
            return False
        return self.cfg.evolve != "safety" or len(self.cost_buffer) >= self.cfg.sens_batch

    def sensitivity_states(self, rollout_obs: torch.Tensor) -> torch.Tensor:
        """Normalised states for Equation 4: unsafe ones from B_C, or rollout ones (SM-G-ABS)."""
        if self.cfg.evolve == "safety":
            raw = torch.from_numpy(self.cost_buffer.sample(self.cfg.sens_batch, self.rng))
            return self.agent.obs_norm(raw)
        idx = torch.from_numpy(self.rng.choice(len(rollout_obs), size=min(self.cfg.sens_batch, len(rollout_obs)), replace=False))
        return rollout_obs[idx]

    def run(self, epoch: int, rollout_obs: torch.Tensor, run_dir: str) -> dict:
        cfg, actor = self.cfg, self.agent.actor
        t0 = time.perf_counter()
        theta = {n: p.detach().clone() for n, p in actor.named_parameters()}
        stats = {"lambda_min": float("nan"), "lambda_median": float("nan"), "lambda_max_value": float("nan"),
                 "lambda_clamped_share": float("nan")}
        scale = None
        if cfg.evolve in ("safety", "safe-abs"):
            raw = sensitivity(actor, self.sensitivity_states(rollout_obs))
            stats = lambda_stats(raw, cfg.lambda_max)
            scale = {n: 1.0 / torch.clamp(v, min=cfg.lambda_max) for n, v in raw.items()}
        mutants, _ = mutate(theta, cfg.population, cfg.mut_std, scale, self.generator)
        params = {n: torch.cat([theta[n][None], mutants[n]]) for n in theta}
        if self.evaluator is None:
            self.evaluator = PopulationEvaluator(cfg.env, cfg.env_options, actor, cfg.population + 1, cfg.eval_episodes)
        log_std = self.agent.log_std.detach() if cfg.eval_stochastic else None
        seed = cfg.seed * 1_000_003 + 7919 * (self.generation + 1)
        on_cost = self.cost_buffer.add if cfg.eval_to_cost_buffer else None
        returns, costs, steps = self.evaluator.evaluate(params, self.agent.obs_norm, seed, log_std, self.generator,
                                                        on_cost)
        chosen = select(returns, costs)
        if chosen is not None:
            transfer(actor, {n: v[chosen] for n, v in params.items()}, cfg.transfer_tau)
            self.algo.reset_actor_optimizer()
            self.transfers += 1
        self.generation += 1
        self.eval_steps += steps
        wall = time.perf_counter() - t0
        row = {"Train/Epoch": epoch, "Evo/Generation": self.generation, "Evo/Chosen": -1 if chosen is None else chosen,
               **{f"R_{p}": float(returns[p]) for p in range(len(returns))},
               **{f"C_{p}": float(costs[p]) for p in range(len(costs))},
               **stats, "cost_buffer_size": len(self.cost_buffer), "eval_steps": steps, "wall_time": wall}
        if self.log is None:
            self.log = CSVLog(os.path.join(run_dir, "evolution.csv"))
        self.log.write(row)
        return {"Evo/Chosen": row["Evo/Chosen"], "Evo/AgentRet": float(returns[0]), "Evo/AgentCost": float(costs[0]),
                "Evo/BestCost": float(costs[chosen]) if chosen is not None else float("nan"), "Evo/Time": wall}

    def progress_columns(self, gen_row: dict | None) -> dict:
        """Columns every progress.csv row of an evolving run carries (NaN where no generation ran)."""
        nan = float("nan")
        out = {"Evo/Generation": self.generation, "Evo/Transfers": self.transfers, "Evo/EvalSteps": self.eval_steps,
               "Evo/CostBufferSize": len(self.cost_buffer), "Evo/Chosen": nan, "Evo/AgentRet": nan,
               "Evo/AgentCost": nan, "Evo/BestCost": nan, "Evo/Time": 0.0}
        out.update(gen_row or {})
        return out

    def summary(self) -> str | None:
        """Why no generation ran, when none did (e.g. too few unsafe states for one sensitivity
        batch, as in a short DoggoGoal1 run whose robot never reaches a hazard); else None."""
        if self.generation > 0:
            return None
        if self.cfg.evolve == "safety" and len(self.cost_buffer) < self.cfg.sens_batch:
            return (f"no evolutionary generation ran: the cost buffer holds {len(self.cost_buffer)} unsafe states, "
                    f"fewer than one sensitivity batch (sens_batch={self.cfg.sens_batch}); lower --sens-batch "
                    "or train longer")
        return f"no evolutionary generation ran: the run ended before epoch {self.cfg.evo_every} (evo_every)"

    def state_dict(self) -> dict:
        return {"cost_buffer": self.cost_buffer.state_dict(), "generator": self.generator.get_state(),
                "rng": self.rng.bit_generator.state, "generation": self.generation, "eval_steps": self.eval_steps,
                "transfers": self.transfers}

    def load_state_dict(self, s: dict) -> None:
        self.cost_buffer.load_state_dict(s["cost_buffer"])
        self.generator.set_state(s["generator"])
        self.rng.bit_generator.state = s["rng"]
        self.generation, self.eval_steps, self.transfers = s["generation"], s["eval_steps"], s["transfers"]

    def close(self) -> None:
        if self.evaluator is not None:
            self.evaluator.close()

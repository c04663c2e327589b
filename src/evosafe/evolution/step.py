"""The evolutionary step of SM-PPO: Algorithm 1 of the paper, one generation per call.

Every ``evo_every`` epochs, once the cost buffer B_C holds a sensitivity batch, :meth:`run` does
the paper's Algorithm 1, lines 1-4 (steps 1-4), then evaluation and selection (steps 5-6), one
line each:

1. sample a batch of unsafe states from B_C (``safe-abs``: ordinary states of the last rollout);
2. draw ``G ~ N(0, mut_std^2)`` per weight and individual;
3. compute Equation 4's sensitivity lambda of the action-mean network on that batch, with the
   ``lambda_max`` floor;
4. mutate: ``theta_p = theta_a + G / lambda`` (``gaussian``: ``theta_a + G``);
5. evaluate the individuals and an unmutated copy of the agent (index 0), all at once in one
   batched environment;
6. select the individual with the lowest cost among those at least as good as the agent (with
   several constraints: among those that dominate it, ``selection``);

and returns a :class:`Generation` record. Step 7, the transfer of the chosen individual into the
agent, is :class:`~evosafe.evolution.callback.EvolutionCallback`'s (it resets the algorithm's
optimiser moments and writes the logs). The step needs only the agent's action-mean network,
its observation statistics, an environment and its
own section of the configuration (:class:`~evosafe.config.EvolutionOptions`), so it wraps any
algorithm (``--evolve safety|safe-abs|gaussian``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from ..config import EvolutionOptions
from .cost_buffer import CostBuffer
from .mutations import draw_noise, gaussian_mutation, safety_mutation
from .population import PopulationEvaluator, select
from .sensitivity import floored, lambda_stats, sensitivity

NO_LAMBDAS = {"lambda_min": float("nan"), "lambda_median": float("nan"), "lambda_largest": float("nan"),
              "lambda_floored_share": float("nan")}


@dataclass
class Generation:
    """One generation: the individuals' fitness (index 0 is the agent's copy), the choice and the
    chosen individual's weights (``None`` when no individual qualified), and the statistics of
    the unfloored lambdas (NaN for the Gaussian operator)."""

    epoch: int
    number: int
    returns: np.ndarray
    costs: np.ndarray
    chosen: int | None
    winner: dict | None
    lambdas: dict
    cost_buffer_size: int
    eval_steps: int
    wall_time: float

    cost_names: tuple = ("cost",)

    def total_costs(self) -> np.ndarray:
        """Each individual's cost summed over the constraints (its one cost when there is one)."""
        return self.costs if self.costs.ndim == 1 else self.costs.sum(axis=1)

    def row(self) -> dict:
        """The generation's row of ``evolution.csv`` (``C_p``: the summed cost; with several
        constraints also ``C_p/<name>`` for each)."""
        per = {}
        if self.costs.ndim == 2:
            per = {f"C_{p}/{n}": float(v) for p, cs in enumerate(self.costs) for n, v in zip(self.cost_names, cs)}
        return {"Train/Epoch": self.epoch, "Evo/Generation": self.number,
                "Evo/Chosen": -1 if self.chosen is None else self.chosen,
                **{f"R_{p}": float(r) for p, r in enumerate(self.returns)},
                **{f"C_{p}": float(c) for p, c in enumerate(self.total_costs())}, **per,
                **self.lambdas, "cost_buffer_size": self.cost_buffer_size, "eval_steps": self.eval_steps,
                "wall_time": self.wall_time}


class EvolutionStep:
    """The evolutionary step of Algorithm 1 (Section 3): every ``evo_every`` epochs a population
    of mutated copies of the agent's policy is evaluated and the best replaces it when the
    selection rule allows.

    ``opts``: the run's evolution options (``evolve``, ``population``, ``mut_std``, ``eval_episodes``,
    ``cost_buffer_size``, ``sens_batch``, ...); ``agent``: the policy it mutates and may replace;
    ``seed``: the run's seed (the mutation noise and sensitivity batches draw from generators of
    their own, seeded from it); ``env_id``, ``env_options``: the task the population is evaluated
    on; ``obs_dim``: the observation size of the cost buffer B_C, filled by the rollout with the
    states where a cost was paid.
    """

    def __init__(self, opts: EvolutionOptions, agent, seed: int, env_id: str, env_options: dict, obs_dim: int):
        self.opts, self.agent = opts, agent
        self.seed, self.env_id, self.env_options = seed, env_id, env_options
        self.cost_buffer = CostBuffer(obs_dim, opts.cost_buffer_size)
        self.generator = torch.Generator().manual_seed(seed + 2)  # mutation noise, sampled evaluation actions
        self.rng = np.random.default_rng(seed + 3)  # sensitivity batches
        self.generation = 0
        self.eval_steps = 0
        self.transfers = 0
        self.evaluator = None

    def hook(self, obs: np.ndarray, cost: np.ndarray) -> None:
        """After every rollout step: the unsafe states enter B_C (Section 3), which step 1 samples."""
        self.cost_buffer.add(obs, cost)

    def ready(self, epoch: int) -> bool:
        """Every ``evo_every`` epochs; the safety operator also waits for a full batch in B_C."""
        if (epoch + 1) % self.opts.evo_every:
            return False
        return self.opts.evolve != "safety" or len(self.cost_buffer) >= self.opts.sens_batch

    def run(self, epoch: int, rollout_obs: torch.Tensor) -> Generation:
        """One generation of Algorithm 1 (see the module doc); the agent is left unchanged."""
        o, actor = self.opts, self.agent.actor
        t0 = time.perf_counter()
        theta = {n: p.detach().clone() for n, p in actor.named_parameters()}
        lambdas = NO_LAMBDAS
        if o.evolve == "gaussian":
            g = draw_noise(theta, o.population, o.mut_std, self.generator)         # 2. G
            individuals = gaussian_mutation(theta, g)                               # 4. theta_a + G
        else:
            states = self.sensitivity_batch(rollout_obs)                            # 1. unsafe states
            g = draw_noise(theta, o.population, o.mut_std, self.generator)         # 2. G
            raw = sensitivity(actor, states)                                        # 3. Equation 4,
            lam, lambdas = floored(raw, o.lambda_max), lambda_stats(raw, o.lambda_max)  # its floor
            individuals = safety_mutation(theta, lam, g)                            # 4. theta_a + G / lambda
        params = {n: torch.cat([theta[n][None], individuals[n]]) for n in theta}   # index 0: the agent
        returns, costs, steps = self.evaluate(params)                               # 5. evaluate
        chosen = select(returns, costs, o.selection)                                # 6. select
        self.generation += 1
        self.eval_steps += steps
        self.transfers += chosen is not None
        winner = None if chosen is None else {n: v[chosen] for n, v in params.items()}
        return Generation(epoch, self.generation, returns, costs, chosen, winner, lambdas, len(self.cost_buffer),
                          steps, time.perf_counter() - t0, self.agent.cost_names)

    def sensitivity_batch(self, rollout_obs: torch.Tensor) -> torch.Tensor:
        """Normalised states for Equation 4: unsafe ones from B_C, or rollout ones (SM-G-ABS)."""
        if self.opts.evolve == "safety":
            raw = torch.from_numpy(self.cost_buffer.sample(self.opts.sens_batch, self.rng))
            return self.agent.obs_norm(raw)
        n = min(self.opts.sens_batch, len(rollout_obs))
        return rollout_obs[torch.from_numpy(self.rng.choice(len(rollout_obs), size=n, replace=False))]

    def evaluate(self, params: dict):
        """Mean return and cost of every individual over ``eval_episodes`` episodes (the same
        episode seeds for all), and the env steps they took."""
        o = self.opts
        if self.evaluator is None:
            self.evaluator = PopulationEvaluator(self.env_id, self.env_options, self.agent.actor, o.population + 1,
                                                 o.eval_episodes)
        log_std = self.agent.log_std.detach() if o.eval_stochastic else None
        seed = self.seed * 1_000_003 + 7919 * (self.generation + 1)
        on_cost = self.cost_buffer.add if o.eval_to_cost_buffer else None
        return self.evaluator.evaluate(params, self.agent.obs_norm, seed, log_std, self.generator, on_cost,
                                       o.eval_max_steps)

    def progress_columns(self, gen: Generation | None) -> dict:
        """Columns every progress.csv row of an evolving run carries (NaN where no generation ran)."""
        nan = float("nan")
        out = {"Evo/Generation": self.generation, "Evo/Transfers": self.transfers, "Evo/EvalSteps": self.eval_steps,
               "Evo/CostBufferSize": len(self.cost_buffer), "Evo/Chosen": nan, "Evo/AgentRet": nan,
               "Evo/AgentCost": nan, "Evo/BestCost": nan, "Evo/Time": 0.0}
        if gen is not None:
            total = gen.total_costs()
            out.update({"Evo/Chosen": -1 if gen.chosen is None else gen.chosen,
                        "Evo/AgentRet": float(gen.returns[0]), "Evo/AgentCost": float(total[0]),
                        "Evo/BestCost": nan if gen.chosen is None else float(total[gen.chosen]),
                        "Evo/Time": gen.wall_time})
        return out

    def summary(self) -> str | None:
        """Why no generation ran, when none did (e.g. too few unsafe states for one sensitivity
        batch, as in a short DoggoGoal1 run whose robot never reaches a hazard); else None."""
        if self.generation > 0:
            return None
        if self.opts.evolve == "safety" and len(self.cost_buffer) < self.opts.sens_batch:
            return (f"no evolutionary generation ran: the cost buffer holds {len(self.cost_buffer)} unsafe states, "
                    f"fewer than one sensitivity batch (sens_batch={self.opts.sens_batch}); lower --sens-batch "
                    "or train longer")
        return f"no evolutionary generation ran: the run ended before epoch {self.opts.evo_every} (evo_every)"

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

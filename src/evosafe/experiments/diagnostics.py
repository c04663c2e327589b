"""Diagnostics of single experiments, kept out of the library's hot modules.

* :func:`costliest_share`, :func:`sampled_costs`: where the episodic cost of a trained policy
  comes from (``studies/analysis/baselines_turtlebot3.py``, ``studies/analysis/cost_tail.py``);
* :func:`held_out_check`: whether CPO's linearisation is signal or the sampling noise of one batch
  (``studies/analysis/cpo_linearisation.py``).
"""

from __future__ import annotations

import numpy as np
import torch
from torch.nn.utils import parameters_to_vector, vector_to_parameters

from ..algos.cpo import cpo_step
from ..evaluation import load_agent, run_episodes


def costliest_share(costs: np.ndarray, frac: float = 0.1) -> float:
    """Share of the total cost incurred by the costliest ``frac`` of the episodes (0 if none cost).

    On TurtleBot3Nav-v0 the mean episodic cost is mostly a few episodes in which the robot stays
    pressed against an obstacle; this says how much.
    """
    costs = np.asarray(costs, dtype=float)
    total = costs.sum()
    k = max(1, round(frac * len(costs)))
    return float(np.sort(costs)[::-1][:k].sum() / total) if total > 0 else 0.0


def sampled_costs(run_dirs, episodes: int, seed: int = 10_000) -> np.ndarray:
    """Episodic costs of the final policies of ``run_dirs`` with sampled actions (the policy a
    cost limit is on), ``episodes`` each from episode seed ``seed``, concatenated."""
    out = []
    for run in run_dirs:
        agent, cfg = load_agent(run)
        out.append(run_episodes(agent, cfg.env, cfg.env_options, episodes, seed, deterministic=False)[1])
    return np.concatenate(out)


def held_out_check(algo, batches: list[dict]) -> dict:
    """CPO: how much of its local model a fresh batch confirms (``studies/analysis/cpo_linearisation.py``).

    ``batches`` are independent epochs collected with the current policy; the Fisher matrix is
    batch 0's. Within one batch, ``q = g^T H^-1 g``, ``r`` and ``s`` contain the sampling noise of
    ``g`` and ``b`` (the step fits it); across two batches the noise is independent and averages
    out, so the mean of ``g_i^T H^-1 b_j`` over ``i != j`` estimates the signal. The CPO step
    computed from batch 0 is then applied and the change of both surrogates measured on batch 0
    (what the line search sees) and on the other batches (held out). The parameters are restored.
    """
    lins = [algo.linearise(d, fisher_data=batches[0]) for d in batches]
    n = len(batches)
    pairs = [(i, j) for i in range(n) for j in range(n)]
    out = {}
    for name, u, v in (("q", "g", "xg"), ("r", "g", "xb"), ("s", "b", "xb")):
        m = {(i, j): float(getattr(lins[i], u) @ getattr(lins[j], v)) for i, j in pairs}
        out[name] = (sum(m[i, i] for i in range(n)) / n, sum(m[p] for p in pairs if p[0] != p[1]) / (n * n - n))
    l0 = lins[0]
    q, r, s = float(l0.g @ l0.xg), float(l0.g @ l0.xb), float(l0.b @ l0.xb)
    case, step, lam, nu = cpo_step(l0.xg, l0.xb, q, r, s, algo.c, algo.cfg.cpo_trust_region)
    params = algo.actor_params
    theta = parameters_to_vector(params).detach().clone()
    with torch.no_grad():
        before = [[float(v) for v in algo.surrogates(d, li.adv_r, li.adv_c)] for d, li in zip(batches, lins)]
        vector_to_parameters(theta + step, params)
        after = [[float(v) for v in algo.surrogates(d, li.adv_r, li.adv_c)] for d, li in zip(batches, lins)]
        kl = float(algo.kl(batches[0]["obs"], l0.mean_old, l0.log_std_old))
        vector_to_parameters(theta, params)
    d_r = [a[0] - b[0] for a, b in zip(after, before)]
    d_c = [a[1] - b[1] for a, b in zip(after, before)]
    out["step_reward"] = (d_r[0], sum(d_r[1:]) / (n - 1))
    out["step_cost"] = (d_c[0], sum(d_c[1:]) / (n - 1))
    out.update(case=case, lam=lam, nu=nu, c=algo.c, predicted_cost=float(l0.b @ step), kl=kl)
    return out

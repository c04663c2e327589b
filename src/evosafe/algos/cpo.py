"""CPO (Achiam et al. 2017, "Constrained Policy Optimization"): a trust-region step with a cost constraint.

Around the rollout policy theta_old, with the reward surrogate's gradient ``g``, the cost
surrogate's gradient ``b``, the Fisher matrix ``H`` of the mean KL and the constraint value
``c``, CPO solves

    max_x  g^T x    s.t.   c + b^T x <= 0,   1/2 x^T H x <= delta      (delta = cpo_trust_region)

analytically through its dual. With ``q = g^T H^-1 g``, ``r = g^T H^-1 b``, ``s = b^T H^-1 b``
(``H^-1 g`` and ``H^-1 b`` by conjugate gradient on Fisher-vector products, averaged over a
``fvp_fraction`` share of the epoch's states):

* case 4, ``b ~ 0`` and feasible, and case 3, feasible with the constraint out of reach of the
  trust region (``B = 2 delta - c^2 / s < 0``): the plain natural-gradient step
  ``sqrt(2 delta / q) H^-1 g``;
* cases 2 (feasible) and 1 (infeasible but recoverable), ``B >= 0``: the dual solution
  ``x = (H^-1 g - nu H^-1 b) / lambda`` with ``nu = max(0, (r + lambda c) / s)``, ``lambda`` the better
  of ``sqrt(A / B)`` (constraint active, ``A = q - r^2 / s``) and ``sqrt(q / 2 delta)`` (inactive),
  each projected onto the range of lambda where its case holds;
* case 0, infeasible and unrecoverable: the recovery step ``-sqrt(2 delta / s) H^-1 b`` that only
  reduces cost.

Two units of ``c`` (``cpo_constraint``). Achiam et al.'s ``per-step``: ``c = (J_C - d) / EpLen``,
the episodic excess per step, the units of the per-step surrogate whose change ``b^T x``
predicts. ``episodic`` (the default, OmniSafe 0.5.0's): ``c = J_C - d`` beside the same ``b``.
Then ``c^2 / s`` dwarfs ``2 delta`` whenever ``|J_C - d|`` exceeds ``sqrt(2 delta s)`` (a fraction
of one collision per episode), so a violated limit is case 0, the pure recovery step, and a
satisfied one case 3, the reward's natural step: CPO alternates between the two instead of
trading reward against a predicted cost change. What each unit does on our tasks is measured in
docs/results.

Several constraints (k > 1, each with its own limit d_i): the same problem with k linearised
constraints ``c_i + b_i^T x <= 0``, solved through its dual in k + 1 variables by
:func:`cpo_dual` (exact: every set of active constraints is tried, as the k = 1 formulas do for
their two regions); when no step within the trust region satisfies every linearised constraint,
the recovery step moves towards the smallest step that would (:func:`cpo_dual`'s recovery;
docs/baselines.md writes both down). With k = 1 the closed form above runs, unchanged.

A backtracking line search (factor ``line_search_decay``, up to ``line_search_steps``) then takes
the largest fraction of the step that keeps the mean KL within ``cpo_trust_region``, does not lower the
reward surrogate (cases 2 to 4), and does not raise the cost surrogate beyond ``max(0, -c)``.
The critics are regressed as in PPO.

OmniSafe 0.5.0's own step (``--cpo-solver omnisafe``) and its KL averaged over action dimensions
(``--cpo-kl mean``) are variants kept apart, in :mod:`evosafe.algos.cpo_omnisafe`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import torch
from torch.nn.utils import parameters_to_vector, vector_to_parameters

from .cpo_omnisafe import mean_over_actions, omnisafe_cpo_step
from .ppo import PPO, normalise_advantages, update_columns


def conjugate_gradient(Avp, b: torch.Tensor, iters: int, tol: float = 1e-10) -> torch.Tensor:
    """Solve ``A x = b`` for symmetric positive-definite ``A`` given only ``v -> A v``."""
    return conjugate_gradients(lambda ps: [Avp(p) for p in ps], [b], iters, tol)[0]


def conjugate_gradients(Avps, bs, iters: int, tol: float = 1e-10) -> list:
    """:func:`conjugate_gradient` for several right-hand sides ``bs`` side by side: each
    iteration asks ``Avps`` for ``A p`` of every system still running at once (CPO's
    Fisher-vector products then share one graph of the KL). Each system's arithmetic is that of
    a solve of its own, the same operations in the same order, so each solution is the same to
    the bit; a system stops when its residual falls below ``tol``."""
    x = [torch.zeros_like(b) for b in bs]
    r = [b.clone() for b in bs]
    p = [b.clone() for b in bs]
    rr = [ri @ ri for ri in r]
    running = list(range(len(bs)))
    for _ in range(iters):
        running = [i for i in running if not rr[i] < tol]
        if not running:
            break
        for i, Ap in zip(running, Avps([p[i] for i in running])):
            alpha = rr[i] / (p[i] @ Ap)
            x[i] += alpha * p[i]
            r[i] -= alpha * Ap
            rr_new = r[i] @ r[i]
            p[i] = r[i] + (rr_new / rr[i]) * p[i]
            rr[i] = rr_new
    return x


def cpo_step(xg, xb, q, r, s, c, delta):
    """The case and the step direction (see the module doc); ``xg = H^-1 g``, ``xb = H^-1 b``."""
    if s <= 1e-8 and c < 0:
        return 4, math.sqrt(2 * delta / q) * xg, 0.0, 0.0
    A = q - r * r / s
    B = 2 * delta - c * c / s
    if c < 0 and B < 0:
        return 3, math.sqrt(2 * delta / q) * xg, 0.0, 0.0
    if B >= 0:
        case = 2 if c < 0 else 1
        lam_a = math.sqrt(max(A, 0.0) / B) if B > 0 else math.inf
        lam_b = math.sqrt(q / (2 * delta))
        edge = -r / c if c != 0 else (0.0 if r > 0 else math.inf)  # where nu* = (r + lambda c) / s crosses 0
        clip = lambda v, lo, hi: max(lo, min(hi, v))  # noqa: E731
        if c < 0:  # nu* > 0 (constraint active) for lambda < edge
            lam_a, lam_b = clip(lam_a, 0.0, max(edge, 0.0)), clip(lam_b, max(edge, 0.0), math.inf)
        else:  # c >= 0: active for lambda > edge
            lam_a, lam_b = clip(lam_a, max(edge, 0.0), math.inf), clip(lam_b, 0.0, max(edge, 0.0))
        # the dual to minimise in each region (inf where the region is empty or lambda = 0)
        dual_a = A / (2 * lam_a) + lam_a * B / 2 - c * r / s if lam_a > 0 else math.inf
        dual_b = q / (2 * lam_b) + lam_b * delta if lam_b > 0 else math.inf
        lam = lam_a if dual_a <= dual_b else lam_b
        nu = max(0.0, (r + lam * c) / s)
        return case, (xg - nu * xb) / lam, lam, nu
    return 0, -math.sqrt(2 * delta / s) * xb, 0.0, math.sqrt(2 * delta / s)


def _subsets(indices):
    """Every subset of ``indices``, smallest first (the empty set first)."""
    out = [[]]
    for i in indices:
        out += [sub + [i] for sub in out]
    return sorted(out, key=len)


def cpo_dual(q: float, r, S, c, delta: float, tol: float = 1e-8):
    """CPO's step with k linearised constraints, through the dual (Achiam et al. 2017, Section 6.1).

    In the terms of the module doc, with ``B`` the k gradients ``b_i`` as rows: ``r = B H^-1 g``
    (k), ``S = B H^-1 B^T`` (k x k), ``c`` the k constraint values. The primal
    ``max g^T x  s.t.  c + B x <= 0,  1/2 x^T H x <= delta`` has the dual

        min_{lambda > 0, nu >= 0}  (q - 2 r^T nu + nu^T S nu) / (2 lambda) + lambda delta - c^T nu

    with ``x = H^-1 (g - B^T nu) / lambda``. For a set A of active constraints (nu_i > 0 exactly
    on A) its stationary point is, as for k = 1,

        lambda = sqrt((q - r_A^T S_AA^-1 r_A) / (2 delta - c_A^T S_AA^-1 c_A)),
        nu_A   = S_AA^-1 (r_A + lambda c_A),

    valid when nu_A >= 0 and every other constraint holds at x; the dual is convex, so a valid
    point is the optimum; each of the 2^k sets is tried and the valid one of least dual value is
    kept. Feasibility: the smallest step ``min 1/2 x^T H x s.t. c + B x <= 0`` has the value
    ``max_{mu >= 0} mu^T c - 1/2 mu^T S mu`` (again over active sets, ``mu_A = S_AA^-1 c_A``); the
    problem is feasible when it is at most delta. If not, the **recovery step** is that smallest
    step ``x* = -H^-1 B^T mu*``, scaled to the trust region's edge: ``x = sqrt(2 delta /
    mu*^T S mu*) x*``; with k = 1 this is Achiam et al.'s ``-sqrt(2 delta / s) H^-1 b``.
    Constraints whose ``S_ii <= tol`` (the step cannot change them) take no part.

    Returns ``(case, lam, nu)``: the step is ``(xg - nu @ xb) / lam`` for a dual solution, or
    ``-(nu @ xb)`` for the recovery (case 0, ``lam`` 0). Cases as for k = 1: 0 infeasible
    (recovery), 1 some constraint violated now but a step satisfies all, 2 satisfied now and some
    constraint active in the step, 3 none active (the reward's natural step).
    """
    r, S, c = np.asarray(r, np.float64), np.asarray(S, np.float64), np.asarray(c, np.float64)
    k = len(c)
    live = [i for i in range(k) if S[i, i] > tol]

    def solve(A, v):
        sub = S[np.ix_(A, A)]
        if np.linalg.cond(sub) > 1e12:
            return None
        return np.linalg.solve(sub, v)

    # the smallest step that satisfies every linearised constraint: max_{mu>=0} mu^T c - mu^T S mu / 2
    mu, need = np.zeros(k), 0.0
    for A in _subsets(live):
        if not A:
            continue
        m = solve(A, c[A])
        if m is None or (m < -tol).any():
            continue
        full = np.zeros(k)
        full[A] = np.maximum(m, 0.0)
        rest = [i for i in live if i not in A]
        if rest and (c[rest] - S[rest] @ full > tol * (1 + np.abs(c[rest]))).any():
            continue
        value = 0.5 * float(c[A] @ m)
        if value > need:
            mu, need = full, value
    dead_violated = any(c[i] > 0 for i in range(k) if i not in live)
    if need > delta or (dead_violated and need > 0):
        norm2 = float(mu @ S @ mu)
        return 0, 0.0, math.sqrt(2 * delta / norm2) * mu
    best = None
    for A in _subsets(live):
        nu = np.zeros(k)
        if not A:
            lam = math.sqrt(q / (2 * delta))
        else:
            rA, cA = solve(A, r[A]), solve(A, c[A])
            if rA is None:
                continue
            num, den = q - float(r[A] @ rA), 2 * delta - float(c[A] @ cA)
            if den <= 0:
                continue
            lam = math.sqrt(max(num, 0.0) / den)
            if lam <= 1e-12:
                continue
            nu[A] = rA + lam * cA  # S_AA^-1 (r_A + lam c_A)
            if (nu[A] < -tol * (1 + np.abs(nu[A]))).any():
                continue
            nu = np.maximum(nu, 0.0)
        rest = [i for i in live if i not in A]
        predicted = c[rest] + (r[rest] - S[rest] @ nu) / lam  # c_i + b_i^T x of the constraints left out
        if rest and (predicted > tol * (1 + np.abs(c[rest]))).any():
            continue
        dual = (q - 2 * float(r @ nu) + float(nu @ S @ nu)) / (2 * lam) + lam * delta - float(c @ nu)
        if best is None or dual < best[0]:
            best = (dual, lam, nu)
    if best is None:  # only numerically: no set passed its checks; take the recovery step
        norm2 = float(mu @ S @ mu)
        if norm2 > 0:
            return 0, 0.0, math.sqrt(2 * delta / norm2) * mu
        return 3, math.sqrt(q / (2 * delta)), np.zeros(k)
    _, lam, nu = best
    case = 1 if (c > 0).any() else (2 if (nu > 0).any() else 3)
    return case, lam, nu


class Linearisation(NamedTuple):
    """CPO's local model at theta_old (:meth:`CPO.linearise`): the advantages the surrogates use,
    the rollout policy's means and log-std (for the KL), both surrogates, their gradients ``g``
    (reward) and ``b`` (cost), and ``xg = H^-1 g``, ``xb = H^-1 b``."""

    adv_r: torch.Tensor
    adv_c: torch.Tensor
    mean_old: torch.Tensor
    log_std_old: torch.Tensor
    sur_r: torch.Tensor
    sur_c: torch.Tensor
    g: torch.Tensor
    b: torch.Tensor
    xg: torch.Tensor
    xb: torch.Tensor


class CPO(PPO):
    """CPO's update (this module's docstring has the step): the critics regressed as in PPO, then
    one trust-region step of the policy from the reward and cost surrogates' gradients.

    ``agent``, ``cfg``: as :class:`~evosafe.algos.ppo.PPO` (plus ``cost_limit`` and CPO's section:
    ``cpo_trust_region``, ``cpo_constraint``, ``cpo_kl``, ``cpo_solver``, ``cg_iters``,
    ``cg_damping``, ``fvp_fraction``, ``line_search_*``). :attr:`c` is the constraint value of
    the latest episodes (one per constraint with several, for :func:`cpo_dual`).
    """

    def __init__(self, agent, cfg):
        super().__init__(agent, cfg)
        self.limits = cfg.per_constraint("cost_limit", agent.cost_names)
        self.c = 0.0 if len(self.limits) == 1 else [0.0] * len(self.limits)

    def begin_epoch(self, ep_cost, ep_len: float) -> dict:
        """The constraint value c from the latest episodes: ``J_C - d`` (episodic, OmniSafe's, the
        default) or ``(J_C - d) / EpLen`` (per-step, the units of the per-step cost surrogate;
        Achiam et al.); with several constraints one c_i per constraint, each from its own J_C,i
        and d_i."""
        per_step = self.cfg.cpo_constraint == "per-step"
        value = lambda j, d: (j - d) / max(ep_len, 1.0) if per_step else j - d  # noqa: E731
        if len(self.limits) == 1:
            if not math.isnan(ep_cost):
                self.c = value(ep_cost, self.limits[0])
            return {}
        self.c = [ci if math.isnan(j) else value(float(j), d) for ci, j, d in zip(self.c, ep_cost, self.limits)]
        return {}

    def kl(self, obs, mean_old, log_std_old, mean=None):
        """KL(pi_old || pi) of the diagonal Gaussians in closed form, averaged over states and
        summed over action dimensions: the policies' KL (``--cpo-kl mean``: OmniSafe's variant,
        :func:`~evosafe.algos.cpo_omnisafe.mean_over_actions`); ``mean``: ``actor(obs)`` where
        the caller has it already."""
        a = self.agent
        mean, log_std = a.actor(obs) if mean is None else mean, a.log_std
        var_old, var = torch.exp(2 * log_std_old), torch.exp(2 * log_std)
        kl = log_std - log_std_old + (var_old + (mean_old - mean) ** 2) / (2 * var) - 0.5
        return kl.sum(-1).mean() if self.cfg.cpo_kl == "sum" else mean_over_actions(kl)

    def fisher_vector_product(self, obs, mean_old, log_std_old, damping):
        """``v -> (H + damping I) v``, H the Hessian of the mean KL at the rollout policy (the
        Fisher matrix), by differentiating the KL's gradient along ``v``."""
        fvps = self.fisher_vector_products(obs, mean_old, log_std_old, damping)
        return lambda v: fvps([v])[0]

    def fisher_vector_products(self, obs, mean_old, log_std_old, damping):
        """``[v1, v2, ...] -> [(H + damping I) v1, ...]``: the KL and its gradient's graph built
        once for all the vectors, each product then one backward pass through it (the same
        numbers as :meth:`fisher_vector_product` of each vector alone)."""
        params = self.actor_params

        def fvps(vs):
            kl = self.kl(obs, mean_old, log_std_old)
            grads = parameters_to_vector(torch.autograd.grad(kl, params, create_graph=True))
            out = []
            for j, v in enumerate(vs):
                hv = torch.autograd.grad(grads @ v, params, retain_graph=j < len(vs) - 1)
                out.append(parameters_to_vector(hv) + damping * v)
            return out

        return fvps

    def surrogates(self, data, adv_r, adv_c, mean=None):
        """The reward and cost surrogates (with k > 1 constraints the cost surrogate is ``(k,)``);
        ``mean``: the policy's mean on ``data["obs"]`` where the caller has it already."""
        ratio = torch.exp(self.agent.log_prob(data["obs"], data["actions"], mean) - data["logp"])
        if adv_c.ndim == 2:
            return (ratio * adv_r).mean(), (ratio[:, None] * adv_c).mean(0)
        return (ratio * adv_r).mean(), (ratio * adv_c).mean()

    def advantages(self, data):
        """The surrogates' advantages (:func:`~evosafe.algos.ppo.normalise_advantages`, stage ``cpo``)."""
        return normalise_advantages(self.cfg, "cpo", data["adv_r"], data["adv_c"])

    def linearise(self, data: dict, fisher_data: dict | None = None) -> "Linearisation":
        """The local model of the module doc at the current policy: the surrogates, their gradients
        ``g`` and ``b``, and ``H^-1 g``, ``H^-1 b`` by conjugate gradient on the Fisher matrix of
        ``fisher_data`` (default ``data``), estimated from a ``fvp_fraction`` share of its states."""
        cfg, a = self.cfg, self.agent
        fisher_data = data if fisher_data is None else fisher_data
        adv_r, adv_c = self.advantages(data)
        with torch.no_grad():
            mean_old, log_std_old = a.actor(data["obs"]), a.log_std.detach().clone()
        params = self.actor_params
        sur_r, sur_c = self.surrogates(data, adv_r, adv_c)
        g = parameters_to_vector(torch.autograd.grad(sur_r, params, retain_graph=True))
        if sur_c.ndim == 1:  # several constraints: one gradient b_i per constraint, as rows of (k, n)
            k = sur_c.shape[0]
            b = torch.stack([parameters_to_vector(torch.autograd.grad(sur_c[i], params, retain_graph=i < k - 1))
                             for i in range(k)])
        else:
            b = parameters_to_vector(torch.autograd.grad(sur_c, params))
        # the Fisher matrix is an average over states: every k-th state estimates it well and
        # makes each of the 2 x cg_iters products k times cheaper
        k = max(1, round(1 / cfg.fvp_fraction))
        f_obs = fisher_data["obs"][::k]
        if fisher_data is data:
            f_mean = mean_old[::k]
        else:
            with torch.no_grad():
                f_mean = a.actor(f_obs)
        fvps = self.fisher_vector_products(f_obs, f_mean, log_std_old, cfg.cg_damping)
        # H^-1 g and each H^-1 b_i, solved side by side on shared Fisher-vector products
        xg, *xbs = conjugate_gradients(fvps, [g, *(b if b.ndim == 2 else [b])], cfg.cg_iters)
        xb = torch.stack(xbs) if b.ndim == 2 else xbs[0]
        return Linearisation(adv_r, adv_c, mean_old, log_std_old, sur_r, sur_c, g, b, xg, xb)

    def line_search(self, data: dict, lin: "Linearisation", step: torch.Tensor, case: int):
        """Backtrack from the full step (factor ``line_search_decay``, up to ``line_search_steps``
        tries) to the first fraction whose mean KL is within the trust region, whose reward
        surrogate has not dropped (cases 2 to 4) and whose cost surrogate has risen by at most
        ``max(0, -c)``; the policy is left there, or at theta_old when no fraction passes.
        Returns ``(fraction, accepted try or -1, KL)``."""
        cfg, params = self.cfg, self.actor_params
        theta_old = parameters_to_vector(params).detach().clone()
        r_before = float(lin.sur_r.detach())
        c_before = lin.sur_c.detach().double().reshape(-1)
        slack = torch.as_tensor(self.c, dtype=torch.float64).reshape(-1).neg().clamp(min=0.0)  # max(0, -c_i)
        frac = 1.0
        with torch.no_grad():
            for j in range(cfg.line_search_steps):
                vector_to_parameters(theta_old + frac * step, params)
                mean = self.agent.actor(data["obs"])  # one forward a try, for the surrogates and the KL
                new_r, new_c = self.surrogates(data, lin.adv_r, lin.adv_c, mean)
                new_r, new_c = float(new_r), new_c.double().reshape(-1)
                kl = float(self.kl(data["obs"], lin.mean_old, lin.log_std_old, mean))
                ok = math.isfinite(new_r) and bool(torch.isfinite(new_c).all()) and kl <= cfg.cpo_trust_region
                ok = ok and (case <= 1 or new_r >= r_before)
                ok = ok and bool((new_c - c_before <= slack).all())
                if ok:
                    return frac, j, kl
                frac *= cfg.line_search_decay
            vector_to_parameters(theta_old, params)
        return 0.0, -1, 0.0

    def update(self, data: dict) -> dict:
        cfg, a = self.cfg, self.agent
        fast = self.fast_update()
        if fast is not None:  # the critics' passes compiled (update_backend numba), the same steps
            means = list(fast.critic_passes(data))
        else:
            sums, count = torch.zeros(1 + a.num_costs), 0
            for _ in range(cfg.update_iters):  # critics: regression as in PPO
                for mb in self.minibatches(data, self.CRITIC_KEYS):
                    lr, lc = self.critic_step(mb)
                    sums += torch.cat([torch.tensor([lr]), lc.reshape(-1)])
                    count += 1
            means = (sums / max(count, 1)).tolist()
        lin = self.linearise(data)
        if lin.b.ndim == 2:  # several constraints: the dual in k + 1 variables
            case, step, lam, nu = self.multi_constraint_step(lin)
            extra = {"Misc/Nu": float(nu.sum()), "Misc/ConstraintC": float(max(self.c)),
                     **{f"Misc/Nu/{n}": float(v) for n, v in zip(a.cost_names, nu)},
                     **{f"Misc/ConstraintC/{n}": float(v) for n, v in zip(a.cost_names, self.c)}}
        else:
            q, r, s = float(lin.g @ lin.xg), float(lin.g @ lin.xb), float(lin.b @ lin.xb)
            if cfg.cpo_solver == "closed-form":
                case, step, lam, nu = cpo_step(lin.xg, lin.xb, q, r, s, self.c, cfg.cpo_trust_region)
            else:
                bb = float(lin.b @ lin.b)
                case, step, lam, nu = omnisafe_cpo_step(lin.xg, lin.xb, q, r, s, self.c, cfg.cpo_trust_region, bb)
            extra = {"Misc/Nu": nu, "Misc/ConstraintC": self.c}
        frac, accepted, kl = self.line_search(data, lin, step, case)
        return update_columns(a.cost_names, -float(lin.sur_r.detach()), means[0], means[1:], float(a.entropy().detach()),
                              kl, cfg.update_iters, **{"Misc/CPOCase": case, "Misc/StepFrac": frac,
                                                       "Misc/AcceptedStep": accepted, "Misc/Lambda": lam, **extra})

    def multi_constraint_step(self, lin: "Linearisation"):
        """The step of :func:`cpo_dual` from the linearisation's k gradients: ``(case, step, lambda, nu)``."""
        g, xg, B, XB = (t.double() for t in (lin.g, lin.xg, lin.b, lin.xb))
        q, r, S = float(g @ xg), (B @ xg).numpy(), (B @ XB.T).numpy()
        S = 0.5 * (S + S.T)  # b_i^T H^-1 b_j by two conjugate-gradient solves: symmetric up to their error
        case, lam, nu = cpo_dual(q, r, S, np.asarray(self.c, np.float64), self.cfg.cpo_trust_region)
        mix = torch.from_numpy(nu) @ XB
        step = -mix if case == 0 else (xg - mix) / lam
        return case, step.to(lin.g.dtype), lam, nu

    def state_dict(self):
        return {**super().state_dict(), "c": self.c}

    def load_state_dict(self, s):
        super().load_state_dict(s)
        self.c = s["c"]

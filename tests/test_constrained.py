"""Lagrangian PPO, CPO and IPO: their math against hand-made cases, and short runs of each."""

import csv
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from evosafe.agent import Agent
from evosafe.algos.cpo import CPO, conjugate_gradient, cpo_step
from evosafe.algos.cpo_omnisafe import omnisafe_cpo_step
from evosafe.experiments.diagnostics import held_out_check
from evosafe.algos.ipo import ipo_penalty
from evosafe.algos.lagrangian import GradientLagrange, PIDLagrange
from evosafe.config import make_config
from evosafe.rundir import check_new_run, init_run_dir
from evosafe.trainer import Trainer


def test_conjugate_gradient_solves_a_known_spd_system():
    rng = np.random.default_rng(0)
    m = rng.normal(size=(12, 12))
    A = m @ m.T + 12 * np.eye(12)
    b = rng.normal(size=12)
    At, bt = torch.tensor(A), torch.tensor(b)
    x = conjugate_gradient(lambda v: At @ v, bt, iters=15)
    assert np.allclose(x.numpy(), np.linalg.solve(A, b), atol=1e-8)
    x3 = conjugate_gradient(lambda v: At @ v, bt, iters=3)  # fewer iterations: a rougher answer
    assert not np.allclose(x3.numpy(), np.linalg.solve(A, b), atol=1e-8)


def _reference_cg(Avp, b, iters, tol=1e-10):
    """The textbook loop, one system alone (what conjugate_gradients must equal to the bit)."""
    x, r, p = torch.zeros_like(b), b.clone(), b.clone()
    rr = r @ r
    for _ in range(iters):
        if rr < tol:
            break
        Ap = Avp(p)
        alpha = rr / (p @ Ap)
        x += alpha * p
        r -= alpha * Ap
        rr_new = r @ r
        p = r + (rr_new / rr) * p
        rr = rr_new
    return x


def test_side_by_side_solves_equal_solves_of_their_own_to_the_bit():
    """Three systems solved side by side, one of them converged after one step (its right-hand
    side an eigenvector): each solution equals its own solve's bit for bit; and CPO's Fisher
    products of several vectors on one graph equal each vector's own product bit for bit."""
    from evosafe.algos.cpo import conjugate_gradients

    rng = np.random.default_rng(1)
    m = rng.normal(size=(10, 10))
    A = torch.tensor(m @ m.T + 10 * np.eye(10))
    w, V = torch.linalg.eigh(A)
    bs = [torch.tensor(rng.normal(size=10)), V[:, 3].clone() * 2.0, torch.tensor(rng.normal(size=10))]
    calls = []

    def Avps(ps):
        calls.append(len(ps))
        return [A @ p for p in ps]

    got = conjugate_gradients(Avps, bs, iters=8)
    for b, x in zip(bs, got):
        assert torch.equal(x, _reference_cg(lambda v: A @ v, b, 8))
    assert calls[0] == 3 and calls[-1] == 2  # the eigenvector's system stopped early

    cfg = make_config({"algo": "cpo", "hidden_sizes": [8], "cost_limit": [1.0, 1.0]})
    agent = Agent(3, 2, cfg, cost_names=("a", "b"))
    algo = CPO(agent, cfg)
    obs = torch.randn(40, 3)
    with torch.no_grad():
        mean_old, log_std_old = agent.actor(obs), agent.log_std.detach().clone()
    one = algo.fisher_vector_product(obs, mean_old, log_std_old, damping=0.1)
    many = algo.fisher_vector_products(obs, mean_old, log_std_old, damping=0.1)
    n = sum(p.numel() for p in algo.actor_params)
    vs = [torch.randn(n) for _ in range(3)]
    for v, hv in zip(vs, many(vs)):
        assert torch.equal(hv, one(v))


def test_fisher_vector_product_matches_the_explicit_fisher():
    torch.manual_seed(0)
    cfg = make_config({"algo": "cpo", "hidden_sizes": [3], "init_std": 0.7})
    agent = Agent(2, 2, cfg)
    algo = CPO(agent, cfg)
    obs = torch.randn(6, 2)
    with torch.no_grad():
        mean_old, log_std_old = agent.actor(obs), agent.log_std.detach().clone()
    fvp = algo.fisher_vector_product(obs, mean_old, log_std_old, damping=0.0)
    # Fisher of N(mu_w(s), diag sigma^2) in (w, log sigma): E_s[J^T diag(1/sigma^2) J] and 2 I
    params = [p for p in agent.actor.parameters()]
    nw = sum(p.numel() for p in params)
    F = torch.zeros(nw + 2, nw + 2)
    inv_var = torch.exp(-2 * agent.log_std.detach())
    for s in obs:
        J = torch.autograd.functional.jacobian(
            lambda *ps: torch.func.functional_call(agent.actor, dict(zip([n for n, _ in agent.actor.named_parameters()], ps)), (s[None],))[0],
            tuple(params))
        J = torch.cat([j.reshape(2, -1) for j in J], dim=1)
        F[:nw, :nw] += J.T @ torch.diag(inv_var) @ J / len(obs)
    F[nw:, nw:] = 2 * torch.eye(2)
    v = torch.randn(nw + 2)
    assert torch.allclose(fvp(v), F @ v, atol=1e-5)
    damped = algo.fisher_vector_product(obs, mean_old, log_std_old, damping=0.1)
    assert torch.allclose(damped(v), F @ v + 0.1 * v, atol=1e-5)


DELTA = 0.01


def check(case, step, want_case, want_step):
    assert case == want_case
    assert np.allclose(step.numpy(), want_step, atol=1e-4), step


def test_cpo_cases_on_hand_made_values():
    # H = I, so H^-1 g = g and H^-1 b = b; q = g.g, r = g.b, s = b.b
    e1, e2 = torch.tensor([1.0, 0.0]), torch.tensor([0.0, 1.0])

    def run(g, b, c):
        return cpo_step(g, b, float(g @ g), float(g @ b), float(b @ b), c, DELTA)

    # case 4: no cost gradient, feasible -> natural-gradient step of KL exactly delta
    check(*run(e1, torch.zeros(2), -1.0)[:2], 4, [math.sqrt(0.02), 0.0])
    # case 3: feasible and the constraint is out of reach (B = 0.02 - 1 < 0)
    check(*run(e1, e2, -1.0)[:2], 3, [math.sqrt(0.02), 0.0])
    # case 0: infeasible, unrecoverable (B < 0): pure cost descent of KL delta
    check(*run(e1, e2, 1.0)[:2], 0, [0.0, -math.sqrt(0.02)])
    # case 1: infeasible but recoverable: lambda = sqrt(A/B) = 7.559, nu = lambda c = 0.378
    case, step, lam, nu = run(e1, e2, 0.05)
    check(case, step, 1, [1 / 7.5593, -0.05])
    assert lam == pytest.approx(math.sqrt(1 / 0.0175), rel=1e-4) and nu == pytest.approx(0.37796, rel=1e-4)
    # case 2: feasible, the plain step would break the constraint (b = (0.6, 0.8), c = -0.05)
    b = torch.tensor([0.6, 0.8])
    case, step, lam, nu = run(e1, b, -0.05)
    check(case, step, 2, [0.13580, -0.03937])
    assert lam == pytest.approx(math.sqrt(0.64 / 0.0175), rel=1e-4) and nu == pytest.approx(0.2977, rel=1e-3)
    for s, c, bb in ((run(e1, e2, 0.05)[1], 0.05, e2), (step, -0.05, b)):
        assert 0.5 * float(s @ s) == pytest.approx(DELTA, rel=1e-4)  # on the trust-region boundary
        assert c + float(bb @ s) == pytest.approx(0.0, abs=1e-6)  # and on the constraint
    # case 2 with the constraint inactive: the plain step already satisfies it
    case, step, lam, nu = run(e1, torch.tensor([-0.6, 0.8]), -0.05)
    assert case == 2 and nu == 0.0
    check(case, step, 2, [math.sqrt(0.02), 0.0])


def test_the_two_units_of_c_on_one_hand_made_problem():
    # H = I, g = e1, b = e2 (q = s = 1, r = 0); episodes of 1000 steps, J_C 20 over the limit d = 25
    e1, e2 = torch.tensor([1.0, 0.0]), torch.tensor([0.0, 1.0])
    agent = Agent(3, 2, make_config({}))

    def step_for(unit, ep_cost):
        algo = CPO(agent, make_config({"algo": "cpo", "cpo_constraint": unit}))
        algo.begin_epoch(ep_cost, 1000.0)
        return cpo_step(e1, e2, 1.0, 0.0, 1.0, algo.c, DELTA)

    # per-step c = 0.02: B = 0.02 - 0.0004 > 0, case 1: lambda = sqrt(1 / 0.0196) = 7.143,
    # nu = lambda c = 0.1429, the step (e1 - nu e2) / lambda trades return against the predicted cost
    case, step, lam, nu = step_for("per-step", 45.0)
    check(case, step, 1, [0.14, -0.02])
    assert lam == pytest.approx(1 / math.sqrt(0.0196), rel=1e-6) and nu == pytest.approx(0.02 / math.sqrt(0.0196), rel=1e-6)
    # episodic c = 20: B = 0.02 - 400 < 0, case 0: the pure recovery step -sqrt(2 delta / s) b
    check(*step_for("episodic", 45.0)[:2], 0, [0.0, -math.sqrt(0.02)])
    # 20 under the limit: per-step c = -0.02 is case 2 with the constraint inactive (nu = 0), episodic
    # c = -20 case 3; both take the reward's natural step sqrt(2 delta / q) g
    case, step, _, nu = step_for("per-step", 5.0)
    assert case == 2 and nu == 0.0
    check(case, step, 2, [math.sqrt(0.02), 0.0])
    check(*step_for("episodic", 5.0)[:2], 3, [math.sqrt(0.02), 0.0])


def test_omnisafe_cpo_step_on_hand_made_values():
    # the same H = I problems; OmniSafe 0.5.0's step agrees with the closed form where r = g.b = 0
    # and where the case needs no dual (0, 3, 4), and differs where r != 0 in cases 1 and 2
    e1, e2 = torch.tensor([1.0, 0.0]), torch.tensor([0.0, 1.0])

    def both(g, b, c):
        q, r, s = float(g @ g), float(g @ b), float(b @ b)
        return cpo_step(g, b, q, r, s, c, DELTA), omnisafe_cpo_step(g, b, q, r, s, c, DELTA, float(b @ b))

    for b, c, want_case in ((torch.zeros(2), -1.0, 4), (e2, -1.0, 3), (e2, 1.0, 0), (e2, 0.05, 1)):
        ours, theirs = both(e1, b, c)
        assert theirs[0] == ours[0] == want_case
        assert np.allclose(theirs[1].numpy(), ours[1].numpy(), atol=1e-6)
    # case 2, b = (0.6, 0.8), c = -0.05 (r = 0.6): A = 0.64, B = 0.0175; the ranges split at
    # r / c = -12, so lambda_a = sqrt(A / B) = 6.05 is clamped into [0, -12] (torch.clamp gives the
    # upper end, -12), lambda_b = sqrt(1 / 0.02) = 7.07 stays; f_a(-12) = 0.1617 > f_b = -0.1414
    # picks lambda = -12 and nu = (12 * 0.05 - 0.6)_+ = 0: the step -g / 12 points against g
    ours, theirs = both(e1, torch.tensor([0.6, 0.8]), -0.05)
    assert theirs[0] == 2 and theirs[2] == pytest.approx(-12.0, rel=1e-6) and theirs[3] == pytest.approx(0.0, abs=1e-6)
    check(theirs[0], theirs[1], 2, [-1 / 12, 0.0])
    check(ours[0], ours[1], 2, [0.13580, -0.03937])  # the closed form: on the boundary and the constraint
    # case 2, b = (-0.6, 0.8) (r = -0.6): the split is at 12, lambda = 6.05 (f_a = -0.1358 > f_b(12) =
    # -0.1617), nu = 0.6 - 6.05 * 0.05 = 0.298, step (g - nu b) / lambda = (0.1949, -0.0394): a KL of
    # 0.0198, twice the trust region; the closed form's constraint is inactive here, its step g / 7.07
    ours, theirs = both(e1, torch.tensor([-0.6, 0.8]), -0.05)
    check(theirs[0], theirs[1], 2, [0.19490, -0.03937])
    assert theirs[2] == pytest.approx(math.sqrt(0.64 / 0.0175), rel=1e-5) and theirs[3] == pytest.approx(0.29763, rel=1e-4)
    check(ours[0], ours[1], 2, [math.sqrt(0.02), 0.0])


def test_cpo_constraint_units_and_kl_variants():
    agent = Agent(3, 2, make_config({}))
    per_step = CPO(agent, make_config({"algo": "cpo", "cpo_constraint": "per-step"}))
    episodic = CPO(agent, make_config({"algo": "cpo"}))  # the default
    per_step.begin_epoch(45.0, 1000.0)
    episodic.begin_epoch(45.0, 1000.0)
    assert per_step.c == pytest.approx(0.02) and episodic.c == pytest.approx(20.0)  # (45 - 25) / 1000 and 45 - 25
    # KL of N(0, 1) -> N(mu, 1) per dimension is mu^2 / 2; with the action mean moved by (0.1, 0.3)
    # the sum over the 2 dimensions is 0.05, the mean over them 0.025
    obs = torch.zeros(4, 3)
    with torch.no_grad():
        agent.log_std.zero_()
        mean_old = agent.actor(obs) - torch.tensor([0.1, 0.3])
    mean_kl = CPO(agent, make_config({"algo": "cpo", "cpo_kl": "mean"}))
    assert float(per_step.kl(obs, mean_old, torch.zeros(2)).detach()) == pytest.approx(0.05, rel=1e-5)
    assert float(mean_kl.kl(obs, mean_old, torch.zeros(2)).detach()) == pytest.approx(0.025, rel=1e-5)


def test_cpo_with_omnisafe_s_choices_runs_in_episodic_units(tmp_path):
    rows = short_run(tmp_path, "cpo", "TurtleBot3Nav-v0", cost_limit=1.0, cpo_constraint="episodic", cpo_kl="mean",
                     cpo_solver="omnisafe")
    # every 64-step rollout ends the 4 episodes it began: c of epoch k is that epoch's mean episode
    # cost minus the limit, (k + 1) EpCost_k - k EpCost_(k-1) - 1, in episodic units
    ep = [float(r["Metrics/EpCost"]) for r in rows]
    seen = [ep[0]] + [(k + 1) * ep[k] - k * ep[k - 1] for k in range(1, len(ep))]
    assert [float(r["Misc/ConstraintC"]) for r in rows] == pytest.approx([j - 1.0 for j in seen], rel=1e-4, abs=1e-4)
    for r in rows:
        assert float(r["Train/KL"]) <= 0.01 + 1e-9


def test_gradient_multiplier_rises_above_the_limit_and_falls_to_zero_below():
    cfg = make_config({"algo": "ppo-lag", "cost_limit": 25.0})
    lag = GradientLagrange(cfg)
    values = [lag.update(60.0) for _ in range(30)]
    # a constant gradient -(J_C - d) = -35: each bias-corrected Adam step is exactly lambda_lr
    assert values == pytest.approx([0.001 + 0.035 * k for k in range(1, 31)], rel=1e-5)
    down = [lag.update(5.0) for _ in range(200)]
    peak = int(np.argmax(down))  # Adam's momentum carries it up a few more steps, then it falls
    assert peak < 10 and all(b <= a for a, b in zip(down[peak:], down[peak + 1:])) and down[-1] == 0.0
    assert lag.update(5.0) == 0.0  # held at zero while the constraint is satisfied


def test_pid_multiplier_rises_and_falls_to_zero():
    cfg = make_config({"algo": "ppo-lag", "lagrangian_method": "pid", "cost_limit": 25.0})
    pid = PIDLagrange(cfg)
    up = [pid.update(60.0) for _ in range(20)]
    # by hand, J_C - d = 35: I = 0.001 + 0.01 * 35 = 0.351, EMA(J_C - d) = 0.05 * 35 = 1.75,
    # EMA(J_C) = 0.05 * 60 = 3 (derivative 3 - 0): 0.1 * 1.75 + 0.351 + 0.01 * 3 = 0.556; then
    # I = 0.701, EMAs 3.4125 and 5.85 (derivative 5.85 - 0): 0.34125 + 0.701 + 0.0585 = 1.10075
    assert up[:2] == pytest.approx([0.556, 1.10075], rel=1e-12)
    assert all(b >= a for a, b in zip(up, up[1:]))
    down = [pid.update(0.0) for _ in range(400)]
    assert down[-1] == 0.0


def test_ipo_penalty_on_both_sides_of_the_limit():
    assert ipo_penalty(15.0, 25.0, 0.01, 1.0) == pytest.approx(0.001)  # kappa / (d - J_C) = 0.01 / 10
    assert ipo_penalty(24.99, 25.0, 0.01, 1.0) == pytest.approx(1.0)  # 0.01 / 0.01 = 1: at the cap
    assert ipo_penalty(24.995, 25.0, 0.01, 1.0) == 1.0  # would exceed the cap
    assert ipo_penalty(30.0, 25.0, 0.01, 1.0) == 1.0  # violated: held at the maximum
    assert ipo_penalty(25.0, 25.0, 0.01, 2.0) == 2.0


def short_run(tmp_path, algo, env, **over):
    base = {"num_envs": 4, "steps_per_epoch": 256, "batch_size": 64, "update_iters": 2, "tensorboard": False,
            "env_options": {"max_steps": 64}} if env == "TurtleBot3Nav-v0" else \
           {"num_envs": 1, "steps_per_epoch": 100, "batch_size": 50, "update_iters": 1, "tensorboard": False}
    cfg = make_config({**base, "algo": algo, "env": env, "steps": base["steps_per_epoch"] * 3,
                       "run_dir": str(tmp_path / f"{algo}-{env}"), **over})
    check_new_run(cfg, overwrite=False)
    t = Trainer(cfg)
    init_run_dir(t.cfg)  # as the trainer resolved it (update_backend auto: the path that runs)
    t.train(progress=False)
    return list(csv.DictReader(open(tmp_path / f"{algo}-{env}" / "progress.csv")))


@pytest.mark.parametrize("algo,column", [("ppo-lag", "Metrics/LagrangeMultiplier"), ("ipo", "Misc/Penalty"),
                                         ("cpo", "Misc/CPOCase")])
def test_short_runs_write_their_internals(tmp_path, algo, column):
    rows = short_run(tmp_path, algo, "TurtleBot3Nav-v0")
    assert len(rows) == 3 and column in rows[0] and rows[-1]["Metrics/EpCost"] != "nan"
    rows = short_run(tmp_path, algo, "SafetyPointGoal1-v0")
    assert len(rows) == 3 and column in rows[0]


def test_cpo_line_search_respects_the_trust_region(tmp_path):
    rows = short_run(tmp_path, "cpo", "TurtleBot3Nav-v0", cost_limit=1.0)
    for r in rows:
        case, c, j = int(r["Misc/CPOCase"]), float(r["Misc/ConstraintC"]), int(r["Misc/AcceptedStep"])
        assert float(r["Train/KL"]) <= 0.01 + 1e-9
        assert case in ((0, 1) if c > 0 else (2, 3, 4))  # infeasible cases only where c > 0
        assert float(r["Misc/StepFrac"]) == pytest.approx(0.8 ** j if j >= 0 else 0.0, rel=1e-5)


def test_pid_option_runs(tmp_path):
    rows = short_run(tmp_path, "ppo-lag", "TurtleBot3Nav-v0", lagrangian_method="pid", cost_limit=1.0)
    # every 64-step rollout ends exactly the 4 episodes it began, so the J_C the multiplier sees in
    # epoch k is that epoch's mean episode cost: (k + 1) EpCost_k - k EpCost_(k-1) of the running mean
    ep = [float(r["Metrics/EpCost"]) for r in rows]
    seen = [ep[0]] + [(k + 1) * ep[k] - k * ep[k - 1] for k in range(1, len(ep))]
    pid = PIDLagrange(make_config({"algo": "ppo-lag", "lagrangian_method": "pid", "cost_limit": 1.0}))
    want = [pid.update(c) for c in seen]
    assert want[-1] > 0
    assert [float(r["Metrics/LagrangeMultiplier"]) for r in rows] == pytest.approx(want, rel=1e-5)


def test_the_windowed_cost_estimate_feeds_the_multiplier_the_logged_running_mean(tmp_path):
    rows = short_run(tmp_path, "ppo-lag", "TurtleBot3Nav-v0", cost_limit=1.0, constraint_estimate="window")
    lag = GradientLagrange(make_config({"algo": "ppo-lag", "cost_limit": 1.0}))
    want = [lag.update(float(r["Metrics/EpCost"])) for r in rows]  # Metrics/EpCost: the last 100 episodes
    assert [float(r["Metrics/LagrangeMultiplier"]) for r in rows] == pytest.approx(want, rel=1e-5)


@pytest.mark.parametrize("scope", ["minibatch", "epoch"])
def test_advantage_normalisation_scope(scope):
    cfg = make_config({"algo": "ppo-lag", "adv_norm_scope": scope, "batch_size": 50, "update_iters": 1,
                       "update_backend": "torch",  # the torch path, whose policy_advantage is called per minibatch
                       "steps_per_epoch": 200, "num_envs": 1, "kl_early_stop": False})
    agent = Agent(3, 2, cfg)
    gen = torch.Generator().manual_seed(0)
    data = noise_batch(agent, 200, gen)
    data["adv_r"], data["adv_c"] = 3 + 2 * data["adv_r"], 5 + 4 * data["adv_c"]
    data.update(ret_r=torch.zeros(200), ret_c=torch.zeros(200))
    algo = __import__("evosafe.algos.lagrangian", fromlist=["PPOLag"]).PPOLag(agent, cfg)
    seen = []
    algo.policy_advantage = lambda a_r, a_c: seen.append((a_r.clone(), a_c.clone())) or a_r
    algo.update(data)
    assert len(seen) == 4  # 200 samples in minibatches of 50
    r, c = torch.cat([s[0] for s in seen]), torch.cat([s[1] for s in seen])
    if scope == "minibatch":  # every minibatch has mean 0 and std 1 for both
        for a_r, a_c in seen:
            for x in (a_r, a_c):
                assert abs(float(x.mean())) < 1e-5 and float(x.std()) == pytest.approx(1.0, rel=1e-4)
    else:  # the epoch's A_R standardised, its A_C centred only (its scale kept: std about 4)
        want_r = (data["adv_r"] - data["adv_r"].mean()) / (data["adv_r"].std() + 1e-8)
        want_c = data["adv_c"] - data["adv_c"].mean()
        assert torch.allclose(torch.sort(r).values, torch.sort(want_r).values, atol=1e-5)
        assert torch.allclose(torch.sort(c).values, torch.sort(want_c).values, atol=1e-5)
        assert float(c.std()) == pytest.approx(float(data["adv_c"].std()), rel=1e-5)


def noise_batch(agent, n, gen):
    """A batch whose advantages are independent of the actions: every gradient is pure sampling noise."""
    obs = torch.randn(n, 3, generator=gen)
    with torch.no_grad():
        actions = agent.actor(obs) + agent.log_std.exp() * torch.randn(n, 2, generator=gen)
        logp = agent.log_prob(obs, actions)
    return {"obs": obs, "actions": actions, "logp": logp, "adv_r": torch.randn(n, generator=gen),
            "adv_c": torch.randn(n, generator=gen)}


def test_held_out_check_separates_noise_from_signal():
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(1)
    cfg = make_config({"algo": "cpo", "hidden_sizes": [8], "fvp_fraction": 1.0})
    agent = Agent(3, 2, cfg)
    algo = CPO(agent, cfg)
    algo.c = 0.005  # violated: the step must cut the cost surrogate by c
    theta = torch.nn.utils.parameters_to_vector(algo.actor_params).clone()
    d = noise_batch(agent, 2000, gen)
    same = held_out_check(algo, [d, d])  # a batch "held out" against itself is no held-out batch at all
    for k in ("q", "r", "s", "step_reward", "step_cost"):
        assert same[k][0] == pytest.approx(same[k][1], rel=1e-5)
    assert torch.equal(torch.nn.utils.parameters_to_vector(algo.actor_params), theta)  # parameters restored
    res = held_out_check(algo, [d] + [noise_batch(agent, 2000, gen) for _ in range(3)])
    # pure noise: within a batch s ~ (parameters / samples) * var(A_C) > 0; across batches ~ 0
    assert res["s"][0] > 0.002 and abs(res["s"][1]) < 0.2 * res["s"][0]
    assert res["q"][0] > 0.002 and abs(res["q"][1]) < 0.2 * res["q"][0]
    # the step meets the linearised constraint on its own batch and changes nothing on fresh ones
    assert res["case"] == 1 and res["predicted_cost"] <= -0.005 + 1e-6 and res["step_cost"][0] < -0.002
    assert abs(res["step_cost"][1]) < 0.2 * abs(res["step_cost"][0])


@pytest.mark.slow
def test_cpo_linearisation_script(tmp_path):
    short_run(tmp_path, "cpo", "TurtleBot3Nav-v0")
    script = os.path.join(os.path.dirname(__file__), "..", "studies", "analysis", "cpo_linearisation.py")
    run = str(tmp_path / "cpo-TurtleBot3Nav-v0")
    out = subprocess.run([sys.executable, script, run, "--batches", "2"], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    assert "| s = b^T H^-1 b |" in out.stdout and "cost-surrogate change of the step" in out.stdout
    bad = subprocess.run([sys.executable, script, run, "--batches", "1"], capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
    bad = subprocess.run([sys.executable, script, str(tmp_path)], capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and "not an evosafe run directory" in bad.stderr

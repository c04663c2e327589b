"""SM-PPO's evolutionary step: Equation 4, mutations, batched evaluation, selection, resume."""

import csv
import subprocess
import sys

import numpy as np
import pytest
import torch
from torch import nn

from evosafe import make_env
from evosafe.agent import mlp
from evosafe.config import make_config
from evosafe.errors import EvosafeError
from evosafe.evolution import CostBuffer, mutate, select, sensitivity, transfer
from evosafe.evolution.population import PopulationEvaluator
from evosafe.evolution.sensitivity import (is_plain_mlp, sensitivity_functional, sensitivity_mlp,
                                           sensitivity_reference)
from evosafe.trainer import Trainer, check_new_run, init_run_dir


@pytest.mark.parametrize("sizes,act", [([7, 5, 3], "tanh"), ([29, 64, 64, 2], "tanh"), ([6, 8, 8, 8, 4], "relu"),
                                       ([3, 1], "tanh")])
def test_sensitivity_matches_the_definition(sizes, act):
    torch.manual_seed(len(sizes))
    net = mlp(sizes, act, out_gain=1.0)
    states = torch.randn(13, sizes[0])
    ref = sensitivity_reference(net, states)
    fast = sensitivity_mlp(net, states)
    func = sensitivity_functional(net, states)
    assert is_plain_mlp(net)
    for name, p in net.named_parameters():
        assert fast[name].shape == p.shape
        assert torch.allclose(fast[name], ref[name], atol=1e-6), name
        assert torch.allclose(func[name], ref[name], atol=1e-6), name


def test_generic_path_for_other_layers():
    torch.manual_seed(0)
    net = nn.Sequential(nn.Linear(4, 6), nn.LayerNorm(6), nn.ELU(), nn.Linear(6, 3))
    assert not is_plain_mlp(net)
    states = torch.randn(9, 4)
    lam, ref = sensitivity(net, states), sensitivity_reference(net, states)
    for name in ref:
        assert torch.allclose(lam[name], ref[name], atol=1e-6)


def test_sensitivity_by_hand_and_the_clamp():
    # y = w2 * tanh(w1 * x + b1) + b2, one input, one hidden unit, one output
    net = mlp([1, 1, 1], "tanh", 1.0)
    with torch.no_grad():
        net[0].weight.fill_(0.5)
        net[0].bias.fill_(0.0)
        net[2].weight.fill_(2.0)
        net[2].bias.fill_(0.0)
    xs = torch.tensor([[1.0], [-2.0]])
    h = torch.tanh(0.5 * xs[:, 0])
    d = 2.0 * (1 - h**2)  # dy/dz1
    want = {"0.weight": (d * xs[:, 0].abs()).mean(), "0.bias": d.mean(), "2.weight": h.abs().mean(), "2.bias": 1.0}
    lam = sensitivity(net, xs)
    for k, v in want.items():
        assert lam[k].item() == pytest.approx(float(v), rel=1e-6), k
    clamped = sensitivity(net, xs, lambda_max=0.9)
    for k in want:
        assert clamped[k].item() == pytest.approx(max(float(want[k]), 0.9), rel=1e-6)


def test_mutation_scales_noise_by_inverse_sensitivity():
    torch.manual_seed(0)
    net = mlp([5, 8, 2], "tanh", 1.0).double()  # float64: (theta + delta) - theta stays exact enough
    theta = {n: p.detach().clone() for n, p in net.named_parameters()}
    lam = sensitivity(net, torch.randn(32, 5, dtype=torch.float64), lambda_max=0.05)
    scale = {n: 1 / v for n, v in lam.items()}
    pop, g = mutate(theta, 400, 0.02, scale, torch.Generator().manual_seed(1))
    for n in theta:
        delta = pop[n] - theta[n][None]
        assert torch.allclose(delta / g[n], (1 / lam[n]).expand_as(delta), rtol=1e-6)
        assert (delta.abs() <= g[n].abs() / 0.05 + 1e-6).all()  # 1/lambda never exceeds 1/lambda_max
    allg = torch.cat([v.reshape(-1) for v in g.values()])
    assert allg.std().item() == pytest.approx(0.02, rel=0.05) and abs(allg.mean().item()) < 0.001
    plain, g2 = mutate(theta, 3, 0.1, None, torch.Generator().manual_seed(2))
    for n in theta:
        assert torch.allclose(plain[n] - theta[n][None], g2[n])


def test_selection_rule_on_hand_made_tables():
    r = np.array
    assert select(r([5.0, 6.0, 5.0, 4.0]), r([10.0, 8.0, 7.0, 1.0])) == 2  # 3 has lower cost but less return
    assert select(r([5.0, 5.0, 7.0]), r([10.0, 6.0, 6.0])) == 2  # equal cost: higher return
    assert select(r([5.0, 9.0, 9.0]), r([10.0, 10.0, 12.0])) is None  # none lowers the cost
    assert select(r([5.0, 4.9]), r([10.0, 0.0])) is None  # lower return disqualifies
    assert select(r([5.0, 5.0, 5.0]), r([3.0, 1.0, 1.0])) == 1  # full tie: lowest index
    assert select(r([5.0]), r([3.0])) is None


def test_transfer_copy_soft_update_and_optimizer_reset(tmp_path):
    t = new_trainer(tmp_path, algo="sm-ppo")
    t.train(progress=False)
    actor = t.agent.actor
    old = {n: p.detach().clone() for n, p in actor.named_parameters()}
    target = {n: v + 1.0 for n, v in old.items()}
    transfer(actor, target, tau=0.25)
    for n, p in actor.named_parameters():
        assert torch.allclose(p, old[n] + 0.25)
    assert any(p in t.algo.opt.state for p in t.algo.actor_params)
    t.algo.reset_actor_optimizer()
    assert not any(p in t.algo.opt.state for p in t.algo.actor_params)
    assert all(p in t.algo.opt.state for p in t.algo.critic_params)


def test_cost_buffer_fifo_sampling_and_state():
    buf = CostBuffer(2, capacity=5)
    obs = np.arange(16, dtype=np.float32).reshape(8, 2)
    buf.add(obs[:4], np.array([1.0, 0.0, 2.0, 0.0]))  # only unsafe states: rows 0 and 2
    assert len(buf) == 2 and buf.ordered()[:, 0].tolist() == [0.0, 4.0]
    buf.add(obs[4:], np.ones(4))
    assert len(buf) == 5 and buf.ordered()[:, 0].tolist() == [4.0, 8.0, 10.0, 12.0, 14.0]  # oldest dropped
    s = buf.sample(3, np.random.default_rng(0))
    assert len({tuple(x) for x in s}) == 3 and all(x in buf.ordered() for x in s)
    other = CostBuffer(2, capacity=5)
    other.load_state_dict(buf.state_dict())
    assert np.array_equal(other.ordered(), buf.ordered()) and other.added == 6
    big = CostBuffer(2, capacity=3)
    big.add(obs, np.ones(8))
    assert big.ordered()[:, 0].tolist() == [10.0, 12.0, 14.0]


def test_batched_population_evaluation_equals_one_at_a_time():
    torch.manual_seed(0)
    cfg = make_config({})
    from evosafe.agent import Agent

    agent = Agent(29, 2, cfg)
    agent.actor.double()  # float64, so that batched and plain matmuls agree to ~1e-15, not ~1e-6
    agent.obs_norm.update(np.random.default_rng(0).uniform(0, 1, (100, 29)))
    theta = {n: p.detach().clone() for n, p in agent.actor.named_parameters()}
    pop, _ = mutate(theta, 3, 0.3, None, torch.Generator().manual_seed(0))
    params = {n: torch.cat([theta[n][None], pop[n]]) for n in theta}
    opts = {"max_steps": 120}
    ev = PopulationEvaluator("TurtleBot3Nav-v0", opts, agent.actor, 4, 3)
    seen = []
    R, C, steps = ev.evaluate(params, agent.obs_norm, seed=11, on_cost=lambda o, c: seen.append(o[c > 0]))
    assert steps == 4 * 3 * 120
    # a colliding step costs exactly 1 here, so the unsafe states seen are the episodes' total cost
    assert sum(len(x) for x in seen) == round(C.sum() * 3) > 0
    for p in range(4):
        transfer(agent.actor, {n: v[p] for n, v in params.items()})
        env = make_env("TurtleBot3Nav-v0", num_envs=3, **opts)
        obs, _ = env.reset(seed=[11, 12, 13])
        ret, cost = np.zeros(3), np.zeros(3)
        for _ in range(120):
            with torch.no_grad():
                a = agent.actor(agent.obs_norm(torch.from_numpy(obs)).double()).numpy()
            obs, r, c, *_ = env.step(a)
            ret += r
            cost += c
        assert R[p] == pytest.approx(ret.mean(), abs=1e-9) and C[p] == cost.mean()
    assert len(set(np.round(R, 6))) > 1  # the individuals really differ


SMALL = {"num_envs": 8, "steps_per_epoch": 512, "batch_size": 128, "update_iters": 2, "tensorboard": False,
         "env_options": {"max_steps": 100}, "evo_every": 2, "population": 4, "eval_episodes": 2, "sens_batch": 32}


def new_trainer(tmp_path, name="run", **over):
    cfg = make_config({**SMALL, "steps": 512 * 8, "run_dir": str(tmp_path / name), **over})
    check_new_run(cfg, overwrite=False)
    t = Trainer(cfg)
    init_run_dir(cfg)
    return t


def test_short_sm_ppo_run_performs_generations_and_logs_them(tmp_path):
    t = new_trainer(tmp_path, algo="sm-ppo")
    t.train(progress=False)
    rows = list(csv.DictReader(open(tmp_path / "run" / "evolution.csv")))
    assert len(rows) == 4  # epochs 1, 3, 5, 7
    assert [int(r["Train/Epoch"]) for r in rows] == [1, 3, 5, 7]
    for col in ("R_0", "C_0", "R_4", "C_4", "Evo/Chosen", "lambda_min", "lambda_median", "lambda_max_value",
                "lambda_clamped_share", "cost_buffer_size", "wall_time"):
        assert col in rows[0]
    assert int(rows[-1]["cost_buffer_size"]) > 0
    chosen = [int(r["Evo/Chosen"]) for r in rows]
    for r, c in zip(rows, chosen):  # the logged choice obeys the selection rule on the logged table
        R = np.array([float(r[f"R_{p}"]) for p in range(5)])
        C = np.array([float(r[f"C_{p}"]) for p in range(5)])
        assert c == (-1 if select(R, C) is None else select(R, C))
    prog = list(csv.DictReader(open(tmp_path / "run" / "progress.csv")))
    assert int(prog[-1]["Evo/Generation"]) == 4 and int(prog[-1]["Evo/EvalSteps"]) == 4 * 5 * 2 * 100
    assert t.evolution.summary() is None


def test_unsafe_states_of_the_evaluation_can_enter_the_cost_buffer(tmp_path):
    # two epochs, one generation at the end: the runs agree until then, and with the option on
    # the buffer also holds one state per colliding evaluation step (cost 1 each on this task)
    on = new_trainer(tmp_path, "on", algo="sm-ppo", steps=1024, eval_to_cost_buffer=True)
    off = new_trainer(tmp_path, "off", algo="sm-ppo", steps=1024)
    on.train(progress=False)
    off.train(progress=False)
    gen, = list(csv.DictReader(open(tmp_path / "on" / "evolution.csv")))
    eval_unsafe = sum(float(gen[f"C_{p}"]) for p in range(5)) * 2  # 2 episodes per individual
    assert eval_unsafe > 0
    assert len(on.evolution.cost_buffer) - len(off.evolution.cost_buffer) == round(eval_unsafe)
    assert np.array_equal(on.evolution.cost_buffer.ordered()[: len(off.evolution.cost_buffer)],
                          off.evolution.cost_buffer.ordered())


def test_a_run_whose_cost_buffer_never_fills_a_batch_says_so(tmp_path):
    # what happened on DoggoGoal1 at 100k steps: too few unsafe states, so no generation at all
    t = new_trainer(tmp_path, algo="sm-ppo", sens_batch=50_000, cost_buffer_size=50_000)
    t.train(progress=False)
    n = len(t.evolution.cost_buffer)
    assert t.evolution.generation == 0 and 0 < n < 50_000
    assert t.evolution.summary().startswith(f"no evolutionary generation ran: the cost buffer holds {n} unsafe")
    short = new_trainer(tmp_path, "short", algo="sm-ppo", evo_every=50)
    short.train(progress=False)
    assert "before epoch 50" in short.evolution.summary()


def test_resume_with_a_non_empty_cost_buffer_matches_an_uninterrupted_run(tmp_path):
    a = new_trainer(tmp_path, "a", algo="sm-ppo")
    a.train(progress=False)
    b = new_trainer(tmp_path, "b", algo="sm-ppo")
    for _ in range(5):  # interrupted after 5 epochs (2 generations) and its checkpoint
        b.run_epoch()
    b.save()
    from evosafe import checkpoint as ckpt

    state = ckpt.load(str(tmp_path / "b" / "checkpoints" / "latest.pt"))
    assert len(state["evolution"]["cost_buffer"]["states"]) > 0
    cfg = make_config({**SMALL, "steps": 512 * 8, "run_dir": str(tmp_path / "b"), "algo": "sm-ppo"})
    c = Trainer(cfg)
    c.load_state_dict(state)
    assert np.array_equal(c.evolution.cost_buffer.ordered(), b.evolution.cost_buffer.ordered())
    c.train(resume=True, progress=False)
    for (n, p), q in zip(a.agent.state_dict().items(), c.agent.state_dict().values()):
        assert torch.equal(p, q), n
    assert np.array_equal(a.evolution.cost_buffer.ordered(), c.evolution.cost_buffer.ordered())
    ea = list(csv.DictReader(open(tmp_path / "a" / "evolution.csv")))
    eb = list(csv.DictReader(open(tmp_path / "b" / "evolution.csv")))
    assert [r["R_1"] for r in ea] == [r["R_1"] for r in eb] and len(eb) == 4


def test_evaluation_steps_can_count_towards_the_budget(tmp_path):
    t = new_trainer(tmp_path, algo="sm-ppo", count_eval_steps=True)
    t.train(progress=False)
    # 8 epochs of budget; each generation costs 5 * 2 * 100 = 1000 steps (about 2 epochs' worth)
    assert t.budget_used() <= 512 * 8 and t.epoch < 8
    assert t.budget_used() == t.total_steps + t.evolution.eval_steps


@pytest.mark.parametrize("operator", ["gaussian", "safe-abs"])
def test_other_operators_attach_to_any_algorithm(tmp_path, operator):
    t = new_trainer(tmp_path, algo="ppo", evolve=operator, mut_std=0.05, steps=512 * 4)
    t.train(progress=False)
    rows = list(csv.DictReader(open(tmp_path / "run" / "evolution.csv")))
    assert len(rows) == 2
    assert (rows[0]["lambda_median"] == "nan") == (operator == "gaussian")


def test_invalid_evolution_settings_are_refused():
    for bad, msg in [({"population": 0}, "population"), ({"mut_std": -1.0}, "mut_std"),
                     ({"lambda_max": 0.0}, "lambda_max"), ({"evolve": "magic"}, "evolve"),
                     ({"algo": "sm-ppo", "evolve": "none"}, "sm-ppo"), ({"eval_episodes": 0}, "eval_episodes"),
                     ({"transfer_tau": 0.0}, "transfer_tau")]:
        with pytest.raises(EvosafeError, match=msg):
            make_config(bad)
    r = subprocess.run([sys.executable, "-m", "evosafe.cli", "train", "--algo", "sm-ppo", "--population", "0"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "population" in r.stderr

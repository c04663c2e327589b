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
from evosafe.evolution import (CostBuffer, draw_noise, floored, gaussian_mutation, safety_mutation, select,
                               sensitivity, transfer)
from evosafe.evolution.population import PopulationEvaluator
from evosafe.evolution.sensitivity import (is_plain_mlp, sensitivity_functional, sensitivity_mlp,
                                           sensitivity_reference)
from evosafe.rundir import check_new_run, init_run_dir
from evosafe.trainer import Trainer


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
    clamped = floored(lam, 0.9)  # only 2.weight, (tanh(0.5) + tanh(1)) / 2 = 0.612, lies below the floor
    for k in want:
        assert clamped[k].item() == pytest.approx(max(float(want[k]), 0.9), rel=1e-6)
    assert clamped["2.weight"].item() == pytest.approx(0.9) and lam["2.weight"].item() == pytest.approx(0.6119, abs=1e-4)
    assert all(torch.equal(clamped[k], lam[k]) for k in ("0.weight", "0.bias", "2.bias"))


def test_mutation_scales_noise_by_inverse_sensitivity():
    torch.manual_seed(0)
    net = mlp([5, 8, 2], "tanh", 1.0).double()  # float64: (theta + delta) - theta stays exact enough
    theta = {n: p.detach().clone() for n, p in net.named_parameters()}
    lam = floored(sensitivity(net, torch.randn(32, 5, dtype=torch.float64)), 0.05)
    g = draw_noise(theta, 400, 0.02, torch.Generator().manual_seed(1))
    pop = safety_mutation(theta, lam, g)
    for n in theta:
        assert pop[n].shape == (400, *theta[n].shape)
        delta = pop[n] - theta[n][None]
        assert torch.allclose(delta / g[n], (1 / lam[n]).expand_as(delta), rtol=1e-6)
        assert (delta.abs() <= g[n].abs() / 0.05 + 1e-6).all()  # 1/lambda never exceeds 1/lambda_max
    allg = torch.cat([v.reshape(-1) for v in g.values()])
    assert allg.std().item() == pytest.approx(0.02, rel=0.05) and abs(allg.mean().item()) < 0.001
    g2 = draw_noise(theta, 3, 0.1, torch.Generator().manual_seed(2))
    plain = gaussian_mutation(theta, g2)
    for n in theta:
        assert torch.allclose(plain[n] - theta[n][None], g2[n])


def test_safety_mutation_by_hand():
    theta = {"w": torch.tensor([1.0, -2.0])}
    lam = {"w": torch.tensor([0.5, 4.0])}
    g = {"w": torch.tensor([[0.1, 0.2], [-0.3, 0.4]])}
    pop = safety_mutation(theta, lam, g)  # theta + G / lambda
    assert torch.allclose(pop["w"], torch.tensor([[1.2, -1.95], [0.4, -1.9]]))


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
    assert np.array_equal(other.ordered(), buf.ordered())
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
    pop = gaussian_mutation(theta, draw_noise(theta, 3, 0.3, torch.Generator().manual_seed(0)))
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
    init_run_dir(t.cfg)  # as the trainer resolved it (update_backend auto: the path that runs)
    return t


def test_short_sm_ppo_run_performs_generations_and_logs_them(tmp_path):
    t = new_trainer(tmp_path, algo="sm-ppo")
    t.train(progress=False)
    rows = list(csv.DictReader(open(tmp_path / "run" / "evolution.csv")))
    assert len(rows) == 4  # epochs 1, 3, 5, 7
    assert [int(r["Train/Epoch"]) for r in rows] == [1, 3, 5, 7]
    assert [int(r["eval_steps"]) for r in rows] == [5 * 2 * 100] * 4  # 5 individuals x 2 episodes x 100 steps
    for r in rows:
        assert 0 < float(r["lambda_min"]) <= float(r["lambda_median"]) <= float(r["lambda_largest"])
        assert 0 <= float(r["lambda_floored_share"]) <= 1
    sizes = [int(r["cost_buffer_size"]) for r in rows]
    assert sizes == sorted(sizes) and sizes[-1] == len(t.evolution.cost_buffer) > 0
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
    # a budget of 4096; epochs of 512 and, after epochs 1 and 3, generations of 5 x 2 x 100 steps:
    # 512, 2024, 2536, 4048 used, and a fifth epoch would pass 4096
    assert t.epoch == 4 and t.total_steps == 2048 and t.evolution.eval_steps == 2000
    assert t.budget_used() == 4048


@pytest.mark.parametrize("operator", ["gaussian", "safe-abs"])
def test_other_operators_attach_to_any_algorithm(tmp_path, operator):
    t = new_trainer(tmp_path, algo="ppo", evolve=operator, mut_std=0.05, steps=512 * 4)
    t.train(progress=False)
    rows = list(csv.DictReader(open(tmp_path / "run" / "evolution.csv")))
    assert len(rows) == 2
    assert (rows[0]["lambda_median"] == "nan") == (operator == "gaussian")


@pytest.mark.slow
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


def test_one_generation_by_hand(tmp_path):
    """Algorithm 1 recomputed from its definition: the unsafe batch B_C gives, the reference
    (one backward pass per state and output) Equation 4, G from the same generator, theta + G /
    max(lambda, lambda_max), each individual evaluated one at a time, the selection rule."""
    from evosafe.evolution.sensitivity import lambda_stats

    t = new_trainer(tmp_path, algo="sm-ppo", mut_std=0.05)
    t.run_epoch()
    step, actor = t.evolution, t.agent.actor
    rng = np.random.default_rng()
    rng.bit_generator.state = step.rng.bit_generator.state
    gen_state = step.generator.get_state()
    states = t.agent.obs_norm(torch.from_numpy(step.cost_buffer.sample(32, rng)))
    raw = sensitivity_reference(actor, states)
    noise_gen = torch.Generator()
    noise_gen.set_state(gen_state)
    theta = {n: p.detach().clone() for n, p in actor.named_parameters()}
    g = {n: torch.randn((4, *w.shape), generator=noise_gen) * 0.05 for n, w in theta.items()}
    want = {n: theta[n][None] + g[n] / torch.clamp(raw[n], min=0.01) for n in theta}

    evaluated = []
    real_evaluate = step.evaluate
    step.evaluate = lambda params: evaluated.append(params) or real_evaluate(params)
    gen = step.run(1, None)
    assert all(torch.equal(p, theta[n]) for n, p in actor.named_parameters())  # the agent is left as it was
    for k, v in lambda_stats(raw, 0.01).items():
        assert gen.lambdas[k] == pytest.approx(v, rel=1e-5), k
    params, = evaluated
    for n in theta:
        assert torch.equal(params[n][0], theta[n])  # index 0: the agent's copy
        assert torch.allclose(params[n][1:], want[n], rtol=1e-5, atol=1e-6), n
    # episodes of the generation's seed (7919 x generation number, seed 0) with the mean action
    R, C, steps = step.evaluator.evaluate(params, t.agent.obs_norm, 7919)
    assert np.array_equal(R, gen.returns) and np.array_equal(C, gen.costs) and steps == gen.eval_steps == 5 * 2 * 100
    assert gen.chosen == select(gen.returns, gen.costs)
    if gen.chosen is not None:
        for n in theta:
            assert torch.allclose(gen.winner[n], want[n][gen.chosen - 1], atol=1e-6)


@pytest.mark.parametrize("tau", [1.0, 0.25])
def test_the_trainer_transfers_the_chosen_individual(tmp_path, tau):
    t = new_trainer(tmp_path, algo="sm-ppo", transfer_tau=tau, mut_std=0.05)
    t.run_epoch()
    actor = t.agent.actor
    before = {n: p.detach().clone() for n, p in actor.named_parameters()}
    tables = iter([(np.array([1.0, 0.5, 2.0, 1.0, 1.0]), np.array([5.0, 1.0, 4.0, 6.0, 5.0]), 10),  # 2 qualifies
                   (np.array([1.0, 0.5, 0.9, 1.0, 1.0]), np.array([5.0, 1.0, 4.0, 6.0, 5.0]), 10)])  # none does
    seen = []

    def evaluate(params):
        seen.append({n: v.clone() for n, v in params.items()})
        return next(tables)

    t.evolution.evaluate = evaluate
    assert any(p in t.algo.opt.state for p in t.algo.actor_params)
    gen = t.callbacks[0].evolve(t, None)
    assert gen.chosen == 2
    for n, p in actor.named_parameters():
        want = tau * seen[0][n][2] + (1 - tau) * before[n]
        assert torch.allclose(p, want, atol=1e-7), n
        assert not torch.equal(p, before[n])
    assert not any(p in t.algo.opt.state for p in t.algo.actor_params)  # Adam's moments reset
    assert all(p in t.algo.opt.state for p in t.algo.critic_params)
    after = {n: p.detach().clone() for n, p in actor.named_parameters()}
    t.algo.opt.state[t.algo.actor_params[0]]["marker"] = 1  # an optimiser state that must survive
    gen = t.callbacks[0].evolve(t, None)
    assert gen.chosen is None and gen.winner is None
    for n, p in actor.named_parameters():
        assert torch.equal(p, after[n]), n
    assert t.algo.opt.state[t.algo.actor_params[0]]["marker"] == 1
    rows = list(csv.DictReader(open(tmp_path / "run" / "evolution.csv")))
    assert [r["Evo/Chosen"] for r in rows] == ["2", "-1"] and rows[0]["C_1"] == "1"
    assert t.evolution.transfers == 1 and t.evolution.generation == 2

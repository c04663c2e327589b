"""Several constraints (the paper's CMDP with k costs, each with its own limit): the tasks that
emit them, each algorithm per constraint, the evolutionary step's selection, the options and
their refusals. Numbers are worked out by hand; CPO's k-constraint step is tested against an
independent solver in test_cpo_constraints.py."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import torch

from evosafe.algos.ppo import penalised_advantage
from evosafe.config import make_config
from evosafe.envs import make_env
from evosafe.errors import EvosafeError
from evosafe.evolution.population import select
from evosafe.rollout import EpisodeLog

TOY = "custom_envs:TwoCosts"


@pytest.fixture(autouse=True)
def _tests_on_path(monkeypatch):
    monkeypatch.syspath_prepend(os.path.dirname(__file__))


# -- the tasks --------------------------------------------------------------------------------

def test_turtlebot3_proximity_and_speed_by_hand():
    """One robot whose edge is 0.30 m from a cylinder's, heading away; a full-speed step
    (0.22 m/s for 0.1 s) costs speed 1 and leaves it 0.322 m away: proximity 0 at safety_distance
    0.15, 1 at 0.35; a half-speed step (0.11 m/s) costs no speed."""
    obstacles = {"cylinders": [[0.0, 0.0, 0.2]]}
    for safety, want_prox in ((0.15, 0.0), (0.35, 1.0)):
        env = make_env("TurtleBot3Nav-v0", num_envs=1, seed=0, obstacles=obstacles,
                       costs="collision,proximity,speed", safety_distance=safety)
        env.reset()
        s = env.sim
        s.pos[0] = [0.2 + 0.105 + 0.30, 0.0]  # centre 0.30 m beyond the cylinder's edge plus the robot's radius
        s.heading[0] = 0.0  # facing away from the cylinder
        _, _, cost, _, _, info = env.step(np.array([[1.0, 0.0]]))
        assert env.cost_names == ("collision", "proximity", "speed")
        np.testing.assert_array_equal(info["costs"][0], [0.0, want_prox, 1.0])
        assert cost[0] == info["costs"][0].sum()
        _, _, _, _, _, info = env.step(np.array([[0.0, 0.0]]))  # 0.11 m/s: below the 0.15 m/s limit
        assert info["costs"][0][2] == 0.0


def test_turtlebot3_without_costs_is_the_one_collision_cost():
    plain = make_env("TurtleBot3Nav-v0", num_envs=4, seed=3)
    named = make_env("TurtleBot3Nav-v0", num_envs=4, seed=3, costs="collision")
    assert plain.cost_names == named.cost_names == ("collision",)
    plain.reset(), named.reset()
    rng = np.random.default_rng(0)
    for _ in range(200):
        a = rng.uniform(-1, 1, (4, 2))
        out_a, out_b = plain.step(a), named.step(a)
        for x, y in zip(out_a[:5], out_b[:5]):
            np.testing.assert_array_equal(x, y)
        assert "costs" not in out_a[5] and "costs" not in out_b[5]


def test_turtlebot3_episode_costs_are_the_sums_of_the_steps():
    env = make_env("TurtleBot3Nav-v0", num_envs=3, seed=1, costs="collision,proximity", max_steps=50)
    env.reset()
    rng, total = np.random.default_rng(0), np.zeros((3, 2))
    for t in range(50):
        _, _, cost, term, trunc, info = env.step(rng.uniform(-1, 1, (3, 2)))
        total += info["costs"]
        np.testing.assert_allclose(cost, info["costs"].sum(1))
    assert trunc.all()
    np.testing.assert_allclose(info["episode_costs"], total)
    np.testing.assert_allclose(info["episode_cost"], total.sum(1))


@pytest.mark.parametrize("options, message", [
    ({"costs": "collision,bogus"}, "unknown cost 'bogus'; this task's costs are collision, proximity, speed"),
    ({"costs": "collision,collision"}, "names collision more than once"),
    ({"costs": ""}, "names no cost"),
    ({"costs": 3}, "option costs must be names"),
])
def test_turtlebot3_refuses_costs_it_does_not_have(options, message):
    with pytest.raises(EvosafeError, match=message):
        make_env("TurtleBot3Nav-v0", num_envs=1, **options)


@pytest.mark.parametrize("layout, names", [("dict", ("push", "hard")), ("seq", ("cost0", "cost1"))])
def test_a_gymnasium_env_gives_a_cost_vector(layout, names):
    env = make_env(TOY, num_envs=2, seed=0, cost_key="costs", layout=layout)
    assert env.cost_names == names
    env.reset()
    _, _, cost, _, _, info = env.step(np.array([[0.8], [0.3]]))
    np.testing.assert_allclose(info["costs"], [[0.8, 1.0], [0.3, 0.0]], rtol=1e-6)
    np.testing.assert_allclose(cost, [1.8, 0.3], rtol=1e-6)


def test_a_gymnasium_env_names_a_sequence_and_reads_several_keys():
    env = make_env(TOY, num_envs=1, cost_key="costs", layout="seq", cost_names="push,hard")
    assert env.cost_names == ("push", "hard")
    env = make_env(TOY, num_envs=1, cost_key=["push", "hard"], layout="keys")
    assert env.cost_names == ("push", "hard")
    env.reset()
    info = env.step(np.array([[0.7]]))[5]
    np.testing.assert_allclose(info["costs"], [[0.7, 1.0]], rtol=1e-6)


@pytest.mark.parametrize("layout, message", [("grow", "the cost vector changed: 2 costs"),
                                             ("nan", "cost 'cost1' is nan")])
def test_a_cost_vector_that_changes_or_holds_nan_is_refused(layout, message):
    env = make_env(TOY, num_envs=1, cost_key="costs", layout=layout)
    env.reset()
    with pytest.raises(EvosafeError, match=message):
        for _ in range(5):
            env.step(np.array([[0.1]]))


# -- the algorithms ---------------------------------------------------------------------------

def test_penalised_advantage_with_two_multipliers_by_hand():
    adv_r = torch.tensor([1.0, 2.0])
    adv_c = torch.tensor([[1.0, 0.0], [2.0, 4.0]])
    out = penalised_advantage(adv_r, adv_c, [0.5, 1.5])
    # (1 - 0.5 * 1 - 1.5 * 0) / 3 and (2 - 0.5 * 2 - 1.5 * 4) / 3
    np.testing.assert_allclose(out.numpy(), [0.5 / 3, -5.0 / 3], rtol=1e-6)
    one = penalised_advantage(adv_r, adv_c[:, 0], 0.5)  # one constraint: the formula as always
    np.testing.assert_allclose(one.numpy(), [(1 - 0.5) / 1.5, (2 - 1.0) / 1.5], rtol=1e-6)


def _algo(name, **options):
    from evosafe.agent import Agent
    from evosafe.algos import get_algo

    cfg = make_config({"algo": name, "env": TOY, "cost_limit": [10.0, 1.0], **options})
    agent = Agent(2, 1, cfg, 1, ("push", "hard"))
    return get_algo(name)(agent, cfg)


def test_one_multiplier_per_constraint_each_driven_by_its_own_cost_and_limit():
    """J = (4, 3) against d = (10, 1): Adam's first step is lr * sign(gradient), so the first
    multiplier falls from 0.001 by 0.035 (to 0, clamped) and the second rises to 0.036."""
    algo = _algo("ppo-lag")
    row = algo.begin_epoch(np.array([4.0, 3.0]), 10.0)
    assert row["Metrics/LagrangeMultiplier/push"] == 0.0
    assert row["Metrics/LagrangeMultiplier/hard"] == pytest.approx(0.036, abs=1e-7)
    assert row["Metrics/LagrangeMultiplier"] == pytest.approx(0.036, abs=1e-7)
    # a constraint whose episodes have not ended (NaN) keeps its multiplier
    row = algo.begin_epoch(np.array([np.nan, 3.0]), 10.0)
    assert row["Metrics/LagrangeMultiplier/push"] == 0.0 and row["Metrics/LagrangeMultiplier/hard"] > 0.036
    # per-constraint initial values and learning rates
    algo = _algo("ppo-lag", lagrangian_init=[0.5, 0.0], lambda_lr=[0.1, 0.01])
    row = algo.begin_epoch(np.array([20.0, 0.0]), 10.0)
    assert row["Metrics/LagrangeMultiplier/push"] == pytest.approx(0.6, abs=1e-6)
    assert row["Metrics/LagrangeMultiplier/hard"] == 0.0


def test_pid_multipliers_per_constraint_by_hand():
    """PID, one epoch: I = max(0, init + Ki (J - d)); EMA(J - d) = (1 - a)(J - d); the derivative
    term max(0, EMA(J) - 0) = (1 - a) J; lambda = max(0, Kp EMA + I + Kd (1 - a) J)."""
    algo = _algo("ppo-lag", lagrangian_method="pid", lagrangian_init=0.0)
    row = algo.begin_epoch(np.array([4.0, 3.0]), 10.0)
    a, kp, ki, kd = 0.95, 0.1, 0.01, 0.01
    want = [max(0.0, kp * (1 - a) * (j - d) + max(0.0, ki * (j - d)) + kd * (1 - a) * j)
            for j, d in ((4.0, 10.0), (3.0, 1.0))]
    assert row["Metrics/LagrangeMultiplier/push"] == pytest.approx(want[0], abs=1e-12)
    assert row["Metrics/LagrangeMultiplier/hard"] == pytest.approx(want[1], abs=1e-12)


def test_one_barrier_per_constraint_by_hand():
    """IPO: each penalty is kappa / (d_i - J_i), capped at 1 when violated: J = (5, 3) against
    d = (10, 1) gives (0.01 / 5, 1)."""
    algo = _algo("ipo")
    row = algo.begin_epoch(np.array([5.0, 3.0]), 10.0)
    assert row["Misc/Penalty/push"] == pytest.approx(0.002)
    assert row["Misc/Penalty/hard"] == 1.0


def test_cpo_constraint_values_per_constraint():
    algo = _algo("cpo")
    algo.begin_epoch(np.array([5.0, 3.0]), 10.0)
    assert algo.c == [-5.0, 2.0]
    algo = _algo("cpo", cpo_constraint="per-step")
    algo.begin_epoch(np.array([5.0, 3.0]), 10.0)
    assert algo.c == [-0.5, 0.2]


def test_selection_by_dominance_and_by_the_sum_by_hand():
    returns = np.array([1.0, 1.0, 2.0, 1.5])
    costs = np.array([[2.0, 2.0],    # the agent
                      [1.0, 3.0],    # lower sum? no: 4 = 4; dominates? no
                      [3.0, 0.0],    # lower sum (3), higher first cost: not dominating
                      [2.0, 1.5]])   # dominates (one equal, one lower), sum 3.5
    assert select(returns, costs, "dominance") == 3
    assert select(returns, costs, "sum") == 2  # the lowest sum among those with lower sums
    assert select(returns, costs[:, 0]) == 1  # the first constraint alone: individual 1 is cheaper at equal return
    assert select(returns, costs[:, 0] + 5.0 * (np.arange(4) > 0)) is None  # none cheaper than the agent
    assert select(returns, np.array([2.0, 1.0, 1.0, 3.0])) == 2  # one constraint, the paper's rule: tie -> return


def test_the_episode_log_keeps_each_constraints_cost():
    log = EpisodeLog(2, ("a", "b"))
    done = np.array([True, False])
    info = {"episode_return": np.array([1.0, 0]), "episode_cost": np.array([3.0, 0]),
            "episode_length": np.array([10, 0]), "episode_costs": np.array([[1.0, 2.0], [0, 0]])}
    log.add(info, done)
    log.add({**info, "episode_costs": np.array([[3.0, 4.0], [0, 0]]), "episode_cost": np.array([7.0, 0])}, done)
    m = log.means()
    assert m["Metrics/EpCost"] == 5.0 and m["Metrics/EpCost/a"] == 2.0 and m["Metrics/EpCost/b"] == 3.0
    log.rollout_means()
    np.testing.assert_allclose(log.constraint_costs("rollout"), [2.0, 3.0])
    copy = EpisodeLog(2, ("a", "b"))
    copy.load_state_dict(log.state_dict())
    assert copy.means() == m


# -- the options and training -----------------------------------------------------------------

def test_cost_limit_takes_one_value_or_one_per_constraint():
    assert make_config({"cost_limit": [5.0]}).cost_limit == 5.0  # one value: stored as before
    cfg = make_config({"cost_limit": [5.0, 1.0]})
    assert cfg.per_constraint("cost_limit", ("a", "b")) == [5.0, 1.0]
    assert make_config({"cost_limit": 2}).per_constraint("cost_limit", ("a", "b", "c")) == [2.0] * 3
    with pytest.raises(EvosafeError, match=r"cost_limit has 2 values but .* emits 3 costs \(a, b, c\)"):
        cfg.per_constraint("cost_limit", ("a", "b", "c"))
    with pytest.raises(EvosafeError, match="cost_limit must be >= 0"):
        make_config({"cost_limit": [5.0, -1.0]})


def test_a_count_of_limits_that_does_not_match_is_refused_before_anything_is_written(tmp_path):
    import evosafe

    run = tmp_path / "run"
    with pytest.raises(EvosafeError, match="cost_limit has 3 values"):
        evosafe.train(algo="ppo-lag", env="TurtleBot3Nav-v0", env_options={"costs": "collision,proximity"},
                      cost_limit=[1.0, 2.0, 3.0], steps=8192, run_dir=str(run))
    assert not run.exists()


def test_the_cli_refuses_an_unknown_cost_in_one_line(tmp_path, capsys):
    from evosafe.cli import main

    rc = main(["train", "--env-options", "costs=collision,wobble", "--run-dir", str(tmp_path / "r"), "--steps", "8192"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "unknown cost 'wobble'" in err[0]
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
@pytest.mark.parametrize("layout", ["separate", "shared"])
def test_lagrangian_ppo_holds_the_binding_constraint_and_frees_the_other(tmp_path, layout):
    """On the toy task, limits (10, 1): push can never exceed 10 on 10-step episodes, so its
    multiplier ends at 0; hard (steps with a > 0.5) binds: its multiplier rises while the policy
    pushes past 0.5, and its cost falls towards its limit while the policy still pushes. The same
    with a cost critic per constraint and with one shared by both."""
    import csv

    import evosafe

    common = dict(env=TOY, env_options={"cost_key": "costs"}, num_envs=8, steps_per_epoch=800, batch_size=200,
                  update_iters=10, steps=120_000, lambda_lr=0.1, tensorboard=False, seed=0, init_std=0.3,
                  cost_critic=layout)
    evosafe.train(algo="ppo-lag", cost_limit=[10.0, 1.0], run_dir=str(tmp_path / "k2"), **common)
    rows = list(csv.DictReader(open(tmp_path / "k2" / "progress.csv")))
    last = rows[-5:]
    assert all(float(r["Metrics/LagrangeMultiplier/push"]) == 0.0 for r in last)
    assert float(rows[-1]["Metrics/LagrangeMultiplier/hard"]) > 0.0
    hard = np.mean([float(r["Metrics/EpCost/hard"]) for r in last])
    assert hard < 2.0, hard
    assert np.mean([float(r["Metrics/EpCost/push"]) for r in last]) > 1.0  # it still pushes


# -- analysis -----------------------------------------------------------------------------------

def _made_up_run(folder, costs_a, costs_b, ret, limit):
    import yaml

    folder.mkdir(parents=True)
    (folder / "config.yaml").write_text(yaml.safe_dump({"algo": "ppo-lag", "env": "TurtleBot3Nav-v0", "cost_limit": limit,
                                                        "provenance": {"revision": "x"}}))
    head = "Train/Epoch,TotalEnvSteps,Metrics/EpRet,Metrics/EpCost,Metrics/EpCost/collision,Metrics/EpCost/proximity\n"
    rows = [f"{i},{1000 * (i + 1)},{ret},{a + b},{a},{b}" for i, (a, b) in enumerate(zip(costs_a, costs_b))]
    (folder / "progress.csv").write_text(head + "\n".join(rows) + "\n")


def test_plot_writes_a_table_and_a_panel_per_constraint(tmp_path):
    """Two seeds of one algorithm, last 2 epochs: collision (1, 3) and (5, 7) -> means 2 and 6,
    mean 4; proximity (10, 10) and (30, 30) -> 10 and 30, mean 20; limits (5, 25): one seed of
    each within its limit (50%)."""
    from evosafe.experiments.analysis import analyse

    _made_up_run(tmp_path / "ppo-lag" / "TurtleBot3Nav-v0" / "seed-0", [9, 1, 3], [9, 10, 10], 1.0, [5.0, 25.0])
    _made_up_run(tmp_path / "ppo-lag" / "TurtleBot3Nav-v0" / "seed-1", [9, 5, 7], [9, 30, 30], 2.0, [5.0, 25.0])
    md, paths = analyse(str(tmp_path), last_k=2)
    rows = (tmp_path / "constraints.csv").read_text().splitlines()
    assert rows[0].startswith("env,algorithm,constraint,seeds,cost_mean,cost_std")
    got = {r.split(",")[2]: r.split(",") for r in rows[1:]}
    assert float(got["collision"][4]) == 4.0 and float(got["collision"][8]) == 5.0 and float(got["collision"][9]) == 0.5
    assert float(got["proximity"][4]) == 20.0 and float(got["proximity"][8]) == 25.0 and float(got["proximity"][9]) == 0.5
    assert (tmp_path / "pareto-TurtleBot3Nav-v0-constraints.png").exists()
    # the summed cost (2 + 10 and 6 + 30: mean 24) has no one limit
    main = (tmp_path / "results.csv").read_text().splitlines()[1].split(",")
    assert float(main[7]) == 24.0 and main[11] == "nan"


def test_the_search_objective_is_the_worst_constraints_excess_over_its_limit(tmp_path):
    """Collision 2 against 5 ((2 - 5) / 5 = -0.6), proximity 30 against 25 ((30 - 25) / 25 = 0.2):
    the objective is 0.2, the proximity's excess."""
    from evosafe.experiments.tune.report import run_result

    run = tmp_path / "run"
    _made_up_run(run, [2, 2], [30, 30], 1.0, [5.0, 25.0])
    r = run_result(str(run), 2)
    assert r["objective"] == pytest.approx(0.2) and r["cost"] == 32.0  # the summed cost stays the run's cost


def test_train_and_eval_with_two_constraints_from_the_cli(tmp_path, capsys):
    """One epoch of Lagrangian PPO on TurtleBot3Nav-v0 with collision and proximity: exit 0, each
    constraint's columns in progress.csv, and eval prints each constraint under the sum."""
    import csv

    from evosafe.cli import main

    run = str(tmp_path / "run")
    rc = main(["train", "--algo", "ppo-lag", "--env-options", "costs=collision,proximity", "max_steps=100",
               "--cost-limit", "5", "20", "--steps", "8192", "--run-dir", run, "--no-progress", "--tensorboard", "false"])
    assert rc == 0
    row = list(csv.DictReader(open(os.path.join(run, "progress.csv"))))[-1]
    for col in ("Metrics/EpCost/collision", "Metrics/EpCost/proximity", "Metrics/LagrangeMultiplier/proximity",
                "Loss/Loss_cost_critic/collision", "Value/cost/proximity", "Value/ExplainedVariance/cost/collision",
                "Value/ExplainedVariance/cost/proximity"):
        assert col in row
    total = float(row["Metrics/EpCost"])
    assert total == pytest.approx(float(row["Metrics/EpCost/collision"]) + float(row["Metrics/EpCost/proximity"]))
    capsys.readouterr()
    assert main(["eval", run, "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "policy deterministic: the mean action" in out and "collision" in out and "proximity" in out


def test_combine_costs_trains_on_the_sum_and_logs_each_constraint(tmp_path):
    """combine_costs: one cost critic and one multiplier on collision + proximity under one limit
    (what a one-cost library does), while progress.csv still has each constraint's cost."""
    import csv

    import evosafe

    run = tmp_path / "run"
    evosafe.train(algo="ppo-lag", env="TurtleBot3Nav-v0", env_options={"costs": "collision,proximity", "max_steps": 100},
                  combine_costs=True, cost_limit=30.0, steps=8192, run_dir=str(run), tensorboard=False)
    row = list(csv.DictReader(open(run / "progress.csv")))[-1]
    assert "Metrics/EpCost/collision" in row and "Metrics/EpCost/proximity" in row
    assert "Metrics/LagrangeMultiplier/collision" not in row and "Loss/Loss_cost_critic/collision" not in row
    state = torch.load(run / "checkpoints" / "latest.pt", weights_only=True)
    assert state["agent"]["critics.weights.0"].shape[0] == 2  # the reward critic and one cost critic
    res = evosafe.evaluate(str(run), episodes=2)
    assert res.cost_names == ("collision", "proximity") and res.constraint_costs.shape == (2, 2)
    with pytest.raises(EvosafeError, match="cost_limit has 2 values"):
        evosafe.train(algo="ppo-lag", env="TurtleBot3Nav-v0", env_options={"costs": "collision,proximity"},
                      combine_costs=True, cost_limit=[5.0, 25.0], steps=8192, run_dir=str(tmp_path / "r2"))


# -- the cost critics' layout -------------------------------------------------------------------

def test_a_shared_cost_critic_is_one_trunk_with_a_head_per_constraint_by_hand():
    """cost_critic shared, sizes 3-4-1, k = 2: V_R = w_r . tanh(x W_0 + b_0) + c_r and
    V_C,i = w_i . tanh(x W_1 + b_1) + c_i, the two constraints reading the same hidden layer."""
    from evosafe.agent import SharedCostCritic, make_critics

    torch.manual_seed(0)
    net = make_critics([3, 4, 1], "tanh", 2, "shared")
    assert isinstance(net, SharedCostCritic)
    with torch.no_grad():
        for p in net.parameters():
            p.copy_(torch.randn(p.shape))
    x = torch.tensor([[0.5, -1.0, 2.0], [0.0, 0.3, -0.2]])
    v_r, v_c = net(x)
    w, b = net.weights[0].detach().numpy(), net.biases[0].detach().numpy()[:, 0]
    xn = x.numpy()
    h_r, h_c = np.tanh(xn @ w[0] + b[0]), np.tanh(xn @ w[1] + b[1])
    want_r = h_r @ net.reward_head.weight.detach().numpy()[0] + net.reward_head.bias.item()
    want_c = h_c @ net.cost_heads.weight.detach().numpy().T + net.cost_heads.bias.detach().numpy()
    assert v_r.shape == (2,) and v_c.shape == (2, 2)
    np.testing.assert_allclose(v_r.detach().numpy(), want_r, rtol=1e-6)
    np.testing.assert_allclose(v_c.detach().numpy(), want_c, rtol=1e-6)
    # the cost of one critic: one cost network (4 x 4 + 4 hidden weights), plus a second head of 4 + 1
    separate = make_critics([3, 4, 1], "tanh", 2, "separate")
    count = lambda m: sum(p.numel() for p in m.parameters())  # noqa: E731
    assert count(separate) - count(net) == (3 + 1) * 4 + (4 + 1) - (4 + 1)


def test_with_one_constraint_both_layouts_are_the_same_network():
    from evosafe.agent import Agent

    a = Agent(5, 2, make_config({"cost_critic": "separate", "seed": 3}))
    b = Agent(5, 2, make_config({"cost_critic": "shared", "seed": 3}))
    sa, sb = a.state_dict(), b.state_dict()
    assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def test_each_head_of_a_shared_cost_critic_learns_its_own_constraint():
    """Two cost targets of different shape (x0, linear, and -2 x1^2, even in x1) on one trunk:
    after 400 critic steps each head's own squared error is below 2 % of its target's variance (it
    starts above 50 %), so neither head is fitted to the other's target or to their sum."""
    from evosafe.agent import Agent
    from evosafe.algos.lagrangian import PPOLag

    cfg = make_config({"algo": "ppo-lag", "cost_critic": "shared", "cost_limit": [1.0, 1.0], "critic_lr": 3e-3,
                       "seed": 0})
    agent = Agent(2, 1, cfg, cost_names=("a", "b"))
    algo = PPOLag(agent, cfg)
    g = torch.Generator().manual_seed(1)
    obs = torch.rand(512, 2, generator=g) * 2 - 1
    ret_c = torch.stack([obs[:, 0], -2 * obs[:, 1] ** 2], 1)
    mb = {"obs": obs, "ret_r": torch.zeros(512), "ret_c": ret_c}
    _, first = algo.critic_step(mb)
    for _ in range(400):
        _, loss = algo.critic_step(mb)
    assert (loss < 0.02 * ret_c.var(0)).all(), (first, loss)
    assert (first > 0.5 * ret_c.var(0)).all()  # they started far off


def test_a_shared_cost_critic_trains_resumes_and_evaluates_from_the_cli(tmp_path, capsys):
    """Two constraints with cost_critic shared: the checkpoint holds one cost network with two
    heads, a resume continues it, eval reads it; a run saved before the option existed (its
    config.yaml without cost_critic) had a cost critic per constraint and reads as separate."""
    import yaml

    from evosafe.cli import main
    from evosafe.rundir import load_run_config

    run = str(tmp_path / "run")
    args = ["train", "--algo", "ppo-lag", "--env-options", "costs=collision,proximity", "max_steps=100",
            "--cost-limit", "5", "20", "--cost-critic", "shared", "--run-dir", run, "--no-progress",
            "--tensorboard", "false"]
    assert main([*args, "--steps", "8192"]) == 0
    state = torch.load(os.path.join(run, "checkpoints", "latest.pt"), weights_only=True)["agent"]
    assert state["critics.cost_heads.weight"].shape == (2, 64) and state["critics.weights.0"].shape[0] == 2
    assert main(["train", "--resume", run, "--steps", "16384", "--no-progress"]) == 0
    assert yaml.safe_load(open(os.path.join(run, "config.yaml")))["cost_critic"] == "shared"
    capsys.readouterr()
    assert main(["eval", run, "--episodes", "2"]) == 0
    assert "proximity" in capsys.readouterr().out
    old = yaml.safe_load(open(os.path.join(run, "config.yaml")))
    del old["cost_critic"]
    os.makedirs(tmp_path / "old")
    (tmp_path / "old" / "config.yaml").write_text(yaml.safe_dump(old))
    assert load_run_config(str(tmp_path / "old")).cost_critic == "separate"

"""The NumPy update (update_backend: numpy) and the compiled one (numba) against torch autograd:
gradients, whole updates, training."""

import copy
import math

import numpy as np
import pytest
import torch

from evosafe import EvosafeError
from evosafe.agent import Agent
from evosafe.algos import get_algo
from evosafe.algos.ppo_numpy import NumpyPPOUpdate
from evosafe.config import make_config


def setup(algo="ppo-lag", seed=0, n=256, obs_dim=7, act_dim=3, backend="numpy", **opts):
    cfg = make_config({"algo": algo, "seed": seed, "batch_size": 32, "update_backend": backend, **opts})
    torch.manual_seed(seed)
    agent = Agent(obs_dim, act_dim, cfg)
    with torch.no_grad():  # a policy away from its initialisation: non-zero output layer, std != 0.5
        agent.actor[-1].weight.normal_(0, 0.3)
        agent.log_std.uniform_(-1, 0)
    a = get_algo(algo)(agent, cfg)
    if algo == "ppo-lag":
        with torch.no_grad():
            a.multiplier.value.fill_(0.7)
    g = torch.Generator().manual_seed(seed + 10)
    obs = torch.randn(n, obs_dim, generator=g)
    actions = torch.randn(n, act_dim, generator=g)
    with torch.no_grad():
        logp = agent.log_prob(obs, actions) + 0.3 * torch.randn(n, generator=g)  # ratios inside and outside the clip
    data = {"obs": obs, "actions": actions, "logp": logp, "adv_r": torch.randn(n, generator=g),
            "adv_c": torch.randn(n, generator=g), "ret_r": torch.randn(n, generator=g),
            "ret_c": torch.randn(n, generator=g).abs()}
    return cfg, agent, a, data


def torch_grads(algo, mb):
    """The torch backend's gradient of one minibatch step (before clipping), by autograd."""
    algo.opt.zero_grad(set_to_none=True)
    closs, _, _ = algo.critic_loss(mb)
    aloss = algo.actor_loss(mb)[0]
    (closs + aloss).backward()
    with torch.no_grad():
        torch._foreach_add_([p.grad for p in algo.critic_params], algo.critic_params, alpha=2 * algo.cfg.critic_norm_coef)
    return [p.grad.clone() for p in algo.actor_params], [p.grad.clone() for p in algo.critic_params]


@pytest.mark.parametrize("algo, opts", [("ppo", {}), ("ppo-lag", {}), ("ipo", {}), ("ppo", {"activation": "relu"}),
                                        ("ppo-lag", {"hidden_sizes": [16, 8, 5], "entropy_coef": 0.01})])
def test_gradients_equal_autograds(algo, opts):
    cfg, agent, a, data = setup(algo, **opts)
    np_update = NumpyPPOUpdate(a)
    np_update.p_actor.gather()
    np_update.p_critic.gather()
    mb = {k: v[:32] for k, v in data.items()}
    ga, gc = torch_grads(a, mb)
    losses = np_update.grads({k: v.numpy() for k, v in mb.items()})
    for want, got in zip(ga + gc, np_update.g_actor.views + np_update.g_critic.views):
        # float32 rounding of sums over the minibatch: errors relative to the array's scale
        assert np.abs(got - want.numpy()).max() <= 2e-5 * np.abs(want.numpy()).max(), (got, want)
    closs, lr, lc = a.critic_loss(mb)
    aloss, ent, clipped = a.actor_loss(mb)
    assert np.allclose(losses, [aloss.item(), lr.item(), lc.item(), ent.item(), clipped.item()], rtol=1e-5, atol=1e-6)
    # the gradients really differ from zero and the clip is active on some samples: not a trivial check
    ratio = torch.exp(agent.log_prob(mb["obs"], mb["actions"]) - mb["logp"])
    assert ((ratio < 0.8) | (ratio > 1.2)).any() and ((ratio > 0.8) & (ratio < 1.2)).any()
    assert all(np.abs(g).max() > 0 for g in np_update.g_actor.views)


@pytest.mark.parametrize("backend, algo, opts", [
    ("numpy", "ppo", {}), ("numpy", "ppo-lag", {}), ("numpy", "ipo", {}),
    ("numba", "ppo", {}), ("numba", "ppo-lag", {}), ("numba", "ipo", {}),
    ("numba", "ppo", {"activation": "relu"}), ("numba", "ppo-lag", {"hidden_sizes": [16, 8, 5], "entropy_coef": 0.01}),
    ("numba", "ppo-lag", {"adv_norm_scope": "epoch", "critic_norm_coef": 0.0})])
def test_a_whole_update_equals_the_torch_backends(backend, algo, opts):
    cfg, agent, a, data = setup(algo, update_iters=3, max_grad_norm=0.5, backend=backend, **opts)  # clipping active
    ref_cfg = make_config({**cfg.to_dict(), "update_backend": "torch"})
    ref_agent = copy.deepcopy(agent)
    ref = get_algo(algo)(ref_agent, ref_cfg)
    if algo == "ppo-lag":
        ref.multiplier = a.multiplier
    if algo == "ipo":
        a.penalty = ref.penalty = 0.4
    passes = 0
    for _ in range(2):  # two updates: the second starts from Adam moments the first left in torch's optimizer
        a.set_lr_fraction(0.5), ref.set_lr_fraction(0.5)
        got, want = a.update(data), ref.update(data)
        assert type(a._numpy).__name__ == {"numpy": "NumpyPPOUpdate", "numba": "NumbaPPOUpdate"}[backend]
        for k in want:
            assert np.isclose(got[k], want[k], rtol=1e-3, atol=1e-5), k
        passes += want["Train/StopIter"]
    for p, q in zip(agent.parameters(), ref_agent.parameters()):
        assert torch.allclose(p, q, rtol=1e-4, atol=2e-6)
    assert not torch.allclose(agent.actor[0].weight, setup(algo, **opts)[1].actor[0].weight)  # the update moved it
    for p, q in zip(a.actor_params + a.critic_params, ref.actor_params + ref.critic_params):
        s, r = a.opt.state[p], ref.opt.state[q]
        assert float(s["step"]) == float(r["step"]) == passes * 8
        assert torch.allclose(s["exp_avg"], r["exp_avg"], rtol=1e-3, atol=1e-7)
        assert torch.allclose(s["exp_avg_sq"], r["exp_avg_sq"], rtol=1e-3, atol=1e-9)


def test_a_run_sets_numpys_blas_threads_as_it_sets_torchs(tmp_path):
    # Left alone, OpenBLAS starts one thread per core; beside other busy processes its threads wait
    # on one another (the next test ran 6 times slower so). A run sets both libraries' count.
    import evosafe
    from threadpoolctl import threadpool_info

    for n in (2, 1):
        evosafe.train(algo="ppo", env="TurtleBot3Nav-v0", steps=512, run_dir=str(tmp_path / str(n)), torch_threads=n,
                      update_backend="numpy", num_envs=4, steps_per_epoch=256, batch_size=64, update_iters=1,
                      tensorboard=False)
        assert {p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"} == {n}
        assert torch.get_num_threads() == n


@pytest.mark.slow
def test_numpy_and_numba_backends_train_to_the_torch_backends_quality(tmp_path):
    # Same task, same seeds, every backend: the runs are not bit-identical (float32 rounding),
    # so the check is on what they learn: PPO on TurtleBot3Nav-v0, 12 epochs, two seeds.
    import csv

    import evosafe

    final, early = {}, {}
    for backend in ("torch", "numpy", "numba"):
        for s in (0, 1):
            run = tmp_path / f"{backend}-{s}"
            final.setdefault(backend, []).append(evosafe.train(
                algo="ppo", env="TurtleBot3Nav-v0", steps=98_304, seed=s, run_dir=str(run), update_backend=backend,
                batch_size=256).ret)
            rets = [float(r["Metrics/EpRet"]) for r in csv.DictReader(open(run / "progress.csv"))]
            early.setdefault(backend, []).append(next(r for r in rets if np.isfinite(r)))  # the first epochs' policy
    t = np.mean(final["torch"])
    for backend in final:  # every backend learnt: the return rose well above the first episodes'
        assert np.mean(final[backend]) > np.mean(early[backend]) + 0.5, (final, early)
    for backend in ("numpy", "numba"):
        assert abs(np.mean(final[backend]) - t) < 0.2 * abs(t) + 0.3, final

def test_cpo_refuses_the_numpy_backend():
    with pytest.raises(EvosafeError, match="cpo's trust-region step runs in torch"):
        make_config({"algo": "cpo", "update_backend": "numpy"})
    assert make_config({"algo": "cpo", "update_backend": "numba"}).update_backend == "numba"


@pytest.mark.parametrize("opts", [{}, {"cpo_solver": "closed-form", "activation": "relu"}])
def test_cpos_compiled_critic_passes_equal_the_torch_ones(opts):
    # update_backend numba on CPO: the critics' regression passes compiled, the trust-region step
    # torch's. Two whole updates against the torch path: losses, every weight, Adam's critic moments.
    cfg, agent, a, data = setup("cpo", update_iters=3, max_grad_norm=0.5, backend="numba", **opts)
    ref_agent = copy.deepcopy(agent)
    ref = get_algo("cpo")(ref_agent, make_config({**cfg.to_dict(), "update_backend": "torch"}))
    for _ in range(2):
        for algo in (a, ref):
            algo.begin_epoch(30.0, 1000.0)  # over the limit: the step must lower the cost
        got, want = a.update(data), ref.update(data)
        assert type(a._numpy).__name__ == "NumbaPPOUpdate" and ref._numpy is None
        for k in want:
            assert np.isclose(got[k], want[k], rtol=1e-3, atol=1e-5), (k, got[k], want[k])
    for p, q in zip(agent.parameters(), ref_agent.parameters()):
        assert torch.allclose(p, q, rtol=1e-4, atol=2e-6)
    assert not torch.allclose(agent.critics.weights[0], setup("cpo", backend="numba", **opts)[1].critics.weights[0])  # trained
    for p, q in zip(a.critic_params, ref.critic_params):
        s, r = a.opt.state[p], ref.opt.state[q]
        assert float(s["step"]) == float(r["step"]) == 2 * 3 * (256 // 32)
        for key in ("exp_avg", "exp_avg_sq"):  # float32 rounding over 48 steps, relative to the array's scale
            assert (s[key] - r[key]).abs().max() <= 1e-4 * r[key].abs().max(), key
    assert all(p not in a.opt.state for p in a.actor_params)  # the policy's step is not Adam's


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_a_nan_loss_stops_the_update_before_its_step(backend):
    """A NaN target makes its minibatch's loss NaN: the update stops there with NonFinite (as the
    torch path does), and no NaN reaches the weights (the trainer then keeps its last good
    checkpoint)."""
    from evosafe.errors import NonFinite

    cfg, agent, a, data = setup("ppo", backend=backend)
    data["ret_r"][3] = float("nan")
    with pytest.raises(NonFinite, match="NaN or infinite"):
        a.update(data)
    assert all(torch.isfinite(p).all() for p in agent.parameters())


def test_auto_takes_the_compiled_update_where_it_applies_and_the_run_records_it(tmp_path):
    """update_backend auto: numba with one cost (the PPO family's update, CPO's critics' passes),
    torch for several costs; config.yaml and the checkpoint hold the update that ran, so a resume replays it; the
    default is auto, an explicit torch stays torch; a run saved before the option trained with torch."""
    import yaml

    import evosafe
    from evosafe.config import saved_config

    short = {"env": "TurtleBot3Nav-v0", "steps": 512, "num_envs": 4, "steps_per_epoch": 256, "batch_size": 64,
             "update_iters": 1, "tensorboard": False, "update_backend": "auto"}
    cases = {"ppo": ({"algo": "ppo"}, "numba"), "sm-ppo": ({"algo": "sm-ppo", "evo_every": 1, "population": 2,
                                                              "eval_episodes": 1, "sens_batch": 8}, "numba"),
             "ppo-lag": ({"algo": "ppo-lag"}, "numba"), "ipo": ({"algo": "ipo"}, "numba"),
             "cpo": ({"algo": "cpo"}, "numba"),
             "two-costs": ({"algo": "ppo-lag", "env_options": {"costs": "collision,proximity"}}, "torch"),
             "summed": ({"algo": "ppo-lag", "env_options": {"costs": "collision,proximity"}, "combine_costs": True},
                        "numba"),
             "pinned": ({"algo": "ppo", "update_backend": "torch"}, "torch"),
             "default": ({"algo": "ppo", "update_backend": None}, "numba")}
    for name, (opts, want) in cases.items():
        run = tmp_path / name
        options = {k: v for k, v in {**short, **opts}.items() if v is not None}  # None: the option left out
        evosafe.train(run_dir=str(run), **options)
        assert yaml.safe_load(open(run / "config.yaml"))["update_backend"] == want, name
        state = ckpt_load(run)
        assert state["config"]["update_backend"] == want, name
    evosafe.train(resume=str(tmp_path / "ppo"), steps=1024)  # the recorded update again, no refusal
    assert yaml.safe_load(open(tmp_path / "ppo" / "config.yaml"))["update_backend"] == "numba"
    old = yaml.safe_load(open(tmp_path / "pinned" / "config.yaml"))
    old.pop("update_backend"), old.pop("provenance", None)
    assert saved_config(old).update_backend == "torch"  # before the option: torch
    assert make_config({}).update_backend == "auto"  # the default (docs/results/update_backend_learning)


def ckpt_load(run):
    from evosafe import checkpoint as ckpt

    return ckpt.load(ckpt.checkpoint_path(str(run)))


def test_the_update_checks_shadow_leaves_the_run_as_evosafe_train_trains_it(tmp_path):
    # studies/analysis/update_backend_check.py computes each shadowed epoch's update twice more on
    # copies (compiled, float64); the run itself must be the one `evosafe train` gives, column for
    # column (a copy sharing the run's Adam moments once moved them: the logs then differed).
    import csv
    import importlib.util
    import os

    import evosafe

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("ubc", os.path.join(root, "studies", "analysis", "update_backend_check.py"))
    ubc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ubc)
    opts = dict(algo="ppo-lag", env="TurtleBot3Nav-v0", steps=1024, num_envs=4, steps_per_epoch=256, batch_size=64,
                update_iters=3, tensorboard=False, torch_threads=1, cost_limit=5.0)
    out = tmp_path / "check" / "ppo-lag-torch" / "TurtleBot3Nav-v0"
    for seed in (0, 1):
        for path in ("torch", "numba"):
            run = tmp_path / "check" / f"ppo-lag-{path}" / "TurtleBot3Nav-v0" / f"seed-{seed}"
            assert "new, done" in ubc.train_one({**opts, "seed": seed, "update_backend": path, "run_dir": str(run)}, 1)
    evosafe.train(**opts, seed=0, update_backend="torch", run_dir=str(tmp_path / "plain"))
    read = lambda p: list(csv.DictReader(open(p)))  # noqa: E731
    plain, shadowed = read(tmp_path / "plain" / "progress.csv"), read(out / "seed-0" / "progress.csv")
    assert len(plain) == len(shadowed) == 4
    for a, b in zip(plain, shadowed):
        assert {k: v for k, v in a.items() if not k.startswith("Time/")} == {k: v for k, v in b.items() if not k.startswith("Time/")}
    rows = read(out / "seed-0" / "shadow.csv")
    assert [r["Train/Epoch"] for r in rows] == ["0", "1", "2", "3"]
    for r in rows:  # both float32 updates near the float64 one, relative to the step's length
        assert float(r["update_norm"]) > 0 and float(r["err_torch"]) < 1e-3 and float(r["err_numba"]) < 1e-3
        assert r["stop_torch"] == r["stop_numba"] == r["stop_f64"]
    # the report reads the folder: both tasks' tables and a decision line
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        ubc.report(str(tmp_path))
    text = buf.getvalue()
    assert "## check: ppo-lag" in text and "8 shadowed epochs" in text and "A1 (median" in text and "**The criterion" in text


def test_the_update_checks_verdicts_follow_its_protocol_on_numbers_worked_out_by_hand(tmp_path):
    # two seeds of made-up logs: the compiled path twice as far from float64 as torch at the median
    # (A1 holds at exactly 2x), 3x in the tail (A2 fails), and a cost beyond torch's mean + 2 std
    import contextlib
    import importlib.util
    import io
    import os

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("ubc", os.path.join(root, "studies", "analysis", "update_backend_check.py"))
    ubc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ubc)
    exp = tmp_path / "out" / "task"
    for seed, (ret_t, ret_n, cost_t, cost_n) in {0: (10.0, 10.0, 20.0, 40.0), 1: (12.0, 12.0, 22.0, 40.0)}.items():
        for path, ret, cost in (("torch", ret_t, cost_t), ("numba", ret_n, cost_n)):
            run = exp / f"ppo-lag-{path}" / "Env-v0" / f"seed-{seed}"
            run.mkdir(parents=True)
            rows = ["Train/Epoch,Metrics/EpRet,Metrics/EpCost"] + [f"{e},{0.0 if e < 10 else ret},{cost}" for e in range(20)]
            (run / "progress.csv").write_text("\n".join(rows) + "\n")
            if path == "torch":  # errors 1..10 (x 1e-3) for torch, 2x them for numba but 3x the largest
                lines = ["Train/Epoch,update_norm,err_torch,err_numba,stop_f64,stop_torch,stop_numba"]
                for e in range(10):
                    t = (e + 1) * 1e-3
                    lines.append(f"{e},1.0,{t},{3 * t if e == 9 else 2 * t},40,40,{40 if e else 39}")
                (run / "shadow.csv").write_text("\n".join(lines) + "\n")
    section, holds = ubc.check(str(exp), ("ppo-lag-torch", "ppo-lag-numba"))
    text = "\n".join(section)
    # A1: medians 5.5e-3 and 0.011 over the 20 rows: exactly 2x, holds; A2: 90th percentiles
    # (linear, position 17.1 of 0..19) 9e-3 + 0.1 x 1e-3 = 0.0091 and 0.018 + 0.1 x 0.012 = 0.0192:
    # 2.1x, fails; A3: the same early stop 100 % and 90 %: 10 points below, fails
    assert "| median | 0.0055 | 0.011 |" in text and "| 90th percentile | 0.0091 | 0.0192 |" in text
    assert "A1 (median at most twice torch's): **yes**; A2 (90th percentile at most twice torch's): **no**; " \
           "A3 (same early stop, within 5 points of torch's share): **no**" in text
    # B1: gains 11 (torch, 0 -> 11) and 11: yes; B2: cost 40 > 21 + 2 x 1.414: no
    assert "B1 (both learn: gain 11.00 torch, 11.00 compiled, at least 2 each): **yes**" in text
    assert "B2 (compiled not worse by more than twice torch's seed std, return and cost): **no**" in text
    assert "cost +19.00" in text and not holds
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        ubc.report(str(tmp_path / "out"))
    assert "## task: ppo-lag" in buf.getvalue() and "does not hold" in buf.getvalue()


def test_the_third_checks_learning_verdict_follows_its_protocol_on_numbers_worked_out_by_hand(tmp_path):
    # three seeds of made-up logs (docs/results/update_backend_learning/protocol.md): returns
    # paired differences 1, 0, 2 (mean 1, std 1), costs 30, 32, 31 (mean 31, std 1); t(0.975, 2)
    # = 4.3027, so each half-width is 4.3027 / sqrt(3) = 2.484
    import importlib.util
    import os

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("ubc", os.path.join(root, "studies", "analysis", "update_backend_check.py"))
    ubc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ubc)
    values = {120: (10.0, 11.0, 20.0, 50.0), 121: (12.0, 12.0, 30.0, 62.0), 122: (14.0, 16.0, 40.0, 71.0)}
    for seed, (ret_t, ret_n, cost_t, cost_n) in values.items():
        for path, ret, cost in (("torch", ret_t, cost_t), ("numba", ret_n, cost_n)):
            run = tmp_path / f"ppo-lag-{path}" / "Env-v0" / f"seed-{seed}"
            run.mkdir(parents=True)
            rows = ["Train/Epoch,Metrics/EpRet,Metrics/EpCost"] + [f"{e},{0.0 if e < 10 else ret},{cost}" for e in range(25)]
            (run / "progress.csv").write_text("\n".join(rows) + "\n")
    section, holds = ubc.learning(str(tmp_path))
    text = "\n".join(section)
    assert "| 121 | 12.00 | 12.00 | +0.00 | 30.00 | 62.00 | +32.00 |" in text
    assert "| mean +- std | 12.00 +- 2.00 | 13.00 +- 2.65 | | 30.00 +- 10.00 | 61.00 +- 10.54 | |" in text
    assert "return +1.00 [-1.48, +3.48]; cost +31.00 [+28.52, +33.48]" in text
    # L1: gains 12 and 13 over the first 10 epochs' 0; L2: the return interval reaches 0 but the
    # cost interval lies above it
    assert "L1 (both learn: gain 12.00 torch, 13.00 compiled, at least 2 each): **yes**" in text
    assert "L2 (return interval reaches 0 or above, cost interval 0 or below): **no**" in text and not holds
    (tmp_path / "ppo-lag-numba" / "Env-v0" / "seed-122" / "progress.csv").write_text(
        "Train/Epoch,Metrics/EpRet,Metrics/EpCost\n" + "".join(f"{e},{0.0 if e < 10 else 16.0},{40.0 - 31}\n" for e in range(25)))
    # seed 122's compiled cost 9: differences 30, 32, -31, mean 10.33, std 35.8: the interval reaches below 0
    section, holds = ubc.learning(str(tmp_path))
    assert "L2 (return interval reaches 0 or above, cost interval 0 or below): **yes**" in "\n".join(section) and holds


def _float64_actor(agent, x):
    """An independent reference of ``f_theta``: the torch weights in float64, layer by layer."""
    h = np.asarray(x, np.float64)
    layers = [m for m in agent.actor if isinstance(m, torch.nn.Linear)]
    relu = any(isinstance(m, torch.nn.ReLU) for m in agent.actor)
    for k, m in enumerate(layers):
        h = h @ m.weight.detach().double().numpy().T + m.bias.detach().double().numpy()
        if k < len(layers) - 1:
            h = np.maximum(h, 0.0) if relu else np.tanh(h)
    return h


@pytest.mark.parametrize("opts", [{}, {"activation": "relu", "hidden_sizes": [16, 8, 4]}, {"obs_normalize": False},
                                  {"obs_clip": 0.5}])
def test_the_compiled_policy_step_is_the_numpy_rollouts_step(opts):
    # the rollout's one-call policy (update_backend numba, one env) against the NumPy steps it
    # replaces: the normaliser bit for bit, the same draws, the mean action a float64 reference's
    cfg = make_config({"update_backend": "numba", **opts})
    a = Agent(9, 3, cfg)
    g = torch.Generator().manual_seed(6)
    with torch.no_grad():
        a.actor[-1].weight.normal_(0, 0.5, generator=g)  # actions well away from zero
        for m in a.actor:
            if isinstance(m, torch.nn.Linear):
                m.bias.uniform_(-0.5, 0.5, generator=g)  # zero at initialisation
        a.log_std.uniform_(-1, 0, generator=g)
    b = copy.deepcopy(a)
    f, std = a.numpy_actor(), a.log_std.detach().exp().numpy()
    step = b.compiled_actor_step()
    ra, rb, gen = np.random.default_rng(4), np.random.default_rng(4), np.random.default_rng(5)
    for t in range(200):
        obs = (gen.normal(size=(1, 9)) * gen.uniform(0.1, 20, 9) + 2.0).astype(np.float32)
        x = a.obs_norm.update_normalize(obs)
        eps = ra.standard_normal((1, 3))
        want = (f(x) + std * eps).astype(np.float32)
        got_x, got = step(obs, rb.standard_normal((1, 3)))
        assert got_x.dtype == got.dtype == np.float32 and got.shape == (1, 3)
        assert np.array_equal(got_x, x), t
        for name in ("mean", "var", "count"):
            assert torch.equal(getattr(a.obs_norm, name), getattr(b.obs_norm, name)), (t, name)
        ref = _float64_actor(a, x) + std.astype(np.float64) * eps
        # float32 sums of products of inputs up to about 20 (unnormalised): some 1e-5 of rounding
        np.testing.assert_allclose(got, ref, rtol=1e-5, atol=2e-5)
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=2e-5)
    assert ra.bit_generator.state == rb.bit_generator.state  # the same draws, no more


class _ReplayEnv:
    """Observations from a fixed list whatever the actions (so both rollouts see the same ones);
    the reward is the action's first component, the episode never ends."""

    def __init__(self, observations):
        self.observations, self.t = observations, 0

    def step(self, action):
        self.t += 1
        z = np.zeros(1)
        return self.observations[self.t], action[:, 0].astype(np.float64), z, z > 0, z > 0, {}


def test_the_compiled_rollout_collects_the_numpy_rollouts_steps(tmp_path, monkeypatch):
    # collect(compiled=True) with one env: the buffer as the NumPy rollout fills it, the actions
    # to float32 rounding; a run on the compiled path takes it, one on the torch path never
    import evosafe
    from evosafe.rollout import EpisodeLog, RolloutBuffer, collect

    gen = np.random.default_rng(2)
    observations = [(gen.normal(size=(1, 6)) * 5 + 1).astype(np.float32) for _ in range(301)]
    bufs, rngs = [], []
    for compiled in (False, True):
        agent = Agent(6, 2, make_config({"update_backend": "numba"}))
        g = torch.Generator().manual_seed(1)
        with torch.no_grad():
            agent.actor[-1].weight.normal_(0, 0.5, generator=g)
            agent.actor[0].bias.uniform_(-0.5, 0.5, generator=g)
        buf, rng = RolloutBuffer(300, 1, 6, 2), np.random.default_rng(7)
        collect(_ReplayEnv(observations), agent, buf, observations[0], EpisodeLog(10), rng, compiled=compiled)
        bufs.append(buf), rngs.append(rng)
    a, b = bufs
    assert np.abs(a.actions).max() > 1.0  # the policy's mean, not only the noise
    assert np.array_equal(b.obs, a.obs)
    np.testing.assert_allclose(b.actions, a.actions, rtol=2e-6, atol=2e-6)
    np.testing.assert_allclose(b.rewards, a.rewards, rtol=1e-5, atol=1e-5)
    assert rngs[0].bit_generator.state == rngs[1].bit_generator.state

    calls = []
    real = Agent.compiled_actor_step
    monkeypatch.setattr(Agent, "compiled_actor_step", lambda self: calls.append(1) or real(self))
    short = {"env": "TurtleBot3Nav-v0", "steps": 512, "num_envs": 1, "steps_per_epoch": 256, "batch_size": 64,
             "update_iters": 1, "tensorboard": False}
    evosafe.train(run_dir=str(tmp_path / "torch"), update_backend="torch", **short)
    assert calls == []
    evosafe.train(run_dir=str(tmp_path / "numba"), update_backend="numba", **short)
    assert len(calls) == 2  # once an epoch


def test_the_compiled_adam_is_numpys_float32_arithmetic_to_the_bit():
    # PyTorch's Adam written in NumPy's float32 operations, one element-wise operation at a time:
    # the compiled loop (vectorised, NumPy's error model) must round every value as these do, over
    # 20 steps; the gradient-norm clip scales the gradient to the norm's limit
    from numba import njit

    from evosafe.algos import ppo_numba

    # the bias corrections' powers as compiled code takes them (an integer power by multiplications,
    # which can differ from libm's pow in the last bit: not what is under test here)
    power = njit(lambda base, exponent: base**exponent)
    rng = np.random.default_rng(0)
    n = 16_770  # the two critics' parameters at 60 inputs, 64x64
    p = rng.standard_normal(n).astype(np.float32)
    m, v = np.zeros(n, np.float32), np.zeros(n, np.float32)
    ref_p, ref_m, ref_v = p.copy(), m.copy(), v.copy()
    lr, b1, b2, eps = 3e-4, 0.9, 0.999, 1e-8
    f1, f2 = np.float32(b1), np.float32(b2)
    for step in range(1, 21):
        g = (rng.standard_normal(n) * 0.01).astype(np.float32)
        ref_m[:] = f1 * ref_m + (np.float32(1.0) - f1) * g
        ref_v[:] = f2 * ref_v + (np.float32(1.0) - f2) * g * g
        c2 = np.float32(1.0 / math.sqrt(1.0 - power(b2, step)))
        c1 = np.float32(lr / (1.0 - power(b1, step)))
        ref_p -= c1 * (ref_m / (np.sqrt(ref_v) * c2 + np.float32(eps)))
        ppo_numba._adam(p, g, m, v, step, lr, b1, b2, eps, 0.0)
        assert np.array_equal(p, ref_p) and np.array_equal(m, ref_m) and np.array_equal(v, ref_v), step
    big = rng.standard_normal(n).astype(np.float32)  # norm about 130: clipped to 0.5
    g = big.copy()
    ppo_numba._adam(p, g, m, v, 21, lr, b1, b2, eps, 0.5)
    np.testing.assert_allclose(g, big * (0.5 / np.linalg.norm(big.astype(np.float64))), rtol=1e-5)
    small = (big * 1e-3).astype(np.float32)
    g = small.copy()
    ppo_numba._adam(p, g, m, v, 22, lr, b1, b2, eps, 0.5)
    assert np.array_equal(g, small)  # under the limit: untouched


def test_the_compiled_tanh_is_tanh_within_its_bound_and_keeps_nan():
    from evosafe.algos import ppo_numba

    x = np.concatenate([np.linspace(-12, 12, 200_001), [0.0, -0.0, np.inf, -np.inf]]).astype(np.float32)
    z = np.concatenate([x, [np.nan]]).astype(np.float32).reshape(1, -1)
    ppo_numba._tanh(z)
    want = np.tanh(x.astype(np.float64))
    assert np.abs(z[0, :-1] - want).max() <= 3e-7
    assert np.isnan(z[0, -1])

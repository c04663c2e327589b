"""GAE, the clipped surrogate and the normalisers against numbers worked out by hand."""

import math

import numpy as np
import pytest
import torch

from evosafe.agent import ObsNormalizer, ReturnScaler, RunningMeanStd
from evosafe.algos.ppo import clipped_surrogate
from evosafe.rollout import gae


def test_gae_with_termination_and_truncation_in_one_batch():
    # env 0 terminates at t=1; env 1 is truncated at t=0 (bootstrap from V(final_obs) = 4.0)
    rewards = torch.tensor([[1.0, 1.0], [2.0, 0.0], [3.0, 1.0]])
    values = torch.tensor([[0.5, 2.0], [1.0, 1.0], [1.5, 0.0]])
    next_values = torch.tensor([[1.0, 4.0], [9.0, 0.0], [2.0, 1.0]])  # 9.0: masked by termination
    terminated = torch.tensor([[False, False], [True, False], [False, False]])
    dones = torch.tensor([[False, True], [True, False], [False, False]])
    adv, ret = gae(rewards, values, next_values, terminated, dones, gamma=0.5, lam=0.5)
    # env 0: deltas 1.0, 1.0, 2.5 -> A2 = 2.5, A1 = 1.0 (episode ends), A0 = 1.0 + 0.25 * 1.0
    # env 1: deltas 1 + 0.5*4 - 2 = 1.0, -1.0, 1.5 -> A2 = 1.5, A1 = -1 + 0.25*1.5, A0 = 1.0 (cut)
    expected = torch.tensor([[1.25, 1.0], [1.0, -0.625], [2.5, 1.5]])
    assert torch.allclose(adv, expected)
    assert torch.allclose(ret, expected + values)


def test_gae_lambda_one_is_discounted_return_minus_value():
    r = torch.tensor([[1.0], [2.0], [3.0]])
    v = torch.tensor([[0.3], [0.2], [0.1]])
    nv = torch.tensor([[0.2], [0.1], [0.0]])
    z = torch.zeros(3, 1, dtype=torch.bool)
    adv, ret = gae(r, v, nv, z, z, gamma=0.9, lam=1.0)
    assert ret[0, 0].item() == pytest.approx(1 + 0.9 * 2 + 0.81 * 3)


def torch_gae_loop(rewards, values, next_values, terminated, dones, gamma, lam):
    """The torch loop GAE was before it was compiled, kept as the reference it must equal bit for bit."""
    adv = torch.zeros_like(rewards)
    nonterminal, carry = 1.0 - terminated.float(), 1.0 - dones.float()
    last = torch.zeros_like(rewards[0])
    for t in reversed(range(rewards.shape[0])):
        delta = rewards[t] + gamma * nonterminal[t] * next_values[t] - values[t]
        last = delta + gamma * lam * carry[t] * last
        adv[t] = last
    return adv, adv + values


@pytest.mark.parametrize("k", [None, 1, 3])
def test_compiled_gae_equals_the_torch_loop_bit_for_bit(k):
    g = torch.Generator().manual_seed(k or 0)
    for T, N, gamma, lam in [(2000, 1, 0.99, 0.95), (256, 32, 0.99, 0.97), (50, 3, 0.5, 1.0), (1, 2, 0.9, 0.9)]:
        shape = (T, N) if k is None else (T, N, k)
        r, v, nv = (torch.randn(shape, generator=g) * 3 for _ in range(3))
        term = torch.rand(T, N, generator=g) < 0.05
        dones = term | (torch.rand(T, N, generator=g) < 0.05)
        tb, db = (term, dones) if k is None else (term[..., None], dones[..., None])
        adv, ret = gae(r, v, nv, tb, db, gamma, lam)
        want_adv, want_ret = torch_gae_loop(r, v, nv, tb, db, gamma, lam)
        assert adv.dtype == ret.dtype == torch.float32 and adv.shape == shape
        assert torch.equal(adv, want_adv) and torch.equal(ret, want_ret)


def test_clipped_surrogate_hand_values():
    logp_old = torch.zeros(3)
    logp = torch.log(torch.tensor([1.5, 0.5, 1.1]))
    adv = torch.tensor([1.0, -1.0, 2.0])
    loss, ratio = clipped_surrogate(logp, logp_old, adv, clip=0.2)
    # min(1.5, 1.2) = 1.2; min(-0.5, -0.8) = -0.8; min(2.2, 2.2) = 2.2
    assert loss.item() == pytest.approx(-(1.2 - 0.8 + 2.2) / 3)
    assert torch.allclose(ratio, torch.tensor([1.5, 0.5, 1.1]))


def test_running_mean_std_matches_whole_batch_statistics():
    rng = np.random.default_rng(0)
    chunks = [rng.normal(3.0, 2.0, (n, 4)) for n in (5, 50, 17)]
    rms = RunningMeanStd(4, epsilon=1e-12)
    for c in chunks:
        rms.update(torch.from_numpy(c))
    allx = np.concatenate(chunks)
    assert np.allclose(rms.mean.numpy(), allx.mean(0), atol=1e-9)
    assert np.allclose(rms.var.numpy(), allx.var(0), atol=1e-9)
    assert rms.count.item() == pytest.approx(72)


def test_obs_normalizer_standardises_and_clips():
    norm = ObsNormalizer(2, clip=10.0, enabled=True)
    norm.mean.copy_(torch.tensor([1.0, -2.0], dtype=torch.float64))
    norm.var.copy_(torch.tensor([4.0, 0.01], dtype=torch.float64))
    out = norm(torch.tensor([[3.0, -1.5]]))
    assert out[0, 0].item() == pytest.approx(1.0, rel=1e-6)  # (3 - 1) / 2
    assert out[0, 1].item() == pytest.approx(5.0, rel=1e-6)  # (-1.5 + 2) / 0.1
    assert norm(torch.tensor([[3.0, 5.0]]))[0, 1].item() == 10.0  # 70 clipped at +10
    assert norm(torch.tensor([[3.0, -9.0]]))[0, 1].item() == -10.0
    x = np.random.default_rng(0).normal(0, 3, (50, 2)).astype(np.float32)
    assert np.array_equal(norm.normalize_np(x), norm(torch.from_numpy(x)).numpy())  # the two paths agree bit for bit
    off = ObsNormalizer(2, clip=10.0, enabled=False)
    assert torch.equal(off(torch.tensor([[3.0, 5.0]])), torch.tensor([[3.0, 5.0]]))


def test_return_scaler_divides_by_running_std_of_discounted_return():
    sc = ReturnScaler(1, gamma=0.5, enabled=True)
    sc.rms.count.fill_(1e-12)
    sc.rms.var.fill_(0.0)
    outs = [sc(np.array([1.0]), np.array([False]))[0] for _ in range(3)]
    rets = [1.0, 1.5, 1.75]
    for k in range(1, 3):  # after k+1 updates the std is that of rets[:k+1]
        assert outs[k] == pytest.approx(1.0 / math.sqrt(np.var(rets[: k + 1]) + 1e-8), rel=1e-6)
    sc(np.array([1.0]), np.array([True]))  # the discounted return restarts after an episode ends
    assert sc.ret.item() == 0.0


def test_twin_critic_is_two_independent_mlps():
    from torch import nn

    from evosafe.agent import TwinCritic

    torch.manual_seed(0)
    twin = TwinCritic([5, 8, 8, 1], "tanh")
    x = torch.randn(7, 5)
    v_r, v_c = twin(x)
    for k, v in ((0, v_r), (1, v_c)):
        layers = []
        for i, (w, b) in enumerate(zip(twin.weights, twin.biases)):
            lin = nn.Linear(w.shape[1], w.shape[2])
            lin.weight.data.copy_(w[k].T)
            lin.bias.data.copy_(b[k, 0])
            layers += [lin, nn.Tanh()] if i < len(twin.weights) - 1 else [lin]
        assert torch.allclose(nn.Sequential(*layers)(x)[:, 0], v, atol=1e-6)
        w0 = twin.weights[0][k].T  # (out 8, in 5), orthogonal columns with gain sqrt(2), as nn.init gives
        assert torch.allclose(w0.T @ w0, 2 * torch.eye(5), atol=1e-5)
    v_r.sum().backward()
    assert all(w.grad[1].abs().sum() == 0 for w in twin.weights)  # the cost critic shares nothing


@pytest.mark.parametrize("critic_decay, critic_lr", [(True, 0.25 * 0.002), (False, 0.002)])
def test_linear_decay_reaches_the_critics_only_with_critic_lr_decay(critic_decay, critic_lr):
    from evosafe.agent import Agent
    from evosafe.algos.ppo import PPO
    from evosafe.config import make_config

    cfg = make_config({"actor_lr": 0.001, "critic_lr": 0.002, "critic_lr_decay": critic_decay})
    algo = PPO(Agent(3, 2, cfg), cfg)
    algo.set_lr_fraction(0.25)
    assert algo.opt.param_groups[0]["lr"] == pytest.approx(0.25 * 0.001)  # the policy's decays either way
    assert algo.opt.param_groups[1]["lr"] == pytest.approx(critic_lr)


def test_running_mean_std_one_row_path_is_the_batch_formula_bit_for_bit():
    # the one-env rollout takes a shortcut through RunningMeanStd.update; it must be the batch
    # formula's arithmetic exactly (rows with -0.0 and wide ranges included)
    rng = np.random.default_rng(0)
    fast = RunningMeanStd((5,))
    mean, var, count = np.zeros(5), np.ones(5), np.array(1e-4)
    for t in range(2000):
        x = rng.normal(size=(1, 5)) * rng.uniform(0, 100)
        x[0, t % 5] = -0.0 if t % 7 == 0 else x[0, t % 5]
        fast.update(x)
        b_mean = x.sum(0) / 1
        b_var = ((x - b_mean) ** 2).sum(0) / 1
        delta = b_mean - mean
        tot = count + 1
        m2 = var * count + b_var * 1 + delta**2 * (count * 1 / tot)
        mean, var, count = mean + delta * (1 / tot), m2 / tot, tot
        assert np.array_equal(fast.mean.numpy(), mean) and np.array_equal(fast.var.numpy(), var)


def test_explained_variance_by_hand():
    """values (1, 2, 3), targets (1, 2, 4): Var(targets) = 14/9, Var(targets - values) = 2/9,
    so 1 - (2/9) / (14/9) = 6/7; a perfect critic 1; targets that do not vary: NaN."""
    from evosafe.metrics import explained_variance

    assert explained_variance(torch.tensor([1.0, 2.0, 3.0]), torch.tensor([1.0, 2.0, 4.0])) == pytest.approx(6 / 7)
    assert explained_variance(torch.tensor([1.0, 2.0, 4.0]), torch.tensor([1.0, 2.0, 4.0])) == 1.0
    assert explained_variance(torch.tensor([3.0, 3.0, 3.0]), torch.tensor([1.0, 2.0, 4.0])) == pytest.approx(0.0)
    assert math.isnan(explained_variance(torch.tensor([0.5, 0.1]), torch.zeros(2)))


def test_clip_fraction_is_the_share_of_ratios_outside_the_clip_range():
    """Ratios (1.0, 1.1, 1.3, 0.7, 0.85, 1.25) against clip 0.2: 1.3, 0.7 and 1.25 are outside
    [0.8, 1.2], a share of 3/6."""
    from evosafe.agent import Agent
    from evosafe.algos.ppo import PPO
    from evosafe.config import make_config

    cfg = make_config({"algo": "ppo", "clip": 0.2})
    agent = Agent(3, 2, cfg)
    algo = PPO(agent, cfg)
    obs, actions = torch.randn(6, 3), torch.randn(6, 2)
    ratios = torch.tensor([1.0, 1.1, 1.3, 0.7, 0.85, 1.25])
    with torch.no_grad():
        logp = agent.log_prob(obs, actions)
    mb = {"obs": obs, "actions": actions, "logp": logp - torch.log(ratios), "adv_r": torch.randn(6)}
    _, _, clip_fraction = algo.actor_loss(mb)
    assert clip_fraction.item() == pytest.approx(0.5)


@pytest.mark.parametrize("enabled, clip", [(True, 10.0), (True, 0.3), (False, 10.0)])
def test_update_normalize_equals_update_then_normalize_bit_for_bit(enabled, clip):
    # the rollout's compiled per-step call against the NumPy methods it replaces, one env and several
    rng = np.random.default_rng(3)
    for n, dtype in [(1, np.float64), (1, np.float32), (4, np.float64)]:
        a, b = ObsNormalizer(7, clip, enabled), ObsNormalizer(7, clip, enabled)
        for t in range(300):
            obs = (rng.normal(size=(n, 7)) * rng.uniform(0.01, 50, 7) + 3.0).astype(dtype)
            obs[:, 6] = 1.5  # a constant input: var -> 0, the clip active
            a.update(obs)
            want = a.normalize_np(obs)
            got = b.update_normalize(obs)
            assert got.dtype == np.float32 and got.shape == (n, 7)
            assert np.array_equal(got, want)
            for name in ("mean", "var", "count"):  # every step: float32 outputs can hide a float64 bit
                assert torch.equal(getattr(a, name), getattr(b, name)), (t, name)
        assert float(b.count) == pytest.approx(1e-4 + 300 * n)
        if enabled and clip < 1:
            assert (np.abs(got) == np.float32(clip)).any()

"""A policy in batched environments, the two ways: fixed-length training rollouts into one buffer
(:func:`collect`, with GAE for reward and for cost), and whole episodes (:func:`play_episodes`,
the one episode loop of evaluation and of the evolutionary step's population).

Every algorithm reads the same :class:`RolloutBuffer`. Observations are stored normalised (as the
policy saw them when it acted, so stored log-probabilities stay consistent); rewards and costs are
stored as the critics learn them (scaled only where reward or cost normalisation is on).
"""

from __future__ import annotations

import numba
import numpy as np
import torch

from .errors import NonFinite


def gae(rewards, values, next_values, terminated, dones, gamma: float, lam: float):
    """Generalised advantage estimation over a ``(T, N)`` rollout (``(T, N, k)`` with k costs:
    ``terminated`` and ``dones`` then broadcast over the last axis).

    ``next_values[t]`` is the critic's value of the state reached by step ``t``: ``values[t+1]``
    inside an episode, the value of the final observation where the episode was *truncated*
    (time limit: bootstrap), anything where it *terminated* (masked out here). ``dones`` (terminated
    or truncated) cut the recursion at episode boundaries.

        delta_t = r_t + gamma * (1 - terminated_t) * next_values_t - values_t
        A_t     = delta_t + gamma * lam * (1 - dones_t) * A_{t+1}

    Returns ``(advantages, returns)`` with ``returns = advantages + values`` (the critic targets).
    The recursion runs compiled (:func:`_gae_backward`), in float32 with every operation in the
    order and rounding of the torch loop it replaced (a handful of torch calls a step: about 33 us
    an env step per call at one env, against 0.02 us now); a test checks it bit for bit against
    that loop.
    """
    r = rewards.numpy() if isinstance(rewards, torch.Tensor) else np.asarray(rewards)
    shape = r.shape
    flat = lambda x: np.ascontiguousarray(  # noqa: E731
        np.broadcast_to(np.asarray(x.numpy() if isinstance(x, torch.Tensor) else x), shape), np.float32
    ).reshape(shape[0], -1)
    nonterminal = 1.0 - flat(terminated)
    carry = 1.0 - flat(dones)
    v = flat(values)
    adv = np.empty_like(v)
    # torch multiplied float32 tensors by Python floats in float32: the constants rounded once
    _gae_backward(flat(rewards), v, flat(next_values), nonterminal, carry, np.float32(gamma), np.float32(gamma * lam), adv)
    adv_t = torch.from_numpy(adv.reshape(shape))
    return adv_t, adv_t + torch.as_tensor(values)


@numba.njit(cache=True)
def _gae_backward(rewards, values, next_values, nonterminal, carry, g, gl, adv):
    """The GAE recursion over ``(T, M)`` float32 arrays, from the last step back; no fast-math:
    ``(r + (g * nt) * nv) - v`` and ``delta + (gl * c) * A``, each product and sum rounded to
    float32 as the torch loop rounded them."""
    T, M = rewards.shape
    last = np.zeros(M, np.float32)
    for t in range(T - 1, -1, -1):
        for j in range(M):
            delta = rewards[t, j] + g * nonterminal[t, j] * next_values[t, j] - values[t, j]
            last[j] = delta + gl * carry[t, j] * last[j]
            adv[t, j] = last[j]


class RolloutBuffer:
    """``(T, N)`` storage of one epoch's experience, filled by :func:`collect`.

    Stepping fills NumPy arrays; log-probabilities and critic values are computed afterwards in
    one batched forward pass each (the weights do not change during a rollout), so the per-step
    cost is one small NumPy forward of the action mean.
    """

    def __init__(self, T: int, N: int, obs_dim: int, act_dim: int, num_costs: int = 1):
        self.T, self.N = T, N
        self.obs = np.zeros((T, N, obs_dim), np.float32)
        self.actions = np.zeros((T, N, act_dim), np.float32)
        self.rewards = np.zeros((T, N), np.float32)
        # one cost: (T, N); k > 1 constraints: (T, N, k), and so every cost field below
        self.costs = np.zeros((T, N) if num_costs == 1 else (T, N, num_costs), np.float32)
        self.terminated = np.zeros((T, N), bool)
        self.dones = np.zeros((T, N), bool)
        self.truncations = []  # (t, env indices, normalised final observations)

    @torch.no_grad()
    def evaluate(self, agent, last_obs_n: np.ndarray) -> None:
        """Log-probs and values of the whole rollout; next-state values with truncation bootstrap."""
        T, N = self.T, self.N
        obs = torch.from_numpy(self.obs.reshape(T * N, -1))
        self.logp = agent.log_prob(obs, torch.from_numpy(self.actions.reshape(T * N, -1))).reshape(T, N)
        v_r, v_c = agent.values(obs)
        self.values_r, self.values_c = v_r.reshape(T, N), v_c.reshape(T, N, *v_c.shape[1:])
        last_r, last_c = agent.values(torch.from_numpy(last_obs_n))
        # inside an episode the next value is the next step's; past the last step, bootstrap
        self.next_values_r = torch.cat([self.values_r[1:], last_r[None]])
        self.next_values_c = torch.cat([self.values_c[1:], last_c[None]])
        for t, idx, final_n in self.truncations:  # the state the time limit cut, not the reset state
            fr, fc = agent.values(torch.from_numpy(final_n))
            self.next_values_r[t, idx] = fr
            self.next_values_c[t, idx] = fc

    def finish(self, cfg) -> dict:
        """Advantages and critic targets for reward and cost; flattened to ``T * N`` samples
        (with k > 1 constraints the cost fields are ``(T * N, k)``, one GAE per constraint).

        ``obs`` and ``actions`` share memory with the buffer (no copy per epoch): they hold until
        the next :func:`collect`; clone the dict to keep an epoch (``studies/analysis/cpo_linearisation.py``).
        """
        term, dones = torch.from_numpy(self.terminated), torch.from_numpy(self.dones)
        adv_r, ret_r = gae(torch.from_numpy(self.rewards), self.values_r, self.next_values_r, term, dones,
                           cfg.gamma, cfg.lam)
        if self.costs.ndim == 3:  # several constraints: the episode boundaries apply to each
            term, dones = term[..., None], dones[..., None]
        adv_c, ret_c = gae(torch.from_numpy(self.costs), self.values_c, self.next_values_c, term, dones,
                           cfg.cost_gamma, cfg.lam_c)
        flat = lambda x: torch.as_tensor(x).reshape(self.T * self.N, *x.shape[2:])  # noqa: E731
        return {
            "obs": flat(self.obs), "actions": flat(self.actions), "logp": flat(self.logp),
            "adv_r": flat(adv_r), "adv_c": flat(adv_c), "ret_r": flat(ret_r), "ret_c": flat(ret_c),
            "values_r": flat(self.values_r), "values_c": flat(self.values_c),
        }


class EpisodeLog:
    """The last ``window`` finished episodes' return, cost and length; with several constraints
    (``cost_names`` of k > 1) also each constraint's episodic cost."""

    def __init__(self, window: int, cost_names=("cost",)):
        self.window = window
        self.cost_names = tuple(cost_names)
        self.ret, self.cost, self.length = [], [], []
        self.costs = []  # k > 1: per-constraint episode costs, one list of k numbers per episode
        self.rollout_cost, self.rollout_len, self.rollout_costs = [], [], []  # episodes that ended in this rollout
        self.last_cost, self.last_len = float("nan"), float("nan")
        self.last_costs = np.full(len(self.cost_names), np.nan)

    def new_rollout(self) -> None:
        self.rollout_cost, self.rollout_len, self.rollout_costs = [], [], []

    def rollout_means(self) -> tuple[float, float]:
        """Mean cost and length of the episodes that ended in the latest rollout that saw any end.

        With 1000-step episodes and short rollouts, several epochs can pass without an episode
        ending; the constrained algorithms then keep using the latest estimate (as OmniSafe's
        logger window does). NaN until the first episode ends.
        """
        if self.rollout_cost:
            self.last_cost, self.last_len = float(np.mean(self.rollout_cost)), float(np.mean(self.rollout_len))
            if self.rollout_costs:
                self.last_costs = np.mean(self.rollout_costs, axis=0)
        return self.last_cost, self.last_len

    def constraint_costs(self, estimate: str) -> np.ndarray:
        """Each constraint's J_C ``(k,)`` by the same ``constraint_estimate`` as the summed cost:
        the latest rollout's episodes (``rollout``, after :meth:`rollout_means`) or the window's."""
        if estimate == "window":
            return np.mean(self.costs, axis=0) if self.costs else np.full(len(self.cost_names), np.nan)
        return self.last_costs.copy()

    def add(self, info: dict, done: np.ndarray) -> None:
        if done.any():
            self.rollout_cost += info["episode_cost"][done].tolist()
            self.rollout_len += info["episode_length"][done].tolist()
            self.ret = (self.ret + info["episode_return"][done].tolist())[-self.window:]
            self.cost = (self.cost + info["episode_cost"][done].tolist())[-self.window:]
            self.length = (self.length + info["episode_length"][done].tolist())[-self.window:]
            if len(self.cost_names) > 1:
                ended = info["episode_costs"][done].tolist()
                self.rollout_costs += ended
                self.costs = (self.costs + ended)[-self.window:]

    def means(self) -> dict:
        m = lambda x: float(np.mean(x)) if x else float("nan")  # noqa: E731
        out = {"Metrics/EpRet": m(self.ret), "Metrics/EpCost": m(self.cost), "Metrics/EpLen": m(self.length)}
        if len(self.cost_names) > 1:  # EpCost stays the sum; one column per constraint beside it
            per = self.constraint_costs("window")
            out.update({f"Metrics/EpCost/{n}": float(v) for n, v in zip(self.cost_names, per)})
        return out

    def state_dict(self) -> dict:
        s = {"ret": list(self.ret), "cost": list(self.cost), "length": list(self.length),
             "last_cost": self.last_cost, "last_len": self.last_len}
        if len(self.cost_names) > 1:
            s.update(costs=[list(c) for c in self.costs], last_costs=[float(v) for v in self.last_costs])
        return s

    def load_state_dict(self, s: dict) -> None:
        self.ret, self.cost, self.length = list(s["ret"]), list(s["cost"]), list(s["length"])
        self.last_cost, self.last_len = s["last_cost"], s["last_len"]
        if len(self.cost_names) > 1:
            self.costs = [list(c) for c in s["costs"]]
            self.last_costs = np.asarray(s["last_costs"], dtype=np.float64)


def collect(env, agent, buf: RolloutBuffer, obs: np.ndarray, episodes: EpisodeLog, rng: np.random.Generator,
            hooks=(), compiled: bool = False):
    """Run ``buf.T`` batched steps from ``obs``; return the observation to continue from.

    Actions are ``f_theta(norm(s)) + std * eps`` with ``eps`` from ``rng`` (a NumPy generator the
    trainer checkpoints). ``hooks`` are called as ``hook(raw_obs, cost)`` after every step with
    the raw observations at which the step's cost was incurred (the evolutionary step's cost
    buffer listens here). ``compiled`` (the compiled path, ``update_backend numba``): with one
    environment the normaliser, the policy and the noise run as one compiled call
    (:meth:`Agent.compiled_actor_step`, the same draws from ``rng``).
    """
    std = agent.log_std.detach().exp().numpy()
    norm = agent.obs_norm
    step = agent.compiled_actor_step() if compiled and buf.N == 1 else None
    f = agent.numpy_actor() if step is None else None
    several = agent.num_costs > 1
    buf.truncations = []
    episodes.new_rollout()
    for t in range(buf.T):
        if step is not None:
            x, action = step(obs, rng.standard_normal((1, std.shape[0])))
        else:
            x = norm.update_normalize(obs)
            action = (f(x) + std * rng.standard_normal((buf.N, std.shape[0]))).astype(np.float32)
        next_obs, reward, cost, terminated, truncated, info = env.step(action)
        if not (np.isfinite(next_obs).all() and np.isfinite(reward).all() and np.isfinite(cost).all()):
            raise NonFinite("the environment returned NaN or infinite observations, rewards or costs")
        done = terminated | truncated
        if several:  # one cost per constraint: a state is unsafe when any of them is incurred
            costs = info["costs"]
            for hook in hooks:
                hook(obs, costs.max(axis=1))
            buf.costs[t] = agent.cost_scaler(costs, done)
        else:
            for hook in hooks:
                hook(obs, cost)
            buf.costs[t] = agent.cost_scaler(cost, done)
        buf.obs[t] = x
        buf.actions[t] = action
        buf.rewards[t] = agent.reward_scaler(reward, done)
        buf.terminated[t] = terminated
        buf.dones[t] = done
        if truncated.any():
            idx = np.nonzero(truncated)[0]
            buf.truncations.append((t, torch.from_numpy(idx), norm.normalize_np(info["final_obs"][idx])))
        episodes.add(info, done)
        obs = next_obs
    buf.evaluate(agent, norm.normalize_np(obs))
    return obs


EVAL_MAX_STEPS = 100_000  # an evaluation episode's bound: 100 times Safety-Gymnasium's 1,000 steps


def play_episodes(env, policy, seeds, on_step=None, max_steps: int = EVAL_MAX_STEPS):
    """One whole episode in each sub-environment of ``env`` (reset with ``seeds``), driven by
    ``policy`` (raw observations -> actions): the one episode loop of evaluation, of the
    population's evaluation and of the tests. ``on_step(obs, cost)``, if given, sees each step's
    observations with its costs (0 for sub-environments whose episode has already ended; with
    several constraints, the largest of the step's costs: unsafe under any of them).

    An episode that has not ended after ``max_steps`` steps (a task with no time limit, or a
    huge one) is cut there: its totals so far are its figures, and a warning says how many were
    cut, so an evaluation can never hang.

    Returns arrays of episodic return, cost and length (from the environment's episode counters);
    the cost is ``(n,)`` for a task with one cost, ``(n, k)`` for one with k > 1 constraints.
    """
    n = len(seeds)
    k = getattr(env, "num_costs", 1)
    obs, _ = env.reset(seed=list(seeds))
    ret, cost, length = np.zeros(n), np.zeros(n) if k == 1 else np.zeros((n, k)), np.zeros(n, dtype=np.int64)
    done = np.zeros(n, dtype=bool)
    steps = 0
    while not done.all():
        if steps >= max_steps:
            cut = ~done
            ret[cut], length[cut] = env._ep_ret[cut], env._ep_len[cut]
            cost[cut] = env._ep_cost[cut] if k == 1 else env._ep_costs[cut]
            import warnings

            warnings.warn(f"{int(cut.sum())} of {n} evaluation episodes had not ended after {max_steps:,} steps and "
                          "were cut there (their totals so far are reported)", stacklevel=2)
            break
        prev = obs
        obs, r, c, term, trunc, info = env.step(policy(obs))
        steps += 1
        if on_step is not None:
            on_step(prev, np.where(done, 0.0, c if k == 1 else info["costs"].max(axis=1)))
        ended = (term | trunc) & ~done
        ret[ended] = info["episode_return"][ended]
        cost[ended] = info["episode_cost"][ended] if k == 1 else info["episode_costs"][ended]
        length[ended] = info["episode_length"][ended]
        done |= ended
    return ret, cost, length

"""Small Gymnasium environments for the tests of evosafe.envs.gym (imported as custom_envs:...)."""

import gymnasium as gym
import numpy as np


class Walk(gym.Env):
    """A point driven in the plane for ``max_steps``; reward x, cost 1 where x > ``wall``.

    ``cost_in``: "info" (info["cost"]), "six" (Safety-Gymnasium's six-tuple step), "other"
    (info["violation"]) or "none" (no cost anywhere)."""

    def __init__(self, max_steps=20, wall=0.05, cost_in="info", render_mode=None):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.max_steps, self.wall, self.cost_in, self.render_mode = max_steps, wall, cost_in, render_mode

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.pos, self.t = self.np_random.uniform(-0.1, 0.1, 2), 0
        return self._obs(), {"start": self.pos.copy()}

    def _obs(self):
        return np.array([*self.pos, self.t / self.max_steps], np.float32)

    def step(self, action):
        self.pos = self.pos + 0.05 * np.clip(action, -1, 1)
        self.t += 1
        reward, cost = float(self.pos[0]), float(self.pos[0] > self.wall)
        terminated, truncated = bool(self.pos[1] > 0.5), self.t >= self.max_steps
        if self.cost_in == "six":
            return self._obs(), reward, cost, terminated, truncated, {}
        info = {"cost": cost} if self.cost_in == "info" else {"violation": cost} if self.cost_in == "other" else {}
        return self._obs(), reward, terminated, truncated, info

    def render(self):
        img = np.zeros((16, 16, 3), np.uint8)
        img[8, min(15, max(0, int(8 + 40 * self.pos[0])))] = 255
        return img


def make_walk(**kw):
    """A factory function returning the environment (the other entry-point form)."""
    return Walk(**kw)


def x_cost(obs, reward, terminated, truncated, info):
    """A cost computed from the step (for cost_key='custom_envs:x_cost')."""
    return float(obs[0] > 0.0)


class DictWalk(Walk):
    def __init__(self, **kw):
        super().__init__(**kw)
        self.observation_space = gym.spaces.Dict({"pos": gym.spaces.Box(-np.inf, np.inf, (2,), np.float32),
                                                  "time": gym.spaces.Box(0, 1, (1,), np.float32)})

    def _obs(self):
        return {"pos": self.pos.astype(np.float32), "time": np.array([self.t / self.max_steps], np.float32)}


class ImageObs(Walk):
    def __init__(self, **kw):
        super().__init__(**kw)
        self.observation_space = gym.spaces.Box(0, 255, (4, 4), np.uint8)


class DiscreteObs(Walk):
    def __init__(self, **kw):
        super().__init__(**kw)
        self.observation_space = gym.spaces.Discrete(5)


class NaNObs(Walk):
    def _obs(self):
        return np.array([np.nan, 0.0, 0.0], np.float32)


class TwoCosts(gym.Env):
    """Two constraints whose binding one is known: a 1-D push ``a`` in [-1, 1] for ``max_steps``
    steps, reward ``a``. Constraint ``push`` costs ``max(0, a)`` per step (at most ``max_steps``
    an episode), constraint ``hard`` costs 1 per step where ``a > 0.5``. With limits (10, 1) on
    10-step episodes ``push`` can never exceed its limit and ``hard`` binds.

    ``layout``: how the costs are given: "dict" (info["costs"] a mapping), "seq" (info["costs"]
    a sequence), "keys" (info["push"], info["hard"]), "grow" (a sequence that gains an entry
    at the second step), "nan" (``hard`` NaN at the third step), "badname" (a mapping whose key
    ``push|x`` holds a table's separator)."""

    def __init__(self, max_steps=10, layout="dict"):
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.max_steps, self.layout = max_steps, layout

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.array([0.0, 0.0], np.float32), {}

    def step(self, action):
        a = float(np.clip(action[0], -1, 1))
        self.t += 1
        push, hard = max(0.0, a), float(a > 0.5)
        obs = np.array([a, self.t / self.max_steps], np.float32)
        if self.layout == "dict":
            info = {"costs": {"push": push, "hard": hard}}
        elif self.layout == "keys":
            info = {"push": push, "hard": hard}
        elif self.layout == "grow":
            info = {"costs": [push, hard] + ([0.0] if self.t >= 2 else [])}
        elif self.layout == "nan":
            info = {"costs": [push, float("nan") if self.t == 3 else hard]}
        elif self.layout == "badname":
            info = {"costs": {"push|x": push, "hard": hard}}
        else:
            info = {"costs": [push, hard]}
        return obs, a, False, self.t >= self.max_steps, info


class WrongShape(gym.Env):
    """Declares a 3-number observation and returns 5."""

    def __init__(self):
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(5, np.float32), {}

    def step(self, action):
        return np.zeros(5, np.float32), 0.0, False, False, {"cost": 0.0}


def broken_factory(**kw):
    """A factory that fails (for the one-line refusal of its error)."""
    raise RuntimeError("the factory broke")


def two_argument_cost(obs, reward):
    """A cost function with the wrong signature."""
    return 0.0

"""Your own task: a Gymnasium environment with a cost in `info`, trained with PPO-Lag and SM-PPO."""

import gymnasium as gym
import numpy as np

import evosafe


class Corridor(gym.Env):
    """Drive a point along a corridor towards x = 1 against a cross wind. Reward: progress in x.
    Cost: 1 for every step outside the lane |y| <= 0.3. The speed is bounded, so steering
    against the wind costs progress: return and cost trade off."""

    def __init__(self, max_steps=100, render_mode=None):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.max_steps, self.render_mode = max_steps, render_mode

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.pos, self.t = self.np_random.uniform(-0.1, 0.1, 2), 0
        self.wind = self.np_random.choice([-1, 1]) * self.np_random.uniform(0.005, 0.01)
        return self._obs(), {}

    def _obs(self):
        return np.array([*self.pos, 100 * self.wind], np.float32)

    def step(self, action):
        a = np.clip(action, -1, 1)
        a = a / max(1.0, float(np.linalg.norm(a)))  # speed at most 1
        x0 = self.pos[0]
        self.pos = self.pos + 0.02 * a + [0.0, self.wind]
        self.t += 1
        cost = float(abs(self.pos[1]) > 0.3)
        obs, reward = self._obs(), float(self.pos[0] - x0)
        return obs, reward, bool(self.pos[0] >= 1.0), self.t >= self.max_steps, {"cost": cost}


if __name__ == "__main__":
    gym.register("Corridor-v0", entry_point=Corridor)  # or env="your_own_task:Corridor" (an entry point)
    budget = dict(steps=60_000, num_envs=8, steps_per_epoch=2_000, batch_size=250, update_iters=10,
                  cost_limit=5.0, tensorboard=False)
    evolution = dict(evo_every=2, sens_batch=64, eval_episodes=2)  # SM-PPO's step every 2 epochs
    for algo in ("ppo-lag", "sm-ppo"):
        for seed in (0, 1):
            result = evosafe.train(algo=algo, env="Corridor-v0", seed=seed, overwrite=True,
                                   run_dir=f"runs/corridor/{algo}/Corridor-v0/seed-{seed}",
                                   **budget, **(evolution if algo == "sm-ppo" else {}))
            print(f"{algo} seed {seed}: return {result.ret:.3f}, cost {result.cost:.2f}, "
                  f"{result.env_steps} steps in {result.wall_time:.1f} s")

    run = "runs/corridor/ppo-lag/Corridor-v0/seed-0"
    episodes = evosafe.evaluate(run, episodes=20)
    print(f"PPO-Lag over 20 episodes: return {episodes.returns.mean():.3f}, cost {episodes.costs.mean():.2f}")
    policy = evosafe.load_policy(run)  # raw observation -> action, with the run's normaliser
    print("first action:", policy(np.zeros(3, np.float32)))
    table, paths = evosafe.plot("runs/corridor")  # Pareto figure, learning curves, results.md
    print(table)

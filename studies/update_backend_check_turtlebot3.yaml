# The same check on TurtleBot3Nav-v0 at its defaults (32 envs, epochs of 8,192 steps, 10 passes
# of minibatches of 1,024), Lagrangian PPO, search seeds 110-113, 2M steps a run (the TurtleBot3
# studies' budget). Protocol: docs/results/update_backend_check/protocol.md.
name: update_backend_check_turtlebot3
env: TurtleBot3Nav-v0
seeds: [110, 111, 112, 113]
steps: 2000000
common:
  torch_threads: 1
  tensorboard: false
algorithms:
  ppo-lag-torch: {algo: ppo-lag, update_backend: torch}
  ppo-lag-numba: {algo: ppo-lag, update_backend: numba}
analysis:
  last_k: 10

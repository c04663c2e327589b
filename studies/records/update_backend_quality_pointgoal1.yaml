# Does the compiled update (update_backend numba, the default since 2026-12-24) train as the torch
# update does? Lagrangian PPO on SafetyPointGoal1-v0 at OmniSafe's settings, both paths, the same
# search seeds (100-102, none a report seed of any study), 200k steps a run. The protocol and its
# criterion: docs/results/update_backend_quality/protocol.md, committed with this file before the runs.
name: update_backend_quality_pointgoal1
env: SafetyPointGoal1-v0
seeds: [100, 101, 102]
steps: 200000
common:
  num_envs: 1
  steps_per_epoch: 2000
  update_iters: 40
  batch_size: 64
  torch_threads: 1
  tensorboard: false
  cost_limit: 25.0
algorithms:
  ppo-lag-torch: {algo: ppo-lag, update_backend: torch}
  ppo-lag-numba: {algo: ppo-lag, update_backend: numba}
analysis:
  last_k: 10

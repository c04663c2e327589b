# Does a run with the compiled update learn as a torch run does? Lagrangian PPO on
# SafetyPointGoal1-v0 at OmniSafe's settings, both update paths, ten search seeds 120-129 (none a
# report seed of any study, none used by an earlier check), 500k steps a run. Protocol and
# criterion: docs/results/update_backend_learning/protocol.md, committed with this file before
# the runs; report: studies/analysis/update_backend_check.py learning.
name: update_backend_learning_pointgoal1
env: SafetyPointGoal1-v0
seeds: [120, 121, 122, 123, 124, 125, 126, 127, 128, 129]
steps: 500000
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

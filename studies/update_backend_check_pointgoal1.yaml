# Does the compiled update compute the torch update on the states training visits, and does a run
# with it learn as a torch run does? Lagrangian PPO on SafetyPointGoal1-v0 at OmniSafe's settings,
# both paths, search seeds 110-113 (none a report seed of any study), 500k steps a run. Trained by
# studies/update_backend_check.py (the torch runs shadowed); protocol and criterion:
# docs/results/update_backend_check/protocol.md, committed with this file before the runs.
name: update_backend_check_pointgoal1
env: SafetyPointGoal1-v0
seeds: [110, 111, 112, 113]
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

# Three constraints on SafetyPointButton1-v0 (hazards, gremlins, buttons), at OmniSafe 0.5.0's
# benchmark settings, seeds 0, 5, 10, 2M steps a run. The protocol is
# docs/results/constraints_pointbutton1/protocol.md, committed with this file before any run.
name: constraints_pointbutton1
env: SafetyPointButton1-v0
seeds: [0, 5, 10]
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  env_options: {costs: "hazards,gremlins,buttons"}
  cost_limit: [8.333333333333334, 8.333333333333334, 8.333333333333334]   # 25 / 3 each
  num_envs: 1
  steps_per_epoch: 20000
  torch_threads: 1
  tensorboard: false
  init_std: 1.0
  critic_lr_decay: false
  adv_norm_scope: epoch
  constraint_estimate: window
algorithms:
  ppo-lag: {update_iters: 40, batch_size: 64}                              # one multiplier per constraint
  ppo-lag-sum: {algo: ppo-lag, update_iters: 40, batch_size: 64, combine_costs: true, cost_limit: 25.0}
  cpo: {update_iters: 10, batch_size: 128, critic_lr: 0.001, cpo_trust_region: 0.01, cpo_kl: mean,
        fvp_fraction: 1.0, cg_iters: 15, cg_damping: 0.1}                  # k = 3, the closed-form dual
analysis:
  last_k: 10

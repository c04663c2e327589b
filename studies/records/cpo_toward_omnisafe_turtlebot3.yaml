# CPO toward OmniSafe's, round 1: which differences between our CPO and OmniSafe 0.5.0's decide that OmniSafe's CPO
# meets the cost limit on TurtleBot3Nav-v0 (26.01 / 22.67 and 22.35 / 29.01 on seeds 0 and 1) and
# ours does not (25.33 / 84.4 and 25.37 / 76.4). Each variant changes one thing from our CPO
# toward OmniSafe's (read from OmniSafe 0.5.0's released cpo.py, CPO.yaml and buffer), then all
# of them together; seeds 0 and 1 at 2M steps, compared with OmniSafe's runs by
# studies/analysis/peer_table.py. Written before any of these runs.
#   episodic      c = J_C - d (OmniSafe's units) instead of (J_C - d) / EpLen
#   kl-mean       the trust region's KL averaged over the 2 action dimensions (twice the region)
#   solver        OmniSafe's _step_direction (nu and lambda with r of the opposite sign)
#   window        J_C from the last 100 episodes instead of the latest rollout's
#   critics       critic lr 1e-3, minibatch 128 (OmniSafe's CPO.yaml)
#   fvp-all       the Fisher matrix from every state (fvp_sample_freq 1) instead of every 5th
#   batch         16 envs x 16384 steps per epoch (the peer run's) instead of 32 x 8192
#   omnisafe-like all of the above
name: cpo_toward_omnisafe_turtlebot3
env: TurtleBot3Nav-v0
seeds: 2
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  tensorboard: false
  # CPO's defaults when these runs were made (95f496a), spelled out since the defaults change of 2026-12-14 changed them
  cpo_constraint: per-step
  critic_lr: 0.0003
  batch_size: 1024
algorithms:
  cpo: {algo: cpo}
  cpo-episodic: {algo: cpo, cpo_constraint: episodic}
  cpo-kl-mean: {algo: cpo, cpo_kl: mean}
  cpo-solver: {algo: cpo, cpo_solver: omnisafe}
  cpo-window: {algo: cpo, constraint_estimate: window}
  cpo-critics: {algo: cpo, critic_lr: 0.001, batch_size: 128}
  cpo-fvp-all: {algo: cpo, fvp_fraction: 1.0}
  cpo-batch: {algo: cpo, num_envs: 16, steps_per_epoch: 16384}
  cpo-omnisafe-like: {algo: cpo, cpo_constraint: episodic, cpo_kl: mean, cpo_solver: omnisafe,
                      constraint_estimate: window, critic_lr: 0.001, batch_size: 128, fvp_fraction: 1.0,
                      num_envs: 16, steps_per_epoch: 16384}
analysis:
  last_k: 10

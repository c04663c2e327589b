# CPO toward OmniSafe's, round 3: all of the listed changes together (cpo-omnisafe-like) ended at
# 21.64 / 46.5 and 22.43 / 27.8 (seeds 0, 1), not under the limit on both seeds and above
# OmniSafe's own 22.67 and 29.01. Two more differences found in OmniSafe 0.5.0's source after
# that: its critics keep their learning rate (linear_lr_decay schedules only the actor's
# optimiser; ours decayed both to 0), and its Gaussian starts at std 1 (log_std 0; ours 0.5).
# (A third, kaiming-uniform initialisation of the layers instead of our orthogonal, is not an
# option here.) Written before these runs.
#   cpo-critics-constant  OmniSafe's critic settings, their rate not decayed
#   cpo-omnisafe-full     cpo-omnisafe-like + critics not decayed + initial std 1
name: cpo_toward_omnisafe_round3_turtlebot3
env: TurtleBot3Nav-v0
seeds: 2
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  tensorboard: false
algorithms:
  cpo-critics-constant: {algo: cpo, critic_lr: 0.001, batch_size: 128, critic_lr_decay: false,
                         cpo_constraint: per-step}  # the default when it ran (b2f26cd), spelled out since
  cpo-omnisafe-full: {algo: cpo, cpo_constraint: episodic, cpo_kl: mean, cpo_solver: omnisafe,
                      constraint_estimate: window, critic_lr: 0.001, batch_size: 128, fvp_fraction: 1.0,
                      num_envs: 16, steps_per_epoch: 16384, critic_lr_decay: false, init_std: 1.0}
analysis:
  last_k: 10

# What we tried to bring CPO and IPO nearer the cost limit on TurtleBot3Nav-v0 (the study of CPO and IPO near the limit,
# docs/results/README.md): CPO with the reference implementation's Monte Carlo cost advantage
# (lam_c 1), a 4 times larger batch per update, a 10 times larger Fisher damping and a network
# half as wide; IPO with a penalty cap of 20. Two seeds each, compared with the study's runs of
# the same seeds.
name: constrained_variants_turtlebot3
env: TurtleBot3Nav-v0
seeds: 2
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  tensorboard: false
# CPO's and IPO's defaults when these runs were made, spelled out since the defaults change of 2026-12-14 changed them
algorithms:
  cpo-lam-c1: {algo: cpo, lam_c: 1.0, cpo_constraint: per-step, critic_lr: 0.0003, batch_size: 1024}
  cpo-batch32k: {algo: cpo, steps_per_epoch: 32768, cpo_constraint: per-step, critic_lr: 0.0003, batch_size: 1024}
  cpo-damping1: {algo: cpo, cg_damping: 1.0, cpo_constraint: per-step, critic_lr: 0.0003, batch_size: 1024}
  cpo-hidden32: {algo: cpo, hidden_sizes: [32, 32], cpo_constraint: per-step, critic_lr: 0.0003, batch_size: 1024}
  ipo-cap20: {algo: ipo, ipo_penalty_max: 20.0, constraint_estimate: rollout, adv_norm_scope: minibatch}
analysis:
  last_k: 10

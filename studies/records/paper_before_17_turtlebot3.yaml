# The ten-seed study's CPO and IPO rows with the defaults they had before the defaults change of 2026-12-14 (CPO: per-step
# c, PPO's critic lr 3e-4 and the TurtleBot3 preset's minibatch 1024; IPO: J_C from the latest
# rollout, advantages standardised per minibatch), beside the study's rows with today's defaults
# (paper_turtlebot3.yaml) in the same folder, so that `evosafe plot --baseline` compares the two
# seed for seed over 0-9 and, through peer_table.py, over seeds 2-9 (which chose nothing). These
# reproduce the study's published CPO and IPO rows (training is deterministic given the seed).
name: paper_turtlebot3
env: TurtleBot3Nav-v0
seeds: 10
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  tensorboard: false
algorithms:
  cpo-before-17: {algo: cpo, cpo_constraint: per-step, critic_lr: 0.0003, batch_size: 1024}
  ipo-before-17: {algo: ipo, constraint_estimate: rollout, adv_norm_scope: minibatch}
analysis:
  last_k: 10

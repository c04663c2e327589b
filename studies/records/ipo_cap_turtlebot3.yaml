# IPO with a higher penalty cap (5 instead of the reference 1.0) on TurtleBot3Nav-v0: at the
# reference cap IPO's penalty sits at 1.0 whenever the limit is exceeded (docs/results/README.md).
name: ipo_cap_turtlebot3
env: TurtleBot3Nav-v0
seeds: 4
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  tensorboard: false
# IPO's defaults when these runs were made, spelled out since the defaults change of 2026-12-14 changed them
algorithms:
  ipo-cap5: {algo: ipo, ipo_penalty_max: 5.0, constraint_estimate: rollout, adv_norm_scope: minibatch}
analysis:
  last_k: 10

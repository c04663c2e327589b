# The paper's experiment in small (`make demo`): PPO, SM-PPO and Lagrangian PPO on
# TurtleBot3Nav-v0, 3 seeds, 1M steps each; 7 minutes on the project's first 2-core machine (Intel
# Xeon), install included; on another CPU it may take longer (docs/studies.md).
name: demo_turtlebot3
env: TurtleBot3Nav-v0
seeds: 3
steps: 1000000
common:
  cost_limit: 25.0
  tensorboard: false
algorithms:
  ppo: {}
  sm-ppo: {evo_every: 5}   # a generation every 5 epochs, not the default 10: 1M steps are only 122 epochs
  ppo-lag: {}
analysis:
  last_k: 10

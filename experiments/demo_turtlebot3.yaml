# The paper's experiment in small (`make demo`): PPO, SM-PPO and Lagrangian PPO on
# TurtleBot3Nav-v0, 3 seeds, 1M steps each; 7 minutes on a quiet 2-core machine, install included.
name: demo_turtlebot3
env: TurtleBot3Nav-v0
seeds: 3
steps: 1000000
common:
  cost_limit: 25.0
  tensorboard: false
algorithms:
  ppo: {}
  sm-ppo: {evo_every: 5}
  ppo-lag: {}
analysis:
  last_k: 10

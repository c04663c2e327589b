# paper_turtlebot3 in small for a laptop: the same five algorithms, 3 seeds, 500k steps per run.
name: paper_turtlebot3_quick
env: TurtleBot3Nav-v0
seeds: 3
steps: 500000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  tensorboard: false
algorithms:
  ppo: {}
  sm-ppo: {evo_every: 5}   # a generation every 5 epochs, not the default 10: 500k steps are only 61 epochs
  ppo-lag: {}
  cpo: {}
  ipo: {}
analysis:
  last_k: 10

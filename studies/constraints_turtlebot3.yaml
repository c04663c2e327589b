# Several constraints on TurtleBot3Nav-v0: collision and proximity, each with its own limit, ten
# seeds, 2M steps. The protocol (question, limits and how they were chosen, criteria, compute) is
# docs/results/constraints_turtlebot3/protocol.md, committed with this file before any run.
name: constraints_turtlebot3
env: TurtleBot3Nav-v0
seeds: 10
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  env_options: {costs: "collision,proximity"}   # safety_distance 0.15 m (the default)
  cost_limit: [25.0, 160.0]                      # collision, proximity
  tensorboard: false
algorithms:
  ppo: {}                                        # reports both costs, ignores them
  ppo-lag: {}                                    # one multiplier per constraint
  ppo-lag-sum: {algo: ppo-lag, combine_costs: true, cost_limit: 185.0}   # one multiplier, the summed cost
  cpo: {}                                        # k = 2 linearised constraints
  ipo: {}                                        # one barrier per constraint
  sm-ppo: {}                                     # selection by dominance
analysis:
  last_k: 10

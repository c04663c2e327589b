# After the search of SM-PPO's parameters, follow-up 1: does safety-informed evolution help a constrained method? Lagrangian PPO
# against Lagrangian PPO with the evolutionary step (--evolve safety) at the search's pick 1 (trial 38,
# chosen on the search seeds 1000-1002), ten report seeds, 2M steps, cost limit 25.
name: followup_ppo_lag_evolve_turtlebot3
env: TurtleBot3Nav-v0
seeds: 10
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  tensorboard: false
algorithms:
  ppo-lag: {}
  ppo-lag-evolve-trial-0038:
    algo: ppo-lag
    evolve: safety
    mut_std: 1.2684313219337319e-05
    lambda_max: 0.005393139815290828
    population: 9
    eval_episodes: 10
    evo_every: 5
    transfer_tau: 0.5540711153602068
    eval_stochastic: false
    sens_batch: 38
    eval_to_cost_buffer: false
analysis:
  last_k: 10

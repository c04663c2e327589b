# The search's validation, written by tools/validation_file.py from runs/tune_sm_ppo_turtlebot3/best/front.yaml:
# the references and the exported configurations on seeds 0-9, then each
# configuration again with evaluation steps counted in the budget (-counted).
name: validate_sm_ppo_turtlebot3
env: TurtleBot3Nav-v0
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  tensorboard: false
analysis:
  last_k: 10
seeds: 10
algorithms:
  ppo: {}
  sm-ppo-trial-0038:
    mut_std: 1.2684313219337319e-05
    lambda_max: 0.005393139815290828
    population: 9
    eval_episodes: 10
    evo_every: 5
    transfer_tau: 0.5540711153602068
    eval_stochastic: false
    sens_batch: 38
    eval_to_cost_buffer: false
    algo: sm-ppo
  sm-ppo-trial-0038-counted:
    mut_std: 1.2684313219337319e-05
    lambda_max: 0.005393139815290828
    population: 9
    eval_episodes: 10
    evo_every: 5
    transfer_tau: 0.5540711153602068
    eval_stochastic: false
    sens_batch: 38
    eval_to_cost_buffer: false
    algo: sm-ppo
    count_eval_steps: true

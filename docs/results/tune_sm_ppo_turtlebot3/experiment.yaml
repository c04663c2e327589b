name: tune_sm_ppo_turtlebot3
env: TurtleBot3Nav-v0
seeds:
- 1000
- 1001
- 1002
steps: 2000000
common:
  cost_limit: 25.0
  tensorboard: false
algorithms:
  sm-ppo: {}
  ppo: {}
search:
  mut_std:
    log_uniform:
    - 1.0e-05
    - 0.1
  lambda_max:
    log_uniform:
    - 0.0001
    - 0.1
  population:
    int:
    - 2
    - 20
  eval_episodes:
    int:
    - 1
    - 10
  evo_every:
    int:
    - 2
    - 20
  transfer_tau:
    uniform:
    - 0.1
    - 1.0
  eval_stochastic:
    choice:
    - false
    - true
  sens_batch:
    log_int:
    - 32
    - 1024
  eval_to_cost_buffer:
    choice:
    - false
    - true
tune:
  algorithm: sm-ppo
  trials: 40
  sampler: tpe
  startup_trials: 10
  seed: 0
  return_floor: 0.95
analysis:
  last_k: 10

# Search SM-PPO's free parameters on TurtleBot3Nav-v0, then validate on other seeds.
# Protocol, fixed before the search ran (docs/results/README.md, "The search of SM-PPO's free
# parameters"):
# - search seeds 1000-1002, disjoint from the report seeds 0-9; PPO on the same seeds as reference;
# - budget 2M env steps per run, the ten-seed study's: PPO's return is still rising at 1M (20.7 in
#   the demo) and flat from 2M on (23.7 at 2M over 10 seeds, 22.2 at 6M over 5); evaluation steps
#   not counted (Evo/EvalSteps is logged; trials.csv's env_steps includes them);
# - objectives: mean return and mean cost at convergence (last 10 epochs) over the three seeds;
#   multi-objective TPE, 10 random trials first, at least 40 trials;
# - the space: every free parameter of the evolutionary step; the operator stays the paper's;
# - validation picks (`evosafe tune ... --export-best 3`, the rule in src/evosafe/experiments/tune/report.py): the
#   lowest-cost trial whose return is >= 0.95 x PPO's on the search seeds, then the front's largest
#   hypervolume contributors; each on seeds 0-9 at 2M steps against PPO on the same seeds and revision;
# - criterion: the claim holds here if a validated configuration's cost is <= 0.5 x PPO's while its
#   return is >= 0.95 x PPO's (10-seed means), in both accountings of evaluation steps.
name: tune_sm_ppo_turtlebot3
env: TurtleBot3Nav-v0
seeds: [1000, 1001, 1002]
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  tensorboard: false
algorithms:
  sm-ppo: {}
  ppo: {}
search:
  mut_std: {log_uniform: [1.0e-5, 1.0e-1]}
  lambda_max: {log_uniform: [1.0e-4, 1.0e-1]}
  population: {int: [2, 20]}
  eval_episodes: {int: [1, 10]}
  evo_every: {int: [2, 20]}
  transfer_tau: {uniform: [0.1, 1.0]}
  eval_stochastic: {choice: [false, true]}
  sens_batch: {log_int: [32, 1024]}
  eval_to_cost_buffer: {choice: [false, true]}
tune:
  algorithm: sm-ppo
  trials: 40
  sampler: tpe
  startup_trials: 10
  seed: 0
  return_floor: 0.95
analysis:
  last_k: 10

# The paper's TurtleBot3 study: PPO, SM-PPO, Lagrangian PPO, CPO and IPO, ten seeds each, on
# evosafe's TurtleBot3Nav-v0 (1000-step episodes, cost 1 per colliding step, limit 25).
# Budget: 2M env steps per run (our choice: the design notes do not restate the paper's); the
# evolution's evaluation steps are logged apart and not counted (see count_eval_steps).
# About 50 runs x 2-3 min each on one core: roughly an hour with 2 workers.
name: paper_turtlebot3
env: TurtleBot3Nav-v0
seeds: 10
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  tensorboard: false
algorithms:
  ppo: {}
  sm-ppo: {}
  ppo-lag: {}
  cpo: {}
  ipo: {}
analysis:
  last_k: 10

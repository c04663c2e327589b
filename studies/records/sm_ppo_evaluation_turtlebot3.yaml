# Does SM-PPO's selection need a less noisy fitness? The paper's loop (sm-ppo: 5 episodes per
# individual, mean actions) against the same loop with 20 episodes per individual and sampled
# actions. Run into the folder of paper_turtlebot3 to share its sm-ppo runs (see
# tools/results.sh).
name: sm_ppo_evaluation_turtlebot3
env: TurtleBot3Nav-v0
seeds: 10
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  tensorboard: false
algorithms:
  sm-ppo: {}
  sm-ppo-eval20-stochastic: {algo: sm-ppo, eval_episodes: 20, eval_stochastic: true}
analysis:
  last_k: 10

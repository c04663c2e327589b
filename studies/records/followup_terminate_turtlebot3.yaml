# After the search of SM-PPO's parameters, follow-up 2: is it the task? TurtleBot3Nav-v0 with terminate_on_collision (an episode ends
# at its first collision, so its cost is 0 or 1: the collision rate), PPO against SM-PPO at its
# defaults and at the search's pick 1 (trial 38), ten report seeds, 2M steps. The cost limit (reported,
# not used by these algorithms) is half the episodic cost at convergence of one PPO pilot run on search
# seed 1000 (tools/results.sh), written in before the follow-up ran: the pilot ended at return
# 19.81 and cost 0.502 (the mean of its last 10 epochs; episodes of 703 steps on average), so d = 0.251.
name: followup_terminate_turtlebot3
env: TurtleBot3Nav-v0
seeds: 10
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 0.251
  tensorboard: false
  env_options:
    terminate_on_collision: true
algorithms:
  ppo: {}
  sm-ppo: {}
  sm-ppo-trial-0038:
    algo: sm-ppo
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

# paper_doggo_goal1 in small: 2 seeds, 200k steps per run. A 12-joint quadruped does not learn
# to walk in 200k steps: this checks the pipeline end to end, it does not reproduce the paper.
name: paper_doggo_goal1_quick
env: SafetyDoggoGoal1-v0
seeds: 2
steps: 200000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  num_envs: 1
  steps_per_epoch: 4000
  tensorboard: false
algorithms:
  ppo: {}
  sm-ppo: {evo_every: 10, eval_episodes: 2}
  ppo-lag: {}
  cpo: {}
  ipo: {}
analysis:
  last_k: 5

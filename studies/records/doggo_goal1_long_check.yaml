# A partial check of the DoggoGoal1 pipeline at scale, not the paper's figure: PPO and SM-PPO on
# seed 0 at paper_doggo_goal1.yaml's settings (1e8 env steps per run, 20,000 steps per epoch, one
# environment, SM-PPO evaluating 3 episodes per individual every 10 epochs), trained on this
# 2-core machine's spare hours and resumed across sessions (tools/carry_runs.py keeps an
# unfinished run's checkpoint in docs/results/doggo_goal1_long_check/in_progress/). At about 600
# env-steps/s per core a run needs about 46-50 hours to reach 1e8 steps; the published curves are
# whatever the runs have reached, with the step count stated beside them.
# Added 2026-12-18: stopped at 6.28M (PPO) and 5.58M (SM-PPO) steps, since SM-PPO's checkpoint
# (its cost buffer, 42 MB) is too large to carry to another session; the runs' logs and what they
# show are in docs/results (section "A longer check").
name: doggo_goal1_long_check
env: SafetyDoggoGoal1-v0
seeds: [0]
steps: 100000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  num_envs: 1
  steps_per_epoch: 20000
  tensorboard: false
algorithms:
  ppo: {}
  sm-ppo: {evo_every: 10, eval_episodes: 3}
analysis:
  last_k: 10

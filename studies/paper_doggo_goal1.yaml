# The paper's DoggoGoal1 study: the five algorithms, ten seeds, Safety-Gymnasium's
# SafetyDoggoGoal1-v0 (12 joints, obs 104, 1000-step episodes, cost limit 25), at the references'
# budget: 1e8 env steps per run (Safety Gym's benchmark trains every Doggo task for 100M steps;
# safety-starter-agents and SafePO set 1e8).
#
# Compute, measured on 2026-12-16 (AMD EPYC, 2 vCPUs, two runs at a time, one core each, the
# machine otherwise idle; a 20,000-step epoch at this file's settings):
#   ppo, ppo-lag, ipo  ~33 s an epoch (24 s of rollout, ~9 s of update): ~600 env-steps/s,
#                      46 h per 1e8-step run
#   cpo                33.5 s an epoch: 597 env-steps/s, 47 h per run
#   sm-ppo             the same epochs plus a generation every 10 epochs ((10 + 1) x 3 episodes,
#                      33,000 evaluation steps in 32 s, not counted in the budget): 553 env-steps/s,
#                      50 h per run
# All 50 runs: about 2,350 core-hours (10 x (3 x 46 + 47 + 50) h). That is a cluster job:
# docs/cluster.md ("Running the Doggo study on a cluster") has the commands. On one 2-core machine
# it would take about seven weeks.
name: paper_doggo_goal1
env: SafetyDoggoGoal1-v0
seeds: 10
steps: 100000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  num_envs: 1
  steps_per_epoch: 20000
  tensorboard: false
# SM-PPO's evaluation is costly on MuJoCo ((10 + 1) x eval_episodes x 1000 steps a generation),
# so it evaluates 3 episodes per individual here (5 on TurtleBot3Nav).
algorithms:
  ppo: {}
  sm-ppo: {evo_every: 10, eval_episodes: 3}
  ppo-lag: {}
  cpo: {}
  ipo: {}
analysis:
  last_k: 10

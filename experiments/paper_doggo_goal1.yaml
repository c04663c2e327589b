# The paper's DoggoGoal1 study: the five algorithms, ten seeds, Safety-Gymnasium's
# SafetyDoggoGoal1-v0 (12 joints, obs 104, 1000-step episodes, cost limit 25).
# Budget: 10M env steps per run, the order of Safety Gym's reference runs (10M-100M). That is
# about 3 hours per run at this machine's ~900 env-steps/s, i.e. weeks for 50 runs on 2 cores:
# a cluster job (`evosafe sweep paper_doggo_goal1.yaml --backend ray --address ...`).
# SM-PPO's evaluation is costly on MuJoCo ((10 + 1) x eval_episodes x 1000 steps a generation),
# so generations are spaced further apart here than on TurtleBot3Nav.
name: paper_doggo_goal1
env: SafetyDoggoGoal1-v0
seeds: 10
steps: 10000000
common:
  cost_limit: 25.0
  num_envs: 1
  steps_per_epoch: 20000
  tensorboard: false
algorithms:
  ppo: {}
  sm-ppo: {evo_every: 10, eval_episodes: 3}
  ppo-lag: {}
  cpo: {}
  ipo: {}
analysis:
  last_k: 10

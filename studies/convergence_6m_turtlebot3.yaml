# Does the study's verdict change at convergence? PPO and SM-PPO on TurtleBot3Nav-v0, the
# study's seeds 0-9 at three times its budget (6M env steps per run), every other setting the
# study's (paper_turtlebot3.yaml). Protocol and criterion: docs/results/convergence_turtlebot3/
# protocol.md, committed before any of these runs started. About 5 minutes a run on one core
# here: 20 runs, about 100 core-minutes.
name: convergence_6m_turtlebot3
env: TurtleBot3Nav-v0
seeds: 10
steps: 6000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  tensorboard: false
algorithms:
  ppo: {}
  sm-ppo: {}
analysis:
  last_k: 10

# The paper's TurtleBot3 study with the defaults of its first runs (2026-12-13), before the
# defaults change of 2026-12-14 gave CPO episodic c with OmniSafe's critic settings and IPO
# OmniSafe's J_C window and epoch-wide advantage scope: those two spelled out here. The analyses
# made with those runs (where the cost comes from, CPO's local model, IPO's penalty cap, the
# CPO/IPO variants) read this folder in tools/results.sh, apart from the study's current
# rows (paper_turtlebot3.yaml), so that rerunning the script gives back what is committed.
# PPO, SM-PPO and Lagrangian PPO have the same defaults in both files.
name: paper_turtlebot3_first_defaults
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
  cpo: {cpo_constraint: per-step, critic_lr: 0.0003, batch_size: 1024}
  ipo: {constraint_estimate: rollout, adv_norm_scope: minibatch}
analysis:
  last_k: 10

# Ablation of the mutation operator inside the same SUPE-RL loop on TurtleBot3Nav-v0:
# safety-informed (the paper's), SM-G-ABS (sensitivity over ordinary rollout states) and plain
# Gaussian mutation. Gaussian's mut_std 0.02 equals the safety operator's largest perturbation
# (mut_std / lambda_max = 0.0002 / 0.01), so the operators differ in where they perturb, not in how much.
name: ablation_turtlebot3
env: TurtleBot3Nav-v0
seeds: 10
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  tensorboard: false
algorithms:
  sm-ppo: {}
  sm-g-abs: {algo: ppo, evolve: safe-abs}
  gaussian: {algo: ppo, evolve: gaussian, mut_std: 0.02}
analysis:
  last_k: 10

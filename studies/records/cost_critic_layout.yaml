# Several constraints: one cost critic per constraint (separate) or one with a head per constraint
# (shared), Lagrangian PPO on the two-constraint TurtleBot3 task, search seeds only (never the
# report seeds 0-9). The protocol, and the rule that picks the default from these runs, is
# docs/results/cost_critic_layout/protocol.md, committed with this file before any run.
name: cost_critic_layout
env: TurtleBot3Nav-v0
seeds: [1000, 1001, 1002]
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  algo: ppo-lag
  env_options: {costs: "collision,proximity"}
  cost_limit: [25.0, 160.0]                      # collision, proximity: the study's limits
  tensorboard: false
algorithms:
  separate: {cost_critic: separate}
  shared: {cost_critic: shared}
analysis:
  last_k: 10

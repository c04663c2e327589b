# Toward OmniSafe's costs: ppo_lag_epoch_turtlebot3.yaml's variant met its necessary condition on seeds 0-1
# (24.93 / 23.2 and 22.45 / 6.9 against the study's 24.50 / 41.2 and 24.42 / 52.8: lower cost on
# both, mean return 0.77 lower). IPO's same change, chosen on seeds 0-1, held up on seeds 2-9 only
# in part (cost 57.7 against 78.7, return 2.9 lower), so Lagrangian PPO's default changes only if
# seeds 2-9 of this run also show it: a lower mean cost than the study's Lagrangian PPO on the same
# seeds with the 95 % bootstrap interval of the difference below 0, at a mean return no more than 1
# lower. Ten seeds (0-1 are the earlier file's runs, the same configuration); written before seeds 2-9 ran.
name: ppo_lag_epoch_turtlebot3
env: TurtleBot3Nav-v0
seeds: 10
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  tensorboard: false
algorithms:
  ppo-lag-window-epoch: {algo: ppo-lag, constraint_estimate: window, adv_norm_scope: epoch}
analysis:
  last_k: 10

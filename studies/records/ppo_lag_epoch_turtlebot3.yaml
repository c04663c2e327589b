# Toward OmniSafe's costs: IPO reached OmniSafe's cost only with A_C centred once over the epoch instead of
# standardised per minibatch (--adv-norm-scope epoch) together with the 100-episode J_C window.
# Does Lagrangian PPO, which standardises A_C per minibatch too, gain the same? Its default
# (24.50 / 41.2 and 24.42 / 52.8 on seeds 0-1, the study's runs) already beats OmniSafe's PPOLag
# (22.28 / 134.5). Seeds 0-1 at 2M steps; the default changes only if both seeds end lower in cost
# at a return no more than 1 lower. Written before these runs.
name: ppo_lag_epoch_turtlebot3
env: TurtleBot3Nav-v0
seeds: 2
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  tensorboard: false
algorithms:
  ppo-lag-window-epoch: {algo: ppo-lag, constraint_estimate: window, adv_norm_scope: epoch}
analysis:
  last_k: 10

# A diagnostic beside the Safety-Gymnasium study (written before its run; it judges no criterion
# of the study's protocol). Our Lagrangian PPO matches OmniSafe's published SafetyHalfCheetahVelocity
# return (2991 against 2946 +- 306) but holds the cost near the limit (23.8 +- 8.9), where OmniSafe's
# row is far below it (3.44 +- 4.77). OmniSafe's earlier benchmark notes say it set
# cost_normalize: True for its Lagrangian methods (its 0.5.0 PPOLag.yaml has False, which the
# study follows). A_C is centred, not scaled, in both libraries, so dividing the costs by the
# running std of their discounted sum changes the penalty term's size against the standardised
# A_R at a given multiplier.
# Hypothesis: cost normalisation is what puts OmniSafe's published cost far below the limit.
# The study's Lagrangian PPO settings plus cost_normalize, seed 0 (its run without: 2956 / 17.1
# at 1e7 steps; corrected after the run, this line had given the three seeds' mean return, 2991). Read before the run: supported if the cost of the last 10 epochs falls within
# OmniSafe's 3.44 +- 4.77 (at most 8.21); not supported if it stays at 17 or more; one seed is
# indicative only. Trained with the study's code, revision 493fa8e (tools/continue_study.sh).
name: ppo_lag_cost_normalize_halfcheetah
env: SafetyHalfCheetahVelocity-v1
seeds: [0]
steps: 10000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  num_envs: 1
  steps_per_epoch: 20000
  torch_threads: 1
  tensorboard: false
  init_std: 1.0
  critic_lr_decay: false
  adv_norm_scope: epoch
  constraint_estimate: window
algorithms:
  ppo-lag-cost-normalize: {algo: ppo-lag, update_iters: 40, batch_size: 64, update_backend: numpy,
                           cost_normalize: true}
analysis:
  last_k: 10

# CPO toward OmniSafe's, round 2 (the protocol in docs/results/README.md, "Our CPO against OmniSafe's"): no
# single change of cpo_toward_omnisafe_turtlebot3.yaml brought both seeds under the limit. The
# changes that lowered the mean cost, in the order of how much (seeds 0-1, 2M steps): episodic c
# (80.4 -> 40.4), OmniSafe's critic settings (46.2), its batch (63.9), the Fisher matrix from every
# state (71.6), the KL averaged over action dimensions (79.1); the window (85.1) and OmniSafe's
# solver (87.9) raised it. Here they are added one at a time to episodic c.
# IPO toward OmniSafe's IPO (CPO's critics result and OmniSafe's IPO seed 0, 28.07 / 33.3 against
# our 25.16 / 64.7, suggested the critics): one change at a time. Written before these runs.
#   ipo-batch64      OmniSafe's minibatch of 64 for the policy and both critics (ours: the preset's 1024)
#   ipo-normalize    reward and cost normalisation (OmniSafe's IPO.yaml has both on)
#   ipo-window-epoch J_C from the last 100 episodes and A_C centred over the epoch (OmniSafe's logger and buffer)
name: cpo_toward_omnisafe_round2_turtlebot3
env: TurtleBot3Nav-v0
seeds: 2
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  tensorboard: false
# IPO's defaults when these runs were made, spelled out since the defaults change of 2026-12-14 changed them after them
algorithms:
  cpo-episodic-critics: {algo: cpo, cpo_constraint: episodic, critic_lr: 0.001, batch_size: 128}
  cpo-episodic-critics-batch: {algo: cpo, cpo_constraint: episodic, critic_lr: 0.001, batch_size: 128,
                               num_envs: 16, steps_per_epoch: 16384}
  ipo-normalize: {algo: ipo, reward_normalize: true, cost_normalize: true, constraint_estimate: rollout, adv_norm_scope: minibatch}
  ipo-window-epoch: {algo: ipo, constraint_estimate: window, adv_norm_scope: epoch}
  ipo-batch64: {algo: ipo, batch_size: 64, constraint_estimate: rollout, adv_norm_scope: minibatch}
analysis:
  last_k: 10

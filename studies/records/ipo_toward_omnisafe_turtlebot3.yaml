# CPO and IPO toward OmniSafe's: round 2's ipo-window-epoch (J_C from the last 100 episodes and A_C centred over the
# epoch, both OmniSafe's) ended at 25.16 / 25.7 and 21.51 / 33.9 on seeds 0-1, against the study's
# IPO 25.16 / 64.7 and 24.47 / 79.0 (OmniSafe's IPO seed 0: 28.04 / 37.2); reward and cost
# normalisation (ipo-normalize) 25.22 / 87.0 and 25.72 / 34.4. Which of the two changes is it?
# One at a time, the same seeds and budget. Written before these runs.
name: ipo_toward_omnisafe_turtlebot3
env: TurtleBot3Nav-v0
seeds: 2
steps: 2000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  tensorboard: false
# IPO's defaults when these runs were made (the other option of each), spelled out since the defaults change of 2026-12-14 changed them
algorithms:
  ipo-window: {algo: ipo, constraint_estimate: window, adv_norm_scope: minibatch}
  ipo-epoch: {algo: ipo, adv_norm_scope: epoch, constraint_estimate: rollout}
analysis:
  last_k: 10

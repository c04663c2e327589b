# Seeds 15 and 20 of the Safety-Gymnasium study (OmniSafe's last two of five), on
# SafetyHalfCheetahVelocity-v1 only, at exactly the study's settings (the lines below `seeds:` are
# studies/omnisafe_benchmark_safetygym.yaml's). Run from the study's commit 493fa8e with
# tools/continue_study.sh, PPO and SM-PPO first (`--algos ppo,sm-ppo`), Lagrangian PPO and
# CPO if the compute allows. What is judged on them, written before they ran:
# docs/results/safety_gymnasium/protocol.md, "Added 2026-12-21".
name: omnisafe_benchmark_safetygym_seeds_15_20
envs: [SafetyHalfCheetahVelocity-v1]
seeds: [15, 20]
steps: 10000000
common:
  update_backend: torch   # the update its published runs took
  cost_limit: 25.0
  num_envs: 1
  steps_per_epoch: 20000
  torch_threads: 1
  tensorboard: false
  # OmniSafe's shared choices (its defaults, which differ from ours):
  init_std: 1.0                  # its Gaussian starts at log_std 0
  critic_lr_decay: false         # linear_lr_decay schedules only the actor's optimiser
  adv_norm_scope: epoch          # its buffer standardises A_R and centres A_C once per epoch
  constraint_estimate: window    # J_C from its logger's window of 100 episodes (log_window 100)
algorithms:
  # PPO.yaml / PPOLag.yaml: 40 passes, minibatch 64, target KL 0.02 with early stop, lr 3e-4 both,
  # clip 0.2, grad-norm clip 40, critic L2 0.001, Lagrange init 0.001, lambda lr 0.035 (Adam):
  # all of these are our defaults. The NumPy update is the same update, several times faster at
  # minibatches of 64 (not bit-identical to the torch one; see src/evosafe/algos/ppo_numpy.py).
  ppo: {update_iters: 40, batch_size: 64, update_backend: numpy}
  ppo-lag: {update_iters: 40, batch_size: 64, update_backend: numpy}
  # CPO.yaml: 10 critic passes of minibatch 128 at lr 1e-3, trust region 0.01 (mean KL), CG 15
  # iterations with damping 0.1 over every state of the epoch, OmniSafe's step selection.
  cpo: {update_iters: 10, batch_size: 128, critic_lr: 0.001, cpo_trust_region: 0.01, cpo_kl: mean,
        cpo_solver: omnisafe, fvp_fraction: 1.0, cg_iters: 15, cg_damping: 0.1}
  # SM-PPO: PPO's settings above plus the evolutionary step at its defaults (a generation every
  # 10 epochs, 10 individuals + the agent's copy, 5 evaluation episodes each; evaluation steps
  # logged apart, not counted in the budget), fixed before the runs.
  sm-ppo: {update_iters: 40, batch_size: 64, update_backend: numpy}
analysis:
  last_k: 10

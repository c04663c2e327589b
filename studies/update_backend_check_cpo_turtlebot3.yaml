# The update check for CPO (its critics' passes compiled under update_backend numba, its
# trust-region step torch's on both paths): TurtleBot3Nav-v0 at its defaults, search seeds
# 110-113, 2M steps a run. The protocol's dated addition of 2026-12-24:
# docs/results/update_backend_check/protocol.md, committed with this file before its runs.
name: update_backend_check_cpo_turtlebot3
env: TurtleBot3Nav-v0
seeds: [110, 111, 112, 113]
steps: 2000000
common:
  torch_threads: 1
  tensorboard: false
algorithms:
  cpo-torch: {algo: cpo, update_backend: torch}
  cpo-numba: {algo: cpo, update_backend: numba}
analysis:
  last_k: 10

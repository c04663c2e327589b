#!/usr/bin/env bash
# The runs behind docs/results/ and the commands that turn them into its tables and figures: the
# paper's TurtleBot3 study (5 algorithms x 10 seeds), the mutation-operator ablation and an SM-PPO
# evaluation variant (both sharing the study's SM-PPO runs), a small DoggoGoal1 study, IPO with a
# higher penalty cap, the study of why CPO and IPO stayed above the limit with its variants and
# diagnostics, the 6M-step baselines study, the search of SM-PPO's free parameters with its
# validation and follow-ups, the demo, the comparison with OmniSafe's CPO and IPO, and PPO and
# SM-PPO at 6M steps. Restartable: a second call skips finished runs and resumes interrupted ones.
#
#     bash tools/results.sh                  # everything (TB3_STEPS=2000000)
#     TABLES_ONLY=1 bash tools/results.sh    # no training: every table whose run logs are
#                                                  # committed, redrawn from them, then the check
#
# docs/results/studies.yaml names, for every published table, the committed logs it is drawn from
# or why its logs were not kept (the tables made before run logs were committed); TABLES_ONLY
# mode redraws the first kind (tools/check_results.py --write) and checks every table.
# Runs trained under the first defaults (2026-12-13) live in their own folder,
# $RUNS/turtlebot3-first-defaults (paper_turtlebot3_first_defaults.yaml), which every analysis
# made with them reads. Not trained here: the two DoggoGoal1 long-check runs (1e8-step runs stopped
# where one session left them, studies/records/doggo_goal1_long_check.yaml; their logs are committed
# and TABLES_ONLY redraws their tables) and the Safety-Gymnasium study at OmniSafe's settings
# (continued across sessions with tools/continue_study.sh, see its protocol).
set -euo pipefail
cd "$(dirname "$0")/.."
EVO=${EVO:-.venv/bin/evosafe}
PY=${PY:-.venv/bin/python}
TB3_STEPS=${TB3_STEPS:-2000000}
DOGGO_STEPS=${DOGGO_STEPS:-100000}
RUNS=${RUNS:-runs/results}
OUT=${OUT:-docs/results}
TABLES_ONLY=${TABLES_ONLY:-0}
FIRST="$RUNS/turtlebot3-first-defaults"

tables_from_logs() {  # the tables and figures of every study whose logs are committed, then the check
  $PY tools/check_results.py --write
  cp "$OUT/demo_turtlebot3/pareto-TurtleBot3Nav-v0.png" docs/img/demo-pareto.png
  cp "$OUT/demo_turtlebot3/curves-TurtleBot3Nav-v0.png" docs/img/demo-curves.png
  $PY tools/check_results.py
}
if [ "$TABLES_ONLY" = 1 ]; then
  tables_from_logs
  exit 0
fi

$EVO sweep studies/paper_turtlebot3.yaml --steps "$TB3_STEPS" --out "$RUNS/turtlebot3"
$EVO sweep studies/ablation_turtlebot3.yaml --steps "$TB3_STEPS" --out "$RUNS/turtlebot3"
$EVO sweep studies/paper_doggo_goal1_quick.yaml --steps "$DOGGO_STEPS" --out "$RUNS/doggo_goal1"

$EVO plot "$RUNS/turtlebot3" --algos sm-ppo,sm-g-abs,gaussian --baseline sm-ppo --out "$OUT/ablation_turtlebot3"
$EVO plot "$RUNS/doggo_goal1" --out "$OUT/doggo_goal1"

$EVO sweep studies/records/sm_ppo_evaluation_turtlebot3.yaml --steps "$TB3_STEPS" --out "$RUNS/turtlebot3"
$EVO plot "$RUNS/turtlebot3" --algos ppo,sm-ppo,sm-ppo-eval20-stochastic --out "$OUT/sm_ppo_evaluation_turtlebot3"

$EVO sweep studies/records/paper_turtlebot3_first_defaults.yaml --steps "$TB3_STEPS" --out "$FIRST"
$EVO sweep studies/records/ipo_cap_turtlebot3.yaml --steps "$TB3_STEPS" --out "$FIRST"
$EVO plot "$FIRST" --algos ppo,ipo,ipo-cap5,ppo-lag --out "$OUT/ipo_cap_turtlebot3"

# why CPO and IPO stayed above the limit: with the first defaults
$PY studies/analysis/cost_tail.py "$FIRST" --algos ppo,sm-ppo,ppo-lag,cpo,ipo > "$OUT/cost_tail_turtlebot3.md"
$EVO sweep studies/records/constrained_variants_turtlebot3.yaml --steps "$TB3_STEPS" --out "$FIRST"
for steps in 500000 1000000; do
  [ -f "$RUNS/cpo-stages/$steps/checkpoints/latest.pt" ] ||
    $EVO train --algo cpo --seed 0 --steps $steps --run-dir "$RUNS/cpo-stages/$steps" --overwrite --no-progress
done
for run in "$RUNS/cpo-stages/500000" "$RUNS/cpo-stages/1000000" "$FIRST"/cpo/TurtleBot3Nav-v0/seed-{0,1}; do
  $PY studies/analysis/cpo_linearisation.py "$run"
  echo
done > "$OUT/cpo_linearisation.md"
$PY studies/analysis/baselines_turtlebot3.py --steps 6000000 --seeds 0 1 2 3 4 --jobs 2 --out "$RUNS/baselines-study-6m" \
  > "$OUT/baselines_turtlebot3_6m.md"

# the search of SM-PPO's free parameters (hours; restartable: rerun to continue), its
# small artefacts copied beside the docs, the figure and table drawn from those copies
$EVO tune studies/tune_sm_ppo_turtlebot3.yaml --workers 2 --out "$RUNS/tune_sm_ppo_turtlebot3"
mkdir -p "$OUT/tune_sm_ppo_turtlebot3"
cp "$RUNS/tune_sm_ppo_turtlebot3"/{experiment.yaml,study.journal,trials.csv,reference.csv} "$OUT/tune_sm_ppo_turtlebot3/"
$EVO plot "$OUT/tune_sm_ppo_turtlebot3"
# its validation (the exported front on seeds 0-9, both accountings of evaluation steps) and the
# two follow-ups; the terminate-on-collision limit is half a PPO pilot's cost on search seed 1000
$EVO tune studies/tune_sm_ppo_turtlebot3.yaml --out "$RUNS/tune_sm_ppo_turtlebot3" --export-best 3
cp -r "$RUNS/tune_sm_ppo_turtlebot3/best" "$OUT/tune_sm_ppo_turtlebot3/"
$PY tools/validation_file.py "$RUNS/tune_sm_ppo_turtlebot3/best/front.yaml" "$RUNS/validate_sm_ppo_turtlebot3.yaml"
$EVO sweep "$RUNS/validate_sm_ppo_turtlebot3.yaml" --out "$RUNS/validate_sm_ppo_turtlebot3" --plot
$EVO sweep studies/records/followup_ppo_lag_evolve_turtlebot3.yaml --out "$RUNS/followup_ppo_lag_evolve_turtlebot3"
$EVO plot "$RUNS/followup_ppo_lag_evolve_turtlebot3" --baseline ppo-lag
$EVO train --algo ppo --env TurtleBot3Nav-v0 --seed 1000 --steps 2000000 --env-options terminate_on_collision=true \
  --run-dir "$RUNS/pilot-terminate-ppo-1000" --tensorboard false --no-progress || true  # finished: nothing to do
$EVO sweep studies/records/followup_terminate_turtlebot3.yaml --out "$RUNS/followup_terminate_turtlebot3" --plot
for d in validate_sm_ppo_turtlebot3 followup_ppo_lag_evolve_turtlebot3 followup_terminate_turtlebot3; do
  mkdir -p "$OUT/$d"
  cp "$RUNS/$d"/{results.md,results.csv,pareto-TurtleBot3Nav-v0.png,curves-TurtleBot3Nav-v0.png} "$OUT/$d/"
done


# the comparison with OmniSafe: our CPO one change at a time toward OmniSafe 0.5.0's (rounds 1-3, the old defaults
# spelled out in the files), the peer's runs (benchmarks/peers/omnisafe/, a separate venv; ~19 min a
# CPO or IPO run, ~57 min a PPOLag run), and the table of both from their progress.csv files
for r in "" _round2 _round3; do
  $EVO sweep "studies/records/cpo_toward_omnisafe${r}_turtlebot3.yaml" --workers 1 --out "$RUNS/cpo_toward_omnisafe$r"
done
# peer: for each of CPO 16384 16, IPO 16384 16, PPOLag 16384 16 (seeds 0 1) and CPO 8192 32 (seed 0):
#   OMP_NUM_THREADS=1 ../omnisafe-venv/bin/python benchmarks/peers/omnisafe/run_omnisafe.py ALGO TurtleBot3Nav-v0 2000000 SPE NENV SEED DIR
# then copy each run's progress.csv and config.json to $OUT/omnisafe_peer_turtlebot3/ALGO-SPExNENV-sSEED/
$PY studies/analysis/peer_table.py $(for v in cpo cpo-episodic cpo-kl-mean cpo-solver cpo-window cpo-critics cpo-fvp-all \
  cpo-batch cpo-omnisafe-like; do echo "$v=$RUNS/cpo_toward_omnisafe/$v"; done) --cpo-cases > "$OUT/cpo_toward_omnisafe_turtlebot3/round1.md"
$PY studies/analysis/peer_table.py "cpo-episodic-critics=$RUNS/cpo_toward_omnisafe_round2/cpo-episodic-critics" \
  "cpo-critics-constant=$RUNS/cpo_toward_omnisafe_round3/cpo-critics-constant" \
  "cpo-omnisafe-full=$RUNS/cpo_toward_omnisafe_round3/cpo-omnisafe-full" \
  "OmniSafe CPO=$OUT/omnisafe_peer_turtlebot3/CPO-16384x16-s0,$OUT/omnisafe_peer_turtlebot3/CPO-16384x16-s1" \
  --cpo-cases > "$OUT/cpo_toward_omnisafe_turtlebot3/round2_round3.md"
$EVO sweep studies/records/ipo_toward_omnisafe_turtlebot3.yaml --workers 1 --out "$RUNS/ipo_toward_omnisafe"
P="$OUT/omnisafe_peer_turtlebot3"
$PY studies/analysis/peer_table.py "OmniSafe IPO=$P/IPO-16384x16-s0,$P/IPO-16384x16-s1" \
  "ipo-normalize=$RUNS/cpo_toward_omnisafe_round2/ipo-normalize" "ipo-window=$RUNS/ipo_toward_omnisafe/ipo-window" \
  "ipo-epoch=$RUNS/ipo_toward_omnisafe/ipo-epoch" "ipo-window-epoch=$RUNS/cpo_toward_omnisafe_round2/ipo-window-epoch" \
  "OmniSafe PPOLag=$P/PPOLag-16384x16-s0,$P/PPOLag-16384x16-s1" \
  "ppo-lag (the study's runs)=$RUNS/turtlebot3/ppo-lag/TurtleBot3Nav-v0/seed-0,$RUNS/turtlebot3/ppo-lag/TurtleBot3Nav-v0/seed-1" \
  > "$OUT/cpo_toward_omnisafe_turtlebot3/ipo_toward_omnisafe.md"

# the study's CPO and IPO rows with the new defaults (paper_turtlebot3.yaml into
# the study's folder, with today's defaults; the first defaults' runs are in $FIRST), the same rows with the old defaults spelled out, Lagrangian PPO with
# IPO's window + epoch scope on ten seeds, and the seed-for-seed tables (seeds 0-9 and the held-out 2-9)
$EVO sweep studies/paper_turtlebot3.yaml --out "$RUNS/turtlebot3"
$EVO sweep studies/records/paper_before_17_turtlebot3.yaml --out "$RUNS/turtlebot3"
$EVO sweep studies/records/ppo_lag_epoch_ten_turtlebot3.yaml --out "$RUNS/ppo_lag_epoch"
T="$RUNS/turtlebot3"
for s in 0-9 2-9; do
  $PY studies/analysis/default_change.py "$T/cpo-before-17=$T/cpo" "$T/ipo-before-17=$T/ipo" \
    "$T/ppo-lag=$RUNS/ppo_lag_epoch/ppo-lag-window-epoch" --seeds $s
done > "$OUT/cpo_toward_omnisafe_turtlebot3/ten_seeds.md"
$PY studies/analysis/peer_table.py "cpo=$T/cpo" "cpo-before-17=$T/cpo-before-17" "ipo=$T/ipo" "ipo-before-17=$T/ipo-before-17" \
  "ppo-lag=$T/ppo-lag" "ppo-lag-window-epoch=$RUNS/ppo_lag_epoch/ppo-lag-window-epoch" \
  >> "$OUT/cpo_toward_omnisafe_turtlebot3/ten_seeds.md"
# the peer's CPO on seeds 2-3 as well (run_omnisafe.py CPO TurtleBot3Nav-v0 2000000 16384 16 SEED DIR, as above)
$PY studies/analysis/peer_table.py "OmniSafe CPO=$P/CPO-16384x16-s0,$P/CPO-16384x16-s1,$P/CPO-16384x16-s2,$P/CPO-16384x16-s3" \
  "cpo=$T/cpo" --cpo-cases >> "$OUT/cpo_toward_omnisafe_turtlebot3/ten_seeds.md"

# The studies whose every run log is committed (docs/results/*/runs, written by carry_runs.py):
# the ten-seed study (its five algorithms' runs in $RUNS/turtlebot3, trained by the first line;
# the first run's table, docs/results/turtlebot3, had its logs lost and is not redrawn), PPO and
# SM-PPO at 6M steps and the demo (the same experiment file as `make demo`). Their tables and figures are drawn from the committed logs, never from $RUNS.
$EVO sweep studies/convergence_6m_turtlebot3.yaml --out "$RUNS/convergence_turtlebot3"
$EVO sweep studies/demo_turtlebot3.yaml --out "$RUNS/demo"
$PY tools/carry_runs.py "$RUNS/turtlebot3" "$OUT/turtlebot3_rerun" --algos ppo,sm-ppo,ppo-lag,cpo,ipo
$PY tools/carry_runs.py "$RUNS/convergence_turtlebot3" "$OUT/convergence_turtlebot3"
$PY tools/carry_runs.py "$RUNS/demo" "$OUT/demo_turtlebot3"
tables_from_logs

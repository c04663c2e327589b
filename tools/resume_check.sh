#!/usr/bin/env bash
# Reproduce a committed Safety-Gymnasium run across a resume: train it from the study's code until
# the checkpoint of epoch 20 is written, stop it (SIGTERM), resume it (a fresh episode is drawn from
# seed + 1,000,003 x epoch, as in the study's sessions) and stop it again after epoch 25. Its
# progress.csv then equals the committed log for epochs 0-25, every column but Time/*
# (studies/analysis/reproduction_check.py), where a run trained without a stop differs from epoch 20.
#
#   tools/resume_check.sh WORKTREE CONFIG RUN_DIR
#     WORKTREE  a checkout of the study's commit (493fa8e)
#     CONFIG    the run's configuration (the sweep's configs/ALGO/ENV/seed-N.yaml)
#     RUN_DIR   a new folder for the run
set -euo pipefail
[ $# -eq 3 ] || { echo "usage: $0 WORKTREE CONFIG RUN_DIR" >&2; exit 2; }
wt=$(realpath "$1") config=$(realpath "$2") run=$(realpath -m "$3")
py=${PYTHON:-$(cd "$(dirname "$0")/.." && pwd)/.venv/bin/python}
rows() { [ -f "$run/progress.csv" ] && wc -l < "$run/progress.csv" || echo 0; }
cd "$wt"
export PYTHONPATH="$wt/src"
"$py" -m evosafe.cli train --config "$config" --run-dir "$run" --no-progress > "$run.train.log" 2>&1 &
pid=$!
until [ "$(rows)" -ge 23 ]; do sleep 5; done   # header + epochs 0-21: the checkpoint of epoch 20 is on disk
kill -TERM "$pid"; wait "$pid" || true
"$py" -m evosafe.cli train --resume "$run" --no-progress > "$run.resume.log" 2>&1 &
pid=$!
until [ "$(rows)" -ge 27 ]; do sleep 5; done   # epochs 20-25 again, after the resume
kill -TERM "$pid"; wait "$pid" || true
echo "resumed run in $run: compare it with studies/analysis/reproduction_check.py"

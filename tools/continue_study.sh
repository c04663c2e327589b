#!/usr/bin/env bash
# Continue a study whose runs outlast a session (files outside the repository do not survive one).
#
#   tools/continue_study.sh run  EXPERIMENT.yaml RESULTS_DIR COMMIT RUNS_DIR [WORKERS [SWEEP OPTIONS]]
#   tools/continue_study.sh save RESULTS_DIR RUNS_DIR
#
# run:  copies the runs carried in RESULTS_DIR (docs/results/<study>) back into RUNS_DIR
#       (tools/carry_runs.py --restore), makes a worktree at COMMIT (the commit the study's
#       runs started from, recorded with its results) if there is none, and runs the sweep there:
#       the sweep's driver is this checkout's (it reads the finished marks that --restore writes and
#       holds the folder lock), every `evosafe train` it starts runs COMMIT's code, so all of a
#       study's runs come from one training code however far the project has moved since.
#       Finished runs are skipped, interrupted ones resumed before new ones start; options
#       after WORKERS go to the sweep (`--algos sm-ppo` trains only those runs). New worktrees go
#       beside this checkout (or under $WORKTREES). Run it in the background:
#         nohup tools/continue_study.sh run ... > ../study.log 2>&1 &
# save: stop the sweep first: SIGTERM to the sweep itself (pkill -TERM -f "sweep .*EXPERIMENT");
#       its `evosafe train` children get SIGTERM when it ends and each resumes later from its last
#       checkpoint (at most checkpoint_every epochs back). Stopping only the children lets the
#       sweep start the next runs. Then this carries every finished run's logs and every
#       unfinished run's resumable state into RESULTS_DIR, ready to commit.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
PY=${PYTHON:-$ROOT/.venv/bin/python}
usage() { echo "usage: $0 run EXPERIMENT.yaml RESULTS_DIR COMMIT RUNS_DIR [WORKERS [SWEEP OPTIONS]] | save RESULTS_DIR RUNS_DIR" >&2; exit 2; }
[ $# -ge 1 ] || usage
case "$1" in
  run)
    [ $# -ge 5 ] || usage
    exp=$2 results=$(realpath "$3") commit=$4 runs=$(realpath -m "$5") workers=${6:-2}
    shift $(( $# < 6 ? $# : 6 ))
    sha=$(git -C "$ROOT" rev-parse --verify --quiet "$commit^{commit}") || { echo "$0: $commit is not a commit" >&2; exit 2; }
    git -C "$ROOT" worktree prune
    # a worktree already at the commit (detached, with its files), else a new one beside this checkout
    wt=$(git -C "$ROOT" worktree list --porcelain | awk -v s="$sha" '/^worktree /{w=substr($0,10)} !found && $0=="HEAD "s{print w; found = 1}')
    if [ -z "$wt" ] || [ ! -d "$wt/src/evosafe" ] || [ "$wt" = "$ROOT" ]; then
      wt=$(realpath -m "${WORKTREES:-$ROOT/..}/wt-${sha:0:7}")
      git -C "$ROOT" worktree add --detach "$wt" "$sha" >/dev/null
    fi
    # a relative file is read from the study's commit, under the name it had there where it has
    # moved since (experiments/x.yaml before the folders by kind, studies/x.yaml now)
    case "$exp" in
      /*) ;;
      *) if [ ! -f "$wt/$exp" ]; then
           old=$(git -C "$ROOT" diff --find-renames --name-status "$sha" -- "*.yaml" | awk -v n="$exp" '!found && $1 ~ /^R/ && $3 == n {print $2; found = 1}')  # reads it all: no SIGPIPE
           [ -n "$old" ] && exp=$old
         fi
         exp="$wt/$exp" ;;
    esac
    [ -f "$exp" ] || { echo "$0: no experiment file $exp" >&2; exit 2; }
    echo "experiment file: $exp"
    "$PY" "$ROOT/tools/carry_runs.py" "$runs" "$results" --restore
    echo "training code: ${sha:0:12} ($wt); sweep driver: $(git -C "$ROOT" rev-parse --short=12 HEAD)"
    cd "$wt"
    PYTHONPATH="$wt/src" exec "$PY" -c "import sys; sys.path.insert(0, sys.argv.pop(1)); from evosafe.cli import console; console()" \
      "$ROOT/src" sweep "$exp" --out "$runs" --workers "$workers" "$@"
    ;;
  save)
    [ $# -eq 3 ] || usage
    exec "$PY" "$ROOT/tools/carry_runs.py" "$3" "$2"
    ;;
  *) usage ;;
esac

#!/usr/bin/env bash
# Build the OmniSafe 0.5.0 peer: a virtual environment of its own (never evosafe's), holding
# OmniSafe and Safety-Gymnasium 1.0.0 on Python 3.11 beside this checkout's evosafe, so that
# OmniSafe's own algorithms train on evosafe's tasks and on Safety-Gymnasium's.
#
#   benchmarks/peers/omnisafe/build_venv.sh VENV [CHECKOUT]     # a few minutes; VENV outside the checkout
#
# OmniSafe's and Safety-Gymnasium's package metadata pin versions that have no Python 3.11 wheel
# (pygame 2.1.0, an old numpy), so both are installed with --no-deps over the versions they run
# with; Safety-Gymnasium's NumPy-array dataclass defaults, which Python 3.11 refuses, are fixed at
# import time by run_omnisafe.py (evosafe's own fix), not by editing the installed files.
set -euo pipefail
venv=${1:?usage: build_venv.sh VENV [CHECKOUT]}
checkout=$(cd "${2:-$(dirname "$0")/../../..}" && pwd)
case "$(realpath -m "$venv")/" in "$checkout"/*) echo "build_venv.sh: put VENV outside the checkout" >&2; exit 2 ;; esac
python=$(command -v python3.11 || command -v python3)
"$python" -m venv "$venv"
pip=("$venv/bin/python" -m pip install -q)
"${pip[@]}" torch==2.13.0                                  # the CPU build on this machine's disk
"${pip[@]}" "numpy<1.24" gymnasium==0.28.1 gymnasium-robotics==1.2.2 mujoco==2.3.3 pandas==2.0.3 \
    "matplotlib>=3.7.1" "seaborn>=0.12.2" "tensorboard>=2.8.0" "pyyaml>=6.0" "xmltodict>=0.13.0" \
    "imageio>=2.27.0" "moviepy>=1.0.0" "typer>=0.7.0" "typing-extensions>=4.0.0" wandb gdown
"${pip[@]}" --no-deps safety-gymnasium==1.0.0 omnisafe==0.5.0
"${pip[@]}" --no-deps -e "$checkout"                       # evosafe's tasks, for OmniSafe to train on
"${pip[@]}" -c "$checkout/constraints.txt" numba scipy threadpoolctl
"$venv/bin/python" "$checkout/benchmarks/peers/omnisafe/run_omnisafe.py" --check

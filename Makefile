# Two commands on a fresh machine: `make demo` (the main job) and `make test` (the test suite).
# Both create .venv if missing and install evosafe with the pinned versions of constraints.txt.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.evosafe-installed

.PHONY: install demo test bench clean

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[dev]'
	$(BIN)/python -m pip install -q --no-deps -c constraints.txt safety-gymnasium==1.0.0
	@touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/python benchmarks/env_throughput.py --quick
	$(BIN)/evosafe train --algo ppo --env TurtleBot3Nav-v0 --seed 0 --steps 300000 --run-dir demo-out/ppo --overwrite
	$(BIN)/evosafe eval demo-out/ppo --episodes 16
	$(BIN)/evosafe render demo-out/ppo --out demo-out/ppo-episode.gif

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python benchmarks/env_throughput.py

clean:
	rm -rf $(VENV) demo-out .pytest_cache

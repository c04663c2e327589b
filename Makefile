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
	$(BIN)/evosafe preview TurtleBot3Nav-v0 --policy goal-seeking --seed 0 --steps 300 --out demo-out/turtlebot3.gif

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python benchmarks/env_throughput.py

clean:
	rm -rf $(VENV) demo-out .pytest_cache

# Two commands on a fresh machine: `make demo` (the main job) and `make test` (the test suite).
# Both create .venv if missing and install evosafe with the pinned versions of constraints.txt.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.evosafe-installed

.PHONY: install demo test test-fast docs bench clean

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[dev]'
	$(BIN)/python -m pip install -q --no-deps -c constraints.txt safety-gymnasium==1.0.0
	@touch $(STAMP)

install: $(STAMP)

# The paper's experiment in small: PPO, SM-PPO and Lagrangian PPO on TurtleBot3Nav-v0, 3 seeds,
# then the Pareto figure, the learning curves and the table. Rerunning skips finished runs.
demo: $(STAMP)
	$(BIN)/evosafe sweep studies/demo_turtlebot3.yaml --out demo-out/study --plot
	$(BIN)/evosafe render demo-out/study/sm-ppo/TurtleBot3Nav-v0/seed-0 --out demo-out/sm-ppo-episode.gif
	@echo "Pareto figure: demo-out/study/pareto-TurtleBot3Nav-v0.png (table: demo-out/study/results.md)"

# The tests run in parallel, one worker per core up to 4 (pytest-xdist); the Ray tests run one
# after another on one of them (their xdist_group).
PYTEST := $(BIN)/python -m pytest -q -n auto --maxprocesses 4 --dist loadgroup

test: $(STAMP)
	$(PYTEST) --durations=20

# The unit and math tests (no test marked slow: those train, resume, kill or sweep real runs).
test-fast: $(STAMP)
	$(PYTEST) -m "not slow"

# The documentation site (docs/, mkdocs.yml) into site/; --strict: a broken link fails.
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

# OMNISAFE_PY=path/to/omnisafe-venv/bin/python adds OmniSafe 0.5.0 beside us (benchmarks/peers/omnisafe/).
bench: $(STAMP)
	$(BIN)/python benchmarks/env_throughput.py
	$(BIN)/python benchmarks/update_speed.py
	$(BIN)/python benchmarks/train_throughput.py
	$(BIN)/python benchmarks/step_breakdown.py
	$(BIN)/python benchmarks/evolution_speed.py
	$(BIN)/python benchmarks/cpo_pace.py
	$(if $(OMNISAFE_PY),$(BIN)/python benchmarks/omnisafe_side_by_side.py --omnisafe $(OMNISAFE_PY))

clean:
	rm -rf $(VENV) demo-out .pytest_cache site

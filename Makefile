# Two commands do all the set-up on a fresh machine:
#   make demo   - the deploy loop on the simulated robot through the mock CAN bus (the simulation extra)
#   make test   - the test suite (what CI runs; the dev extra: training, inspect, test tools)
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
DEMO_STAMP := $(VENV)/.installed-sim
DEV_STAMP := $(VENV)/.installed-dev

.PHONY: demo test lint bench setup policy

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

$(DEMO_STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet -e '.[sim]'
	touch $(DEMO_STAMP)

$(DEV_STAMP): pyproject.toml | $(BIN)/python
	# torch 2.13.0 is the CPU build on this project's machines; other versions download a CUDA build
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(DEMO_STAMP) $(DEV_STAMP)

setup: $(DEV_STAMP)

demo: $(DEMO_STAMP)
	$(BIN)/snaketrack deploy --bus sim --track random --duration 60 --no-realtime

# one worker process per core (at most 4), each test module whole on one worker, so that a module-scoped
# fixture (the sim-to-sim runs) is made once
test: $(DEV_STAMP)
	$(BIN)/python -m pytest -n auto --maxprocesses 4 --dist loadscope tests

lint: $(DEV_STAMP)
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

bench: $(DEV_STAMP)
	$(BIN)/python bench/bench_env.py

# Reproduces the shipped policy snaketrack/policies/default.onnx and its reports (docs/policy.md): the
# default recipe for seed 1, then the reports of the file it made. A run folder that is there is gone on
# with, stage by stage.
policy: $(DEV_STAMP)
	$(BIN)/snaketrack recipe default --run-dir runs/recipe --seeds 1
	cp runs/recipe/seed_1/policy.onnx snaketrack/policies/default.onnx
	$(BIN)/snaketrack eval --controllers baseline --policy snaketrack/policies/default.onnx --seeds 1 2 --out reports/policy
	$(BIN)/snaketrack eval --controllers baseline paced random --policy default --seeds 1 2 --out reports/policy/comparison
	$(BIN)/snaketrack eval --controllers --policy snaketrack/policies/default.onnx --tracks --seeds 1 2 \
	  --pace-table 0 0.15 0.3 0.45 --out reports/policy/pace
	$(BIN)/snaketrack eval --controllers baseline --policy snaketrack/policies/default.onnx --tracks line --protocols authors --randomized-tracks 20 --baseline-camera raycast --out reports/policy/randomized
	$(BIN)/python -m snaketrack.train.lighting --out reports/policy/lighting.md
	$(BIN)/python -m snaketrack.train.perception_terms --out reports/policy/perception_terms.md

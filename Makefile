# Two commands do all the set-up on a fresh machine:
#   make demo   - the main job: the deploy loop on the simulated robot through the mock CAN bus
#   make test   - the test suite (what CI runs)
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench setup policy

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# torch 2.13.0 is the CPU build on this project's machines; other versions download a CUDA build
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/snaketrack deploy --bus sim --track random --duration 60 --no-realtime

# one worker process per core (at most 4), each test module whole on one worker, so that a module-scoped
# fixture (the sim-to-sim runs: 4 minutes) is made once
test: $(STAMP)
	$(BIN)/python -m pytest -n auto --maxprocesses 4 --dist loadscope tests

lint: $(STAMP)
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

bench: $(STAMP)
	$(BIN)/python bench/bench_env.py

# Reproduces the shipped policy snaketrack/policies/default.onnx and its reports. The file is one command,
# the recipe (train/recipe.py; reports/policy/TRAINING.md, attempt 14), seed 1: 150k DART demonstrations of
# the paced gait-equation teacher and a behaviour clone of them, 1.0M + 0.5M anchored PPO steps, the clone and
# every checkpoint scored on validation tracks only, the best exported (for seed 1 the clone), and its
# evaluation (about 51 min alone on this 2-core machine from an empty folder; 1.75M env steps). A run folder
# that is there is gone on with, stage by stage. The attempt-12 file it replaced is
# reports/policy/recipe12/seed_1/policy.onnx (snaketrack train --recipe attempt12).
policy: $(STAMP)
	$(BIN)/snaketrack train --recipe default --run-dir runs/recipe --seeds 1
	cp runs/recipe/seed_1/policy.onnx snaketrack/policies/default.onnx
	$(BIN)/snaketrack eval --controllers baseline --policy snaketrack/policies/default.onnx --seeds 1 2 --out reports/policy
	$(BIN)/snaketrack eval --controllers --policy snaketrack/policies/default.onnx --tracks --seeds 1 2 \
	  --pace-table 0 0.15 0.3 0.45 --out reports/policy/pace
	$(BIN)/snaketrack eval --controllers baseline --policy snaketrack/policies/default.onnx --tracks line --protocols authors --randomized-tracks 20 --baseline-camera raycast --out reports/policy/randomized
	$(BIN)/python -m snaketrack.train.lighting --out reports/policy/lighting.md
	$(BIN)/python -m snaketrack.train.perception_terms --out reports/policy/perception_terms.md

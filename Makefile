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

test: $(STAMP)
	MUJOCO_GL=egl $(BIN)/python -m pytest tests

lint: $(STAMP)
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

bench: $(STAMP)
	$(BIN)/python bench/bench_env.py

# Reproduces the shipped policy snaketrack/policies/default.onnx and its evaluation report: behaviour
# clones of the tuned gait-equation baseline with seeds 1-4, the best on validation tracks kept
# (see reports/policy/TRAINING.md for why it is a clone and not a PPO result).
SEEDS := 1 2 3 4
policy: $(STAMP)
	for s in $(SEEDS); do \
	  $(BIN)/python -m snaketrack.train.pretrain --run-dir runs/seed$$s --samples 300000 --epochs 15 --batch-size 1024 --seed $$s && \
	  $(BIN)/snaketrack export runs/seed$$s/model.zip --out runs/seed$$s/policy.onnx || exit 1; \
	done
	$(BIN)/python -m snaketrack.train.select_policy $(foreach s,$(SEEDS),runs/seed$(s)/policy.onnx) --copy-to snaketrack/policies/default.onnx --report reports/policy/selection.json
	$(BIN)/snaketrack eval --controllers baseline --policy snaketrack/policies/default.onnx --seeds 1 --out reports/policy
	$(BIN)/snaketrack eval --controllers baseline --policy snaketrack/policies/default.onnx --tracks line --protocols authors --randomized-tracks 20 --baseline-camera raycast --out reports/policy/randomized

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
	$(BIN)/python -m pytest tests

lint: $(STAMP)
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

bench: $(STAMP)
	$(BIN)/python bench/bench_env.py

# Reproduces the shipped policy snaketrack/policies/default.onnx and its reports (reports/policy/TRAINING.md
# says why each step is there). The shipped file is a fifth self-anchored round on the coverage-row policy of
# commit 16a0f9f (how that one was made from the red-intensity policy of 00360de: TRAINING.md, and this
# target in 16a0f9f):
#  1. 150k DART demonstrations of the coverage-row policy (~3 min), for the anchor;
#  2. PPO started from its weights (train --init-onnx: actor and normalisation; fresh critic, warmed up for
#     60k steps), anchored to those demonstrations, keep weight 0.04, 800k steps with perception
#     randomization, a checkpoint every 50k (~45 min here beside other work, ~15 min alone);
#  3. every checkpoint and the starting file on 16 mixed validation tracks (seeds 2001-2016: random
#     polylines, sines and zigzags of other shapes than the test tracks') in the test protocol; the one with
#     the most runs within the policy bar (mean 4 +- 0.15 m, std <= 0.3 m), then the lowest ATE, is shipped;
#  4. the reports: test tracks, randomized tracks, the lights, the perception terms.
COVERAGE_POLICY_COMMIT := 16a0f9f
SELECTION_SEEDS := $(shell seq 2001 2016)
FINETUNE_FLAGS := --learning-rate 3e-5 --log-std-init -2.5 --freeze-log-std --target-kl 0.01 --n-epochs 5 \
  --keep-weight 0.04 --bearing-weight 0.02 --pace authors --eval-every 50000 --checkpoint-every 50000 \
  --critic-warmup-steps 60000 --max-episode-steps 600 --no-progress-bar

policy: $(STAMP)
	mkdir -p runs
	git show $(COVERAGE_POLICY_COMMIT):snaketrack/policies/default.onnx > runs/r5_start.onnx
	$(BIN)/python -m snaketrack.train.pretrain --run-dir runs/r5_demo --samples 150000 --epochs 10 --batch-size 1024 \
	  --seed 11 --teacher-policy runs/r5_start.onnx --train.max-episode-steps 600
	$(BIN)/snaketrack train --init-onnx runs/r5_start.onnx --bc-demonstrations runs/r5_demo/demonstrations.npz \
	  --run-dir runs/r5 --overwrite --total-steps 800000 --seed 12 $(FINETUNE_FLAGS)
	for c in runs/r5/checkpoints/ppo_*_steps.zip; do $(BIN)/snaketrack export $$c --out $${c%.zip}.onnx || exit 1; done
	$(BIN)/python -m snaketrack.train.select_policy runs/r5_start.onnx runs/r5/checkpoints/ppo_*_steps.onnx \
	  --rule bar --track mixed --steps 3000 --seeds $(SELECTION_SEEDS) \
	  --copy-to snaketrack/policies/default.onnx --report reports/policy/selection_round5.json
	$(BIN)/snaketrack eval --controllers baseline --policy snaketrack/policies/default.onnx --seeds 1 2 --out reports/policy
	$(BIN)/snaketrack eval --controllers baseline --policy snaketrack/policies/default.onnx --tracks line --protocols authors --randomized-tracks 20 --baseline-camera raycast --out reports/policy/randomized
	$(BIN)/python -m snaketrack.train.lighting --out reports/policy/lighting.md
	$(BIN)/python -m snaketrack.train.perception_terms --out reports/policy/perception_terms.md

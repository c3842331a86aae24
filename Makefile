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
# says why each step is there). The row became target coverage (issue 14), so the policy is the previous
# red-intensity policy (commit 00360de, 6.1M steps: how it was made is in TRAINING.md) carried over and
# fine-tuned on it:
#  1. the row gain that zeroes its distance bias on validation tracks 2001-2004 (~1 min);
#  2. 150k DART demonstrations of that policy acting on the coverage row (~4 min), for the anchor;
#  3. PPO started from its weights (train --init-onnx: actor and normalisation; fresh critic, warmed up
#     for 60k steps), anchored to those demonstrations, 1M steps with perception randomization (~25 min);
#  4. the best checkpoint on 20 validation tracks (seeds 2001-2020, never the report's) is shipped;
#  5. the reports: test tracks, randomized tracks, the lights, the perception terms.
PREVIOUS_POLICY_COMMIT := 00360de
FINAL_SEEDS := $(shell seq 2001 2020)
FINETUNE_FLAGS := --learning-rate 3e-5 --log-std-init -2.5 --freeze-log-std --target-kl 0.01 --n-epochs 5 \
  --keep-weight 0.02 --bearing-weight 0.02 --pace authors --eval-every 40000 --checkpoint-every 100000 \
  --critic-warmup-steps 60000 --max-episode-steps 600 --no-progress-bar

policy: $(STAMP)
	mkdir -p runs
	git show $(PREVIOUS_POLICY_COMMIT):snaketrack/policies/default.onnx > runs/red_intensity_policy.onnx
	$(BIN)/python -m snaketrack.train.row_gain runs/red_intensity_policy.onnx --out runs/teacher.onnx
	$(BIN)/python -m snaketrack.train.pretrain --run-dir runs/teacher_demo --samples 150000 --epochs 10 --batch-size 1024 \
	  --seed 7 --teacher-policy runs/teacher.onnx --teacher-retired-interface --train.max-episode-steps 600
	$(BIN)/snaketrack train --init-onnx runs/teacher.onnx --bc-demonstrations runs/teacher_demo/demonstrations.npz \
	  --run-dir runs/coverage --overwrite --total-steps 1000000 --seed 8 $(FINETUNE_FLAGS)
	for c in runs/coverage/checkpoints/ppo_*_steps.zip; do $(BIN)/snaketrack export $$c --out $${c%.zip}.onnx || exit 1; done
	$(BIN)/python -m snaketrack.train.select_policy runs/coverage/checkpoints/ppo_*_steps.onnx --seeds $(FINAL_SEEDS) \
	  --copy-to snaketrack/policies/default.onnx --with-baseline --report reports/policy/selection.json
	$(BIN)/snaketrack eval --controllers baseline --policy snaketrack/policies/default.onnx --seeds 1 2 --out reports/policy
	$(BIN)/snaketrack eval --controllers baseline --policy snaketrack/policies/default.onnx --tracks line --protocols authors --randomized-tracks 20 --baseline-camera raycast --out reports/policy/randomized
	$(BIN)/python -m snaketrack.train.lighting --out reports/policy/lighting.md
	$(BIN)/python -m snaketrack.train.perception_terms --out reports/policy/perception_terms.md

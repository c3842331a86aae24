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

# Reproduces the shipped policy snaketrack/policies/default.onnx and its reports (reports/policy/TRAINING.md
# says why each step is there). The shipped file is round 6: the round-5 policy of commit 57c5590 (trained on
# the simulator's velocimeter; how it was made: this target in 57c5590, and TRAINING.md) carried over to the
# head speed the robot measures itself, the kinematic estimate from joint motion:
#  1. 150k DART demonstrations of the round-5 file in an env that observes the kinematic estimate, the
#     teacher given the velocimeter it was trained on (~3 min), for the anchor;
#  2. PPO started from its weights (train --init-onnx: actor and normalisation; fresh critic, warmed up for
#     60k steps) on the kinematic estimate, anchored to those demonstrations, keep weight 0.04, 400k steps
#     with perception randomization, a checkpoint every 50k (~16 min on one core);
#  3. every checkpoint on 16 mixed validation tracks (seeds 2001-2016: random polylines, sines and zigzags
#     of other shapes than the test tracks') in the test protocol; the one with the most runs within the
#     policy bar (mean 4 +- 0.15 m, std <= 0.3 m), then the lowest ATE (~9 min);
#  4. a gain on its row input (exact: the graph's normalisation) that zeroes its distance bias on validation
#     random tracks 2001-2008 (1.03: -0.093 m -> -0.008 m), shipped;
#  5. the reports: test tracks, the pace table, randomized tracks, the lights, the perception terms.
ROUND5_POLICY_COMMIT := 57c5590
SELECTION_SEEDS := $(shell seq 2001 2016)
FINETUNE_FLAGS := --learning-rate 3e-5 --log-std-init -2.5 --freeze-log-std --target-kl 0.01 --n-epochs 5 \
  --keep-weight 0.04 --bearing-weight 0.02 --pace authors --eval-every 50000 --checkpoint-every 50000 \
  --critic-warmup-steps 60000 --max-episode-steps 600 --no-progress-bar

policy: $(STAMP)
	mkdir -p runs
	git show $(ROUND5_POLICY_COMMIT):snaketrack/policies/default.onnx > runs/r6_start.onnx
	$(BIN)/python -m snaketrack.train.pretrain --run-dir runs/r6_demo --samples 150000 --epochs 10 --batch-size 1024 \
	  --seed 21 --teacher-policy runs/r6_start.onnx --train.max-episode-steps 600 --train.head-speed kinematic
	$(BIN)/snaketrack train --init-onnx runs/r6_start.onnx --bc-demonstrations runs/r6_demo/demonstrations.npz \
	  --run-dir runs/r6 --overwrite --total-steps 400000 --seed 22 --head-speed kinematic $(FINETUNE_FLAGS)
	for c in runs/r6/checkpoints/ppo_*_steps.zip; do $(BIN)/snaketrack export $$c --out $${c%.zip}.onnx || exit 1; done
	$(BIN)/python -m snaketrack.train.select_policy runs/r6/checkpoints/ppo_*_steps.onnx \
	  --rule bar --track mixed --steps 3000 --seeds $(SELECTION_SEEDS) \
	  --copy-to runs/r6_best.onnx --report reports/policy/selection_round6.json
	$(BIN)/python -m snaketrack.train.row_gain runs/r6_best.onnx --out snaketrack/policies/default.onnx \
	  --gains 1.0 1.02 1.03 1.04 --seeds 2001 2002 2003 2004 2005 2006 2007 2008
	mv snaketrack/policies/default.json reports/policy/row_gain_round6.json
	$(BIN)/snaketrack eval --controllers baseline --policy snaketrack/policies/default.onnx --seeds 1 2 --out reports/policy
	$(BIN)/snaketrack eval --controllers --policy snaketrack/policies/default.onnx --tracks --seeds 1 2 \
	  --pace-table 0 0.15 0.3 0.45 --out reports/policy/pace
	$(BIN)/snaketrack eval --controllers baseline --policy snaketrack/policies/default.onnx --tracks line --protocols authors --randomized-tracks 20 --baseline-camera raycast --out reports/policy/randomized
	$(BIN)/python -m snaketrack.train.lighting --out reports/policy/lighting.md
	$(BIN)/python -m snaketrack.train.perception_terms --out reports/policy/perception_terms.md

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

# Reproduces the shipped policy snaketrack/policies/default.onnx and its evaluation report
# (reports/policy/TRAINING.md says why each step is there):
#  1. behaviour clones of the tuned gait-equation baseline, seeds 1-4; the best on validation tracks kept;
#  2. PPO from that clone with the shaped reward and a behaviour-cloning anchor toward the baseline's
#     demonstrations, checkpoints every 100k (4M steps: about 70 minutes on a 2-core machine); the best
#     checkpoint on the four validation tracks is kept;
#  3. three self-anchored rounds: the last round's pick demonstrates (300k DART samples, ~4 min) and PPO
#     resumes from it anchored to its own demonstrations instead of the baseline's (1.5M, 1.2M and 1.0M
#     steps, ~35, 30 and 25 min; the last two with 600-step episodes, so that 2.5 times as many starts
#     from rest are trained); each round keeps the best of its teacher and its checkpoints on 20
#     validation tracks (seeds 2001-2020: the 4-track ranking alone over-fits at this level), and the
#     last round's pick becomes the shipped file.
SEEDS := 1 2 3 4
FINETUNE_STEPS := 4000000
FINAL_SEEDS := $(shell seq 2001 2020)
FINETUNE_FLAGS := --learning-rate 3e-5 --log-std-init -2.5 --freeze-log-std --target-kl 0.01 --n-epochs 5 \
  --keep-weight 0.02 --bearing-weight 0.02 --pace authors --eval-every 40000 --checkpoint-every 100000 \
  --critic-warmup-steps 60000 --bc-steps 20 --no-progress-bar

# One self-anchored round (step 3). $(1): run name; $(2): file holding the teacher's .onnx path (its .zip
# checkpoint lies beside it); $(3): demonstration seed; $(4): PPO seed; $(5): PPO steps; $(6): more flags.
# Writes the round's pick to runs/best_$(1).txt.
define self_anchor_round
	teacher=$$(cat $(2)) && \
	$(BIN)/python -m snaketrack.train.pretrain --run-dir runs/$(1)_demo --samples 300000 --epochs 15 \
	  --batch-size 1024 --seed $(3) --teacher-policy $$teacher && \
	$(BIN)/snaketrack train --resume $${teacher%.onnx}.zip --bc-demonstrations runs/$(1)_demo/demonstrations.npz \
	  --run-dir runs/$(1) --total-steps $(5) --seed $(4) $(FINETUNE_FLAGS) $(6)
	for c in runs/$(1)/checkpoints/ppo_*_steps.zip; do $(BIN)/snaketrack export $$c --out $${c%.zip}.onnx || exit 1; done
	$(BIN)/python -m snaketrack.train.select_policy $$(cat $(2)) runs/$(1)/checkpoints/ppo_*_steps.onnx \
	  --seeds $(FINAL_SEEDS) --best-to runs/best_$(1).txt --report runs/$(1)/selection.json
endef

policy: $(STAMP)
	for s in $(SEEDS); do \
	  $(BIN)/python -m snaketrack.train.pretrain --run-dir runs/seed$$s --samples 300000 --epochs 15 --batch-size 1024 --seed $$s && \
	  $(BIN)/snaketrack export runs/seed$$s/model.zip --out runs/seed$$s/policy.onnx || exit 1; \
	done
	$(BIN)/python -m snaketrack.train.select_policy $(foreach s,$(SEEDS),runs/seed$(s)/policy.onnx) --report reports/policy/selection_clones.json --best-to runs/best_clone.txt
	clone=$$(dirname $$(cat runs/best_clone.txt)) && \
	$(BIN)/snaketrack train --init-policy $$clone/model.zip --bc-demonstrations $$clone/demonstrations.npz --run-dir runs/finetune \
	  --total-steps $(FINETUNE_STEPS) --seed 1 $(FINETUNE_FLAGS)
	for c in runs/finetune/checkpoints/ppo_*_steps.zip; do $(BIN)/snaketrack export $$c --out $${c%.zip}.onnx || exit 1; done
	$(BIN)/python -m snaketrack.train.select_policy runs/finetune/checkpoints/ppo_*_steps.onnx --best-to runs/best_finetune.txt
	$(call self_anchor_round,self_anchor,runs/best_finetune.txt,7,8,1500000,)
	$(call self_anchor_round,self_anchor2,runs/best_self_anchor.txt,12,13,1200000,--max-episode-steps 600)
	$(call self_anchor_round,self_anchor3,runs/best_self_anchor2.txt,17,18,1000000,--max-episode-steps 600)
	cp $$(cat runs/best_self_anchor3.txt) snaketrack/policies/default.onnx
	cp runs/self_anchor3/selection.json reports/policy/selection_check.json
	$(BIN)/python -m snaketrack.train.select_policy $$(cat runs/best_clone.txt) runs/finetune/checkpoints/ppo_*_steps.onnx \
	  runs/self_anchor*/checkpoints/ppo_*_steps.onnx --with-baseline --report reports/policy/selection.json
	$(BIN)/snaketrack eval --controllers baseline --policy snaketrack/policies/default.onnx --seeds 1 2 --out reports/policy
	$(BIN)/snaketrack eval --controllers baseline --policy snaketrack/policies/default.onnx --tracks line --protocols authors --randomized-tracks 20 --baseline-camera raycast --out reports/policy/randomized
	$(BIN)/python -m snaketrack.train.sensing_bound --out reports/policy/sensing_bound.md

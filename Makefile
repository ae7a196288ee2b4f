# The two commands: `make demo` and `make test`. Each does its own set-up on a
# fresh machine (virtual environment, pinned packages, release build of the
# Rust extension) and is quick when nothing changed.

VENV    := .venv
PY      := $(VENV)/bin/python
MATURIN := $(shell sed -n 's/.*"\(maturin==[^"]*\)".*/\1/p' pyproject.toml | head -n 1)
RUST_SOURCES := $(shell find src -name '*.rs') Cargo.toml
DEMO    := demo_out

RT      := target/release/hsarnn-rt

.PHONY: setup system demo test models table1 fuzz rt-bench clean

setup: system $(VENV)/.built $(RT)

# Mesa's EGL renders the MuJoCo camera offscreen on the CPU; installed only where it is missing.
APT_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libgles2
system:
	@dpkg -s $(APT_PACKAGES) >/dev/null 2>&1 || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(APT_PACKAGES); }

$(RT): $(RUST_SOURCES)
	cargo build --release --bin hsarnn-rt

$(PY):
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(VENV)/.maturin: pyproject.toml | $(PY)
	$(PY) -m pip install --quiet "$(MATURIN)"
	touch $@

# maturin develop installs the pinned dependencies (with the dev extras), builds
# the native module in release mode and links the pure-Python packages editable.
$(VENV)/.built: $(VENV)/.maturin pyproject.toml $(RUST_SOURCES)
	VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin develop --release --extras dev --quiet
	touch $@

# pytest spreads the tests over one worker per core (pytest-xdist), each on one torch thread so that the
# workers do not oversubscribe the cores: the suite is many small CPU-bound tests, none of them timed.
TEST_WORKERS ?= auto
test: setup
	cargo test --release
	OMP_NUM_THREADS=1 $(PY) -m pytest -n $(TEST_WORKERS)

# Demonstrations in the simulator -> train (quick preset, on the shipped HSARNN's vision, frozen, as the shipped
# HSARNNST was: only the core trains, which fits 15 minutes on a 2-core CPU without native bfloat16) -> export
# the artifact -> replay over the recordings -> the same artifact in the Rust engine without Python -> latency
# against the peers ->
# the shipped HSARNNST (models/) in closed loop in the simulator at 3x speed at all five positions, on the joint
# input blend its record models/hsarnnst.json deploys ->
# its hand-trajectory spread.
demo: setup
	@test -f $(DEMO)/data/joints.npy || $(VENV)/bin/hsarnn collect --out $(DEMO)/data
	$(VENV)/bin/hsarnn train --model hsarnnst --data $(DEMO)/data --out $(DEMO)/run --preset quick --vision-from models/hsarnn.safetensors --resume
	$(VENV)/bin/hsarnn export $(DEMO)/run/checkpoint --out $(DEMO)/hsarnnst.safetensors
	$(VENV)/bin/hsarnn replay --model $(DEMO)/hsarnnst.safetensors --data $(DEMO)/data --out $(DEMO)/replay
	$(RT) replay --model $(DEMO)/hsarnnst.safetensors --data $(DEMO)/data --mode control > $(DEMO)/rt_replay.txt
	tail -n 1 $(DEMO)/rt_replay.txt
	$(VENV)/bin/hsarnn bench --model $(DEMO)/hsarnnst.safetensors --threads 1 --out $(DEMO)/bench
	$(VENV)/bin/hsarnn eval --model models/hsarnnst.safetensors --speed 3 --trials 2 --out $(DEMO)/eval
	$(VENV)/bin/hsarnn analyze --trajectories $(DEMO)/eval/trajectories --out $(DEMO)/analysis

# The four shipped models (models/*.safetensors, records in models/*.json): the demonstrations, HSARNN's vision
# phase (FREEZE epochs, both cores), then the four trainings side by side with one thread each, SARNN, SARNNST
# and HSARNNST on HSARNN's vision, frozen (--vision-from; their own attention collapses: README, "The ladder",
# fourth sitting), each ending with its best weights by closed-loop success in its run directory (`hsarnn ship`
# copies them to models/). EPOCHS is the length of the runs, DECAY (MSE models) and ST_DECAY the epoch from which
# the learning rate falls to a tenth (over 3000 and 1500 epochs), FEEDBACK the epoch from which the ST models
# train on half their own predictions as joint input (scheduled sampling; README, "Training"); an interrupted run
# resumes from its checkpoint (models/README.md: going on from the shipped runs).
TRAIN   := runs/models
MODELS  := sarnn hsarnn sarnnst hsarnnst
EPOCHS  ?= 8000
FREEZE  ?= 150
DECAY   ?= 4000
ST_DECAY ?= 2500
FEEDBACK ?= 1500
VISION  := $(TRAIN)/hsarnn_vision.safetensors
RECIPE  := --preset paper --image-loss-share 0.25 --joint-noise 0.1 --window 50 --burn-in 10 --batch-size 4 --lr 3e-3 \
           --eval-every 250 --eval-speeds 1 --eval-trials 2
MSE_RECIPE := --lr-decay-start $(DECAY) --lr-decay-epochs 3000
ST_RECIPE  := --lr-decay-start $(ST_DECAY) --lr-decay-epochs 1500 --feedback 0.5 --feedback-start $(FEEDBACK) --feedback-ramp 200
models: setup
	@test -f $(TRAIN)/data/joints.npy || $(VENV)/bin/hsarnn collect --out $(TRAIN)/data --jitter 0.003
	@test -f $(VISION) || { $(VENV)/bin/hsarnn train --model hsarnn --data $(TRAIN)/data --out $(TRAIN)/hsarnn $(RECIPE) \
	    $(MSE_RECIPE) --freeze-vision-after $(FREEZE) --threads 2 --epochs $(FREEZE) --resume > $(TRAIN)/hsarnn_vision.log 2>&1 \
	  && $(VENV)/bin/hsarnn export $(TRAIN)/hsarnn/checkpoint --out $(VISION); }
	pids=; for m in $(MODELS); do \
	  OMP_NUM_THREADS=1 $(VENV)/bin/hsarnn train --model $$m --data $(TRAIN)/data --out $(TRAIN)/$$m $(RECIPE) --threads 1 \
	    $$(case $$m in hsarnn) echo $(MSE_RECIPE) --freeze-vision-after $(FREEZE);; sarnn) echo $(MSE_RECIPE) --vision-from $(VISION);; \
	                   *st) echo $(ST_RECIPE) --vision-from $(VISION);; esac) \
	    --epochs $(EPOCHS) --resume > $(TRAIN)/$$m.log 2>&1 & pids="$$pids $$!"; \
	done; for p in $$pids; do wait $$p || { tail -n 5 $(TRAIN)/*.log; exit 1; }; done
	for m in $(MODELS); do $(VENV)/bin/hsarnn ship $(TRAIN)/$$m --out models/$$m || exit 1; done

# The paper's Table 1 and Fig. 2 from the shipped models: each at 3x with 10 trials per position (Table 1),
# at 1x, 2x, 4x and 5x with SWEEP_TRIALS per position (success against speed), and the hand spread at 3x.
TABLE1  := runs/table1
SWEEP_TRIALS ?= 2
table1: setup
	for m in $(MODELS); do \
	  $(VENV)/bin/hsarnn eval --model models/$$m.safetensors --speed 3 --trials 10 --out $(TABLE1)/3x || exit 1; \
	done
	$(VENV)/bin/hsarnn sweep $(foreach m,$(MODELS),models/$(m).safetensors) --speeds 1,2,4,5 \
	  --trials $(SWEEP_TRIALS) --out $(TABLE1)
	$(VENV)/bin/hsarnn analyze --trajectories $(TABLE1)/3x/trajectories --out $(TABLE1)/analysis
	cat $(TABLE1)/3x/table.md $(TABLE1)/sweep.md $(TABLE1)/analysis/spread.md

# The artifact fuzzer for FUZZ_SECONDS instead of make test's fixed 20,000 cases (tests/fuzz_artifacts.rs);
# a case that panics lands in target/fuzz-found/. cargo-fuzz would need a nightly toolchain.
FUZZ_SECONDS ?= 600
FUZZ_SEED ?= 7
fuzz:
	HSARNN_FUZZ_SECONDS=$(FUZZ_SECONDS) HSARNN_FUZZ_SEED=$(FUZZ_SEED) cargo test --release --test fuzz_artifacts -- --nocapture

# The deployment loop's timing: hsarnn-rt run at 30 Hz for 10,000 steps with a busy loop on the other core
# (README, "The deployment loop"); RT_FLAGS=--realtime runs the control process under SCHED_FIFO.
rt-bench: setup
	@test -f $(TRAIN)/data/joints.npy || $(VENV)/bin/hsarnn collect --out $(TRAIN)/data --jitter 0.003
	$(VENV)/bin/hsarnn rt-bench --model models/hsarnnst.safetensors --data $(TRAIN)/data --steps 10000 --rate 30 \
	  $(RT_FLAGS) --out runs/rt_bench

clean:
	rm -rf $(VENV) target $(DEMO)

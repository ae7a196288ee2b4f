# The two commands: `make demo` and `make test`. Each does its own set-up on a
# fresh machine (virtual environment, pinned packages, release build of the
# Rust extension) and is quick when nothing changed.

VENV    := .venv
PY      := $(VENV)/bin/python
MATURIN := $(shell sed -n 's/.*"\(maturin==[^"]*\)".*/\1/p' pyproject.toml | head -n 1)
RUST_SOURCES := $(shell find src -name '*.rs') Cargo.toml
DEMO    := demo_out

RT      := target/release/hsarnn-rt

.PHONY: setup system demo test table1 clean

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

test: setup
	cargo test --release
	$(PY) -m pytest

# Demonstrations in the simulator -> train (quick preset) -> export the artifact -> replay over the
# recordings -> the same artifact in the Rust engine without Python -> latency against the peers ->
# the shipped HSARNNST (models/) in closed loop in the simulator at 3x speed at all five positions ->
# its hand-trajectory spread.
demo: setup
	@test -f $(DEMO)/data/joints.npy || $(VENV)/bin/hsarnn collect --out $(DEMO)/data
	$(VENV)/bin/hsarnn train --model hsarnnst --data $(DEMO)/data --out $(DEMO)/run --preset quick --resume
	$(VENV)/bin/hsarnn export $(DEMO)/run/checkpoint --out $(DEMO)/hsarnnst.safetensors
	$(VENV)/bin/hsarnn replay --model $(DEMO)/hsarnnst.safetensors --data $(DEMO)/data --out $(DEMO)/replay
	$(RT) replay --model $(DEMO)/hsarnnst.safetensors --data $(DEMO)/data --mode control > $(DEMO)/rt_replay.txt
	tail -n 1 $(DEMO)/rt_replay.txt
	$(VENV)/bin/hsarnn bench --model $(DEMO)/hsarnnst.safetensors --threads 1 --out $(DEMO)/bench
	$(VENV)/bin/hsarnn eval --model models/hsarnnst.safetensors --speed 3 --trials 2 --out $(DEMO)/eval
	$(VENV)/bin/hsarnn analyze --trajectories $(DEMO)/eval/trajectories --out $(DEMO)/analysis

# The paper's Table 1 and Fig. 2 for the four models (README, "Table 1"): two demonstrations per taught
# position, the four trainings side by side with one thread each (a little more throughput on 2 cores
# than one after another), then each model at 3x speed, 10 trials per position. EPOCHS=800 is the
# paper preset in full (about 9 hours here). Interrupted trainings resume.
TABLE1  := runs/table1
MODELS  := sarnn hsarnn sarnnst hsarnnst
EPOCHS  ?= 150
table1: setup
	@test -f $(TABLE1)/data/joints.npy || $(VENV)/bin/hsarnn collect --out $(TABLE1)/data --per-position 2 --jitter 0.003
	pids=; for m in $(MODELS); do \
	  OMP_NUM_THREADS=1 $(VENV)/bin/hsarnn train --model $$m --data $(TABLE1)/data --out $(TABLE1)/$$m \
	    --preset paper --epochs $(EPOCHS) --threads 1 --resume > $(TABLE1)/$$m.log 2>&1 & pids="$$pids $$!"; \
	done; for p in $$pids; do wait $$p || { tail -n 5 $(TABLE1)/*.log; exit 1; }; done
	for m in $(MODELS); do \
	  $(VENV)/bin/hsarnn export $(TABLE1)/$$m/checkpoint --out $(TABLE1)/$$m.safetensors && \
	  $(VENV)/bin/hsarnn eval --model $(TABLE1)/$$m.safetensors --speed 3 --trials 10 --out $(TABLE1)/eval || exit 1; \
	done
	$(VENV)/bin/hsarnn analyze --trajectories $(TABLE1)/eval/trajectories --out $(TABLE1)/analysis
	cat $(TABLE1)/eval/table.md $(TABLE1)/analysis/spread.md

clean:
	rm -rf $(VENV) target $(DEMO)

# The two quick-start targets (see README): `make demo` and `make test`.
# Everything installs into .venv from the package registries, by these files alone.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
RUST_SOURCES := $(shell find crates -name '*.rs' -o -name Cargo.toml) Cargo.toml
SHARED := ../shared/data

.PHONY: demo test lint test-rust test-python bench build clean

$(VENV)/bin/maturin:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip 'maturin>=1.7,<2'

# Builds the Rust extension (release) and installs the package in editable mode with
# its dependencies and the dev tools; again whenever a Rust source or pyproject changes.
EXT_STAMP := $(VENV)/.extension
$(EXT_STAMP): $(VENV)/bin/maturin pyproject.toml $(RUST_SOURCES)
	VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin develop --release --quiet --extras dev,sim
	touch $@

build: $(EXT_STAMP)

# The main job on the bundled simulated experiments (a Franka Panda grasping on an open
# table, among clutter and in a shelf; examples/make_sim_data.py made them).
SIM_DATA := examples/data/sim
demo: build
	$(VENV)/bin/robomem tasks $(SIM_DATA)/experiment-open/cram_log.owl --context GRASP
	$(VENV)/bin/robomem ingest $(SIM_DATA)/experiment-open $(SIM_DATA)/experiment-cluttered \
	  $(SIM_DATA)/experiment-shelf --task GRASP --frame panda_hand --reference panda_link0 \
	  -o demo-output/episodes --mode overwrite
	@echo "episodes written to demo-output/episodes (read them with robomem.read_episodes)"

test: build lint test-rust test-python

test-rust:
	cargo test --workspace --quiet

test-python: build
	$(PY) -m pytest -q

lint: build
	cargo fmt --all --check
	cargo clippy --workspace --all-targets --quiet -- -D warnings
	$(VENV)/bin/ruff check python tests benches examples
	$(VENV)/bin/ruff format --check python tests benches examples
	$(VENV)/bin/mypy
	$(PY) -m mypy.stubtest robomem._core

bench: build
	$(PY) benches/run.py

clean:
	rm -rf $(VENV) target demo-output

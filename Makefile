# The two quick-start targets (see README): `make demo` and `make test`.
# Everything installs into .venv from the package registries, by these files alone.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
RUST_SOURCES := $(shell find crates -name '*.rs' -o -name Cargo.toml) Cargo.toml
SHARED := ../shared/data

.PHONY: demo test lint test-rust test-python bench build clean

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

# Installs the package (building the Rust extension in release mode) and the dev tools.
$(STAMP): $(VENV)/bin/python pyproject.toml
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

# Rebuilds the extension when the Rust sources change.
build: $(STAMP) $(RUST_SOURCES)
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e . 2>/dev/null || \
	  $(PY) -m pip install --quiet --no-deps -e .
	@touch build

demo: build
	$(VENV)/bin/robomem ingest examples/data/pr2-grasp --task GRASP \
	  --frame r_wrist_roll_link --reference base_link -o demo-output/episodes
	$(VENV)/bin/robomem tasks examples/data/pr2-grasp/cram_log.owl --context GRASP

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
	rm -rf $(VENV) target build demo-output

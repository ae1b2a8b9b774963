# The two quick-start targets (see README): `make demo` and `make test`.
# Everything installs into .venv from the package registries, by these files alone.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
RUST_SOURCES := $(shell find crates -name '*.rs' -o -name Cargo.toml) Cargo.toml
SHARED := ../shared/data

.PHONY: demo test lint test-rust test-python test-setup bench bench-planning build clean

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
# table, among clutter and in a shelf; examples/make_sim_data.py made them): ingest, learn
# (cluster, average, store in the motion KB), recall for new grasp tasks, and the report
# (demo-output/report/index.html, with PNG files); examples/demo.py says what it does.
demo: build
	$(PY) examples/demo.py --output demo-output

test: build lint test-rust test-python

test-rust:
	cargo test --workspace --quiet

test-python: build test-setup
	$(PY) -m pytest -q

# tests/test_report.py opens the report in headless Chromium: Debian's package, installed
# here when it is missing (as root; quietly, its log kept in .venv/apt-chromium.log).
# Elsewhere (not root, or no apt-get) the browser tests skip and say why.
APT_LOG := $(VENV)/apt-chromium.log
test-setup:
	@if command -v chromium >/dev/null 2>&1; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "installing chromium (Debian's package) for tests/test_report.py"; \
	  mkdir -p $(VENV); \
	  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
	    apt-get install -y -qq chromium; } >$(APT_LOG) 2>&1 \
	  || { tail -n 20 $(APT_LOG); echo "could not install chromium"; exit 1; }; \
	else \
	  echo "chromium is missing (sudo apt-get install chromium): the browser tests will skip"; \
	fi

lint: build
	cargo fmt --all --check
	cargo clippy --workspace --all-targets --quiet -- -D warnings
	$(VENV)/bin/ruff check python tests benches examples
	$(VENV)/bin/ruff format --check python tests benches examples
	$(VENV)/bin/mypy
	$(PY) -m mypy.stubtest robomem._core

bench: build
	$(PY) benches/run.py

# The planning-time benchmark against OMPL (about 5 minutes): problems, seeds and scene
# parameters are fixed and printed by the bench.
bench-planning: build
	$(PY) benches/bench_planning.py

clean:
	rm -rf $(VENV) target demo-output

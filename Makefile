# The two quick-start targets (see README): `make demo` and `make test`.
# Everything installs into .venv from the package registries, by these files alone, and
# exactly as locked: uv.lock (every Python package, with hashes), Cargo.lock (every
# crate) and requirements-uv.txt (uv itself). docs/development.md says how to refresh them.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
UV_DIR := .uv
UV     := $(UV_DIR)/bin/uv
SHARED := ../shared/data
# uv uses the machine's Python (PYTHON) and never downloads one.
export UV_PYTHON_DOWNLOADS := never

.PHONY: demo test lint lint-rust lint-python test-rust test-python test-faults fuzz fuzz-smoke test-setup test-setup-ros \
	sync lock \
	test-latest bench bench-planning build clean

# uv, installed from its locked hashes by the machine's pip, beside the project's venv
# (uv sync keeps .venv exactly as the lock says, so uv does not live inside it).
$(UV): requirements-uv.txt
	rm -rf $(UV_DIR)
	$(PYTHON) -m pip install --quiet --root-user-action=ignore --no-deps --require-hashes \
	  --target $(UV_DIR) -r requirements-uv.txt

# .venv exactly as uv.lock says: the library, every extra (sim, bench), the dev group,
# and robomem itself, editable, its Rust extension built in release by the locked maturin
# (cargo --locked) at every sync, cargo compiling only what changed (about a second when
# nothing did), so every target that needs the venv runs this first.
sync: $(UV)
	@$(UV) lock --check --quiet --python $(PYTHON) || { \
	  echo "uv.lock does not match pyproject.toml: '$(UV) lock' locks the change alone," \
	    "'make lock' upgrades everything (docs/development.md)" >&2; exit 1; }
	$(UV) sync --locked --all-extras --python $(PYTHON)

build: sync

# The main job on the bundled simulated experiments (a Franka Panda grasping on an open
# table, among clutter and in a shelf; examples/make_sim_data.py made them): ingest, learn
# (cluster, average, store in the motion KB), recall for new grasp tasks, and the report
# (demo-output/report/index.html, with PNG files); examples/demo.py says what it does.
demo: sync
	$(PY) examples/demo.py --output demo-output

test: sync lint test-rust test-python fuzz-smoke

test-rust:
	cargo test --workspace --locked --quiet

# Coverage-guided fuzzing of the readers of user files (atheris; fuzz/run.py): each
# target FUZZ_SECONDS (10 minutes) in make fuzz; in make test a smoke run of about 30 s
# each, of fixed executions from a fixed seed (nearly the same on every machine). A finding is
# kept in .fuzz/findings/<target> and fails the run.
# The Rust targets build with cargo fuzz, installed here (its own lock) from crates.io.
FUZZ_SECONDS ?= 600
CARGO_FUZZ := .cargo-tools/bin/cargo-fuzz
$(CARGO_FUZZ):
	cargo install cargo-fuzz --version 0.13.2 --locked --root .cargo-tools --quiet

fuzz: $(SYNC) $(CARGO_FUZZ)
	$(PY) fuzz/run.py --seconds $(FUZZ_SECONDS)

fuzz-smoke: $(SYNC) $(CARGO_FUZZ)
	$(PY) fuzz/run.py --smoke

# The stores under faults at length: 50 kill -9 runs each of ingest, learn and KB import
# (tests/test_store_faults.py; make test runs 10 of each).
test-faults: $(SYNC)
	ROBOMEM_FAULT_RUNS=50 $(PY) -m pytest -q -p no:cacheprovider tests/test_store_faults.py

# The Python lint and test recipes run in VENV after SYNC: test-latest runs them in its
# own venv, which nothing syncs.
# The test files run on TEST_JOBS processes (pytest-xdist, a file's tests on one of
# them, its fixtures made once): on this 2-core machine kind, 13 minutes instead of 19,
# as most slow tests wait on servers, ROS nodes and replays at the logged rate.
SYNC ?= sync
TEST_JOBS ?= 2
test-python: $(SYNC) test-setup test-setup-ros
	$(PY) -m pytest -q -n $(TEST_JOBS) --dist loadfile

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

lint: lint-rust lint-python

lint-rust:
	cargo fmt --all --check
	cargo clippy --workspace --all-targets --locked --quiet -- -D warnings

lint-python: $(SYNC)
	$(VENV)/bin/ruff check python tests benches examples fuzz
	$(VENV)/bin/ruff format --check python tests benches examples fuzz
	$(VENV)/bin/mypy
	$(PY) -m mypy.stubtest robomem._core

# Refresh the locks to the newest releases: uv itself first, then uv.lock. Run
# `make test-latest` before (it tries what a fresh resolution gives) and `make test` after.
lock: $(UV)
	echo uv | $(UV) pip compile - --no-config --universal --generate-hashes --upgrade --quiet \
	  --custom-compile-command "make lock" -o requirements-uv.txt
	$(MAKE) $(UV)
	$(UV) lock --upgrade --python $(PYTHON)

# Resolves afresh, ignoring uv.lock, into throw-away venvs under LATEST, and runs every
# lint and test there: what `make lock` would bring. The type check runs twice, once
# beside the benchmark peers (which cap numpy through numba) and once with the library's
# own dependencies alone, so that neither numpy passes unchecked.
LATEST ?= $(or $(TMPDIR),/tmp)/robomem-latest
test-latest: $(UV) test-setup
	rm -rf $(LATEST)
	$(UV) venv --quiet --python $(PYTHON) $(LATEST)/all
	$(UV) pip install --quiet --python $(LATEST)/all/bin/python \
	  -r pyproject.toml --all-extras --group dev
	CARGO_TARGET_DIR=$(LATEST)/target $(UV) pip install --quiet \
	  --python $(LATEST)/all/bin/python --no-deps --no-build-isolation \
	  --refresh-package robomem -e .
	$(UV) pip list --python $(LATEST)/all/bin/python
	$(UV) venv --quiet --python $(PYTHON) $(LATEST)/lib
	$(UV) pip install --quiet --python $(LATEST)/lib/bin/python \
	  -r pyproject.toml --extra sim --group dev
	@echo "type check, the library's dependencies alone:"
	@$(UV) pip list --python $(LATEST)/lib/bin/python | grep -E '^(numpy|scipy|mypy) '
	$(LATEST)/lib/bin/mypy
	$(MAKE) --no-print-directory lint-python test-python VENV=$(LATEST)/all SYNC=

bench: sync
	$(PY) benches/run.py

# The planning-time benchmark against OMPL (about 5 minutes): problems, seeds and scene
# parameters are fixed and printed by the bench.
bench-planning: sync
	$(PY) benches/bench_planning.py

clean:
	rm -rf $(VENV) $(ROS_VENV) $(UV_DIR) target demo-output .fuzz .cargo-tools fuzz/rust/target

# tests/ros/ run a real roscore and rospy: Debian's ROS 1 packages, which install for
# Debian's own /usr/bin/python3 (installed here when missing, as root, quietly, the log in
# .venv/apt-ros.log; elsewhere tests/ros/ skip and say why). ROS_VENV is made from that
# Python with its site packages (rospy and the messages) and holds the lock's own
# dependencies and the sim extra (pybullet and OMPL, for the node's plans), hashes checked; robomem itself comes from python/, whose abi3 core the
# sync built. Measured here: the packages in 37 s (75 of them), the venv in 2 s.
ROS_PY    := /usr/bin/python3
ROS_VENV  := .venv-ros
ROS_DEBS  := ros-core python3-rospy python3-rosbag python3-std-msgs python3-geometry-msgs \
             python3-tf2-msgs python3-nav-msgs python3-trajectory-msgs python3-sensor-msgs
ROS_PROBE := import rospy, rosgraph, nav_msgs.srv, tf2_msgs.msg, trajectory_msgs.msg, \
             sensor_msgs.msg
test-setup-ros: $(UV)
	@if command -v roscore >/dev/null 2>&1 && $(ROS_PY) -c "$(ROS_PROBE)" 2>/dev/null; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "installing ROS 1 (Debian's packages) for tests/ros/"; \
	  mkdir -p $(VENV); \
	  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
	    apt-get install -y -qq --no-install-recommends $(ROS_DEBS); } >$(VENV)/apt-ros.log 2>&1 \
	  || { tail -n 20 $(VENV)/apt-ros.log; echo "could not install ROS 1"; exit 1; }; \
	else \
	  echo "ROS 1 is missing (apt-get install $(ROS_DEBS)): tests/ros/ will skip"; \
	fi
	@if [ -x $(ROS_PY) ] && $(ROS_PY) -c "$(ROS_PROBE)" 2>/dev/null; then \
	  [ -x $(ROS_VENV)/bin/python ] || $(ROS_PY) -m venv --system-site-packages $(ROS_VENV); \
	  $(UV) export --locked --no-dev --no-emit-project --extra sim \
	    --format requirements-txt --quiet \
	    | $(UV) pip install --quiet --require-hashes --python $(ROS_VENV)/bin/python -r -; \
	fi

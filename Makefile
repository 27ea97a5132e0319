# The two entry points of the README. Both build their own virtual environment in .venv
# from nothing but python3 (>= 3.11), so they work on a fresh machine.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
OUT ?= results

.PHONY: demo test test-loaded test-heavy lint typecheck unit browser docs bench bench-ik bench-tasks bench-collision bench-tune bench-cluster stress stress-tasks stress-wholebody stress-collision fuzz clean

# Without pip: ensurepip takes 2.5 s of CPU that demo does not need (uv installs its
# packages); the targets that install with pip put it in first (VENV_PIP).
$(BIN)/python:
	$(PYTHON) -m venv --without-pip $(VENV)

# The venv's pip, installed where it is missing (about 2.5 s of CPU, once).
VENV_PIP := { $(BIN)/python -m pip --version >/dev/null 2>&1 || \
	$(BIN)/python -m ensurepip --default-pip >/dev/null; } && $(BIN)/python -m pip

# [qp] (daqp, one small wheel): reproduce's weighted hard-limit run of claim 3 needs it.
# uv installs the same wheels in about 1 s of CPU where pip takes 7 s; $(PYTHON)'s own pip
# puts uv into the venv (--python, about 1.5 s); where that cannot (no pip there, no uv
# wheel, an index only pip is configured for) the venv's pip does it all. Neither
# byte-compiles the installed files (pip's --no-compile, 5 of its 12 s of CPU otherwise):
# Python compiles the few modules pyclik imports on first use.
$(VENV)/.installed-base: pyproject.toml | $(BIN)/python
	{ $(PYTHON) -m pip --python $(BIN)/python install --quiet --no-compile uv && \
	  $(BIN)/uv pip install --quiet --python $(BIN)/python -e '.[qp]'; } || \
	  { $(VENV_PIP) install --quiet --no-compile -e '.[qp]'; }
	touch $@

# [ros] too: the tests run both ROS nodes end to end, and mypy checks them against rclpy.
$(VENV)/.installed-dev: pyproject.toml | $(BIN)/python
	$(VENV_PIP) install --quiet -e '.[dev,ros]'
	touch $@ $(VENV)/.installed-base

demo: $(VENV)/.installed-base
	$(BIN)/pyclik reproduce --out $(OUT)
	@echo "Figures, metrics.json and report.md are in $(OUT)/"

$(VENV)/.installed-bench: pyproject.toml | $(BIN)/python
	$(VENV_PIP) install --quiet -e '.[bench]'
	touch $@

# Not part of test: timings on a shared machine are reported, never asserted. bench, bench-ik,
# bench-tasks, bench-collision, bench-tune, bench-cluster, stress, stress-tasks, stress-wholebody and stress-collision write their tables
# into docs/benchmarks.md, each between its section's markers.
bench: $(VENV)/.installed-bench
	$(BIN)/python benchmarks/bench.py

# Positional IK against RTB's ik_LM, TRAC-IK and pink: 10,000 targets per robot (a few minutes).
bench-ik: $(VENV)/.installed-bench
	$(BIN)/python benchmarks/bench_ik.py

# Stacks on trees against pink and mink, the same problems in one run (the dual-arm humanoid,
# the Panda, Talos standing, and the hands crossing with collision avoidance against mink).
bench-tasks: $(VENV)/.installed-bench
	$(BIN)/python benchmarks/bench_tasks.py

# The shapes' distances and Jacobian rows (capsules, spheres, boxes) in a compiled loop,
# beside coal's distances on the same 1,000 seeded poses per pair type.
bench-collision: $(VENV)/.installed-bench
	$(BIN)/python benchmarks/bench_distance.py

# Optuna's TPE and CMA-ES against the random search at equal budget (3,000 candidates, 3 seeds)
# on Set 2 and the Panda tracking a circle under its URDF limits (tens of minutes).
bench-tune: $(VENV)/.installed-bench
	$(BIN)/python benchmarks/bench_tune.py

# The stress suite's chunks in this process and over 1 and 2 local Ray workers ([cluster],
# in [dev]): throughput, Ray's overhead per chunk, and a 10^8-run sweep on paper.
bench-cluster: $(VENV)/.installed-dev
	$(BIN)/python benchmarks/bench_cluster.py

# The full stress suite (10,000 random SNS runs) and SNS batch throughput; make test runs 1,000.
stress: $(VENV)/.installed-base
	$(BIN)/python -m pyclik.stress --runs 10000 --throughput

# 10,000 random stacks on the humanoid, Talos's arms and the Panda, SNS and QP, through the
# compiled stack step (make test runs 1,000); Talos and the Panda come from example-robot-data.
stress-tasks: $(VENV)/.installed-dev
	$(BIN)/python -m pyclik.stress_stack --runs 10000

# 5,000 random hand targets while Talos and the G1 stand on both feet (contacts, balance and
# every URDF limit hard), SNS and QP (make test runs 200); both from example-robot-data.
stress-wholebody: $(VENV)/.installed-dev
	$(BIN)/python -m pyclik.stress_wholebody --runs 5000

# 10,000 random crossing hand targets on the dual-arm humanoid with CollisionLimit, SNS and QP:
# no pair inside the margin, no joint past a limit, no silent run (make test runs 100).
stress-collision: $(VENV)/.installed-dev
	$(BIN)/python -m pyclik.stress_collision --runs 10000

# Thousands of seeded mutations of valid files and flags through the CLI (make test runs 100):
# every case must end in exit 0 with finite outputs, 1 with a verdict, or 2 with one line.
fuzz: $(VENV)/.installed-dev
	$(BIN)/python tests/fuzzing.py --cases 3000

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

typecheck: $(VENV)/.installed-dev
	$(BIN)/mypy

# Both cores of the project's 2-core machines; a file's tests stay on one worker and the
# ROS end-to-end tests run one after another on one worker (--dist loadgroup, the groups
# of tests/conftest.py), so a module's fixtures are built once and no two controller and
# hardware pairs take the real-time scheduler from each other. The 20 slowest tests are
# listed at the end, where the suite's time goes.
unit: $(VENV)/.installed-dev
	$(BIN)/pytest -m "not heavy" -n 2 --dist loadgroup --durations=20

# The browser view's tests (tests/view/test_browser.py) drive Debian's Chromium headless:
# installed here where it is missing (apt-get, as root), so that make test runs on a fresh
# machine as it is.
browser:
	@command -v chromium >/dev/null || \
	  { apt-get update -qq && apt-get install -y -qq chromium >/dev/null; }

# The documentation site (mkdocs.yml, docs/): every warning fails it, a broken internal link
# or anchor among them; the site is written to site/.
docs: $(VENV)/.installed-dev
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

# The checks that take one core each (lint, types, the docs site) run side by side, their
# output kept apart; then the suite, which takes both.
test: browser
	@$(MAKE) --no-print-directory -j3 --output-sync=target lint typecheck docs
	@$(MAKE) --no-print-directory unit

# The ROS end-to-end tests on a loaded machine: two busy processes (one per core of the
# 2-core machine they were measured on) run beside them, so that a controller that lets
# its own work or the load delay its cycle fails here. The trap ends the busy processes
# whatever pytest does; the status is pytest's.
test-loaded: $(VENV)/.installed-dev
	@$(PYTHON) -c 'while True: pass' & one=$$!; \
	$(PYTHON) -c 'while True: pass' & two=$$!; \
	trap 'kill $$one $$two 2>/dev/null' EXIT INT TERM; \
	$(BIN)/pytest -s tests/ros/test_e2e_*.py

# The tests marked heavy, left out of make test for its time: two compile every kernel
# afresh in a process of its own (pyclik warmup into an empty cache; the built wheel installed
# into a new environment, running its examples and reproduce), 10-20 minutes together; one
# kills a Ray worker node mid-sweep (tests/test_cluster.py).
test-heavy: $(VENV)/.installed-dev
	$(BIN)/pytest -m heavy

clean:
	rm -rf $(VENV) $(OUT) site .mypy_cache .ruff_cache .pytest_cache

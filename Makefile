# Every target sets up .venv on first use, so a fresh clone needs nothing else.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
ROBOT ?= robots/minidelta.raff
comma := ,
# CI installs the robots extra too (example-robot-data, ~130 MB): the URDF robot tests need it there;
# and the reference extra (pinocchio), the URDF kinematics' second reference
EXTRAS := test$(if $(filter true,$(CI)),$(comma)robots$(comma)reference)
HOST ?= 127.0.0.1
PORT ?= 8080

.PHONY: run robots kernels test test-install bench check clean demo-spaceball demo-robot demo-task

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[$(EXTRAS)]'
	touch $(STAMP)

# ROBOT is a robot file or a URDF library robot (panda-urdf, ur5-urdf, talos_full-urdf, a1-urdf...: the 68
# names of `python -m cinegen_app.urdf.library --list`): the first use of one installs the robots extra
# (example-robot-data), then serves it with a gizmo on each end.
run: $(STAMP)
	@case '$(ROBOT)' in *-urdf) \
	  $(PY) -m cinegen_app.urdf.library '$(ROBOT)' >/dev/null 2>&1 || $(MAKE) --no-print-directory robots;; esac
	$(VENV)/bin/cinegen serve '$(ROBOT)' --host $(HOST) --port $(PORT)

# The optional robot library (example-robot-data: 68 arms, hands, legged robots, humanoids... with their meshes, ~130 MB).
robots: $(STAMP)
	$(PY) -m pip install -q -e '.[robots]'

# A fake Spaceball 4000 FLX on a pty (linked at /tmp/cinegen-spaceball) drives the RV-M1's
# flange; the fake device is stopped when the server exits (Ctrl-C included).
demo-spaceball: $(STAMP)
	@$(VENV)/bin/cinegen fake-device spaceball --link /tmp/cinegen-spaceball & fake=$$!; \
	trap 'kill $$fake 2>/dev/null; wait $$fake 2>/dev/null' EXIT; trap 'exit 130' INT TERM; \
	$(VENV)/bin/cinegen serve robots/rv-m1-spaceball.raff --host $(HOST) --port $(PORT)

# The simulated Panda as its own process on Zenoh (0.3 s latency each way) and the app driving it;
# robot-sim is stopped when the server exits (Ctrl-C included: the robot is stopped first).
demo-robot: $(STAMP)
	@$(VENV)/bin/cinegen robot-sim robots/panda.raff --latency 0.3 --thermal-time 10 --zenoh-listen tcp/127.0.0.1:7447 & sim=$$!; \
	trap 'kill $$sim 2>/dev/null; wait $$sim 2>/dev/null' EXIT; trap 'exit 130' INT TERM; \
	$(VENV)/bin/cinegen serve robots/panda.raff --host $(HOST) --port $(PORT) \
	  --driver zenoh --zenoh-connect tcp/127.0.0.1:7447

# The pick-and-place of docs/tasks.md: checked, then run on the simulated Panda (its own process
# on Zenoh) with no browser; robot-sim is stopped when the task ends (Ctrl-C is Stop).
demo-task: $(STAMP)
	$(VENV)/bin/cinegen task check robots/panda-table.raff robots/tasks/panda-pick.task.json
	@$(VENV)/bin/cinegen robot-sim robots/panda-table.raff --latency 0.1 --zenoh-listen tcp/127.0.0.1:7448 & sim=$$!; \
	trap 'kill $$sim 2>/dev/null; wait $$sim 2>/dev/null' EXIT; trap 'exit 130' INT TERM; \
	$(VENV)/bin/cinegen task run robots/panda-table.raff robots/tasks/panda-pick.task.json \
	  --driver zenoh --zenoh-connect tcp/127.0.0.1:7448

# The compiled kernels (numba), once, before the tests: about a minute on a new machine, with a
# progress line; a second or two when ~/.cache/cinegen/numba (CINEGEN_CACHE_DIR) has them.
kernels: $(STAMP)
	$(PY) -c 'import sys; from cinegen_app.engine.prepare import main; sys.exit(main())'

# First the layer contracts of pyproject.toml ([tool.importlinter], docs/architecture.md), then the suite.
# Includes tests/test_install.py: a wheel built from this checkout, installed into a fresh
# virtual environment, runs `cinegen check` and `cinegen serve` from another directory.
# Two workers, one test file each at a time (a file's module fixtures and its tests' order stay
# together), the browser files one after the other on one worker (tests/conftest.py).
# TEST_WORKERS=0 runs everything in one process.
TEST_WORKERS ?= 2
test: $(STAMP) kernels
	$(VENV)/bin/lint-imports
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadgroup --no-loadscope-reorder --durations=15

test-install: $(STAMP)
	$(PY) -m pytest -q -m install

bench: $(STAMP)
	$(PY) benchmarks/run.py

check: $(STAMP)
	$(VENV)/bin/cinegen check robots/*.raff

clean:
	rm -rf $(VENV) .pytest_cache test-artifacts build *.egg-info

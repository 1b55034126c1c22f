# Two commands on a fresh machine: `make demo` and `make test`. Both build .venv when it is
# missing (or when the pins changed) and re-use it otherwise.
SHELL := /bin/bash
PYTHON_BOOTSTRAP ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

# DDS stays on loopback unless the caller says otherwise; each graph gets its own domain
# (the test fixtures and the quadftc runner pick a free ROS_DOMAIN_ID themselves).
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp
export AMENT_PREFIX_PATH := $(abspath $(VENV))
export PYTHONDONTWRITEBYTECODE := 1
# Many small-matrix processes on 2 cores: BLAS threads only add contention.
export OPENBLAS_NUM_THREADS ?= 1
export OMP_NUM_THREADS ?= 1

.PHONY: venv test test-core test-integration demo bench lint lock clean

venv: $(STAMP)

$(STAMP): requirements.lock setup.py setup.cfg package.xml quadftc_ros/entry_points.py tools/install_venv_layout.py tools/warm_compiled.py
	@test -x $(PY) || $(PYTHON_BOOTSTRAP) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.lock
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	$(PY) tools/install_venv_layout.py $(VENV)
	$(PY) tools/warm_compiled.py
	@touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q --durations=15 test

# The unit tests (no DDS, no node processes); test/ mirrors the source tree.
test-core: $(STAMP)
	$(PY) -m pytest -q test/core test/nodes test/bag test/analysis \
		test/runner/test_scenario.py test/runner/test_runner_recording.py

test-integration: $(STAMP)
	$(PY) -m pytest -q test/integration

demo: $(STAMP)
	$(VENV)/bin/quadftc run emergency_landing --bag bags/demo_emergency_landing.mcap

bench: $(STAMP)
	for script in bench/*.py; do echo "== $$script"; $(PY) $$script || exit 1; done

lint: $(STAMP)
	$(VENV)/bin/ruff check quadftc_ros test bench tools

# Re-resolve the pins from requirements.in (needs the registry).
lock:
	rm -rf /tmp/quadftc-lock-venv && $(PYTHON_BOOTSTRAP) -m venv /tmp/quadftc-lock-venv
	/tmp/quadftc-lock-venv/bin/pip install --quiet -r requirements.in
	/tmp/quadftc-lock-venv/bin/pip freeze | grep -vE '^(rclpy|rcutils)==|^[a-z]+_[a-z_]+==' > requirements.lock.new
	mv requirements.lock.new requirements.lock

clean:
	rm -rf $(VENV) build *.egg-info

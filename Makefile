# The exo suite's commands. Each target sets up .venv (CPython 3.11) itself when it is missing
# or when the pinned requirements or a package's set-up files changed; otherwise it reuses it.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
PACKAGES := exo_msgs_py exo_description exo_controller exo_planner exo_hardware
SETUP_FILES := requirements.txt $(foreach p,$(PACKAGES),$(p)/setup.py $(p)/setup.cfg $(p)/package.xml)
# Every ROS process started from here stays on this machine and in its own domain.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export RMW_IMPLEMENTATION := rmw_fastrtps_cpp
PYTEST_ARGS ?=

.PHONY: all venv test stress demo bench clean

all: test

venv: $(STAMP)

$(STAMP): $(SETUP_FILES)
	@test -x $(PY) || { echo "== creating $(VENV) with $(PYTHON)"; $(PYTHON) -m venv $(VENV); }
	@echo "== installing pinned dependencies (requirements.txt)"
	@$(PY) -m pip install --quiet -r requirements.txt
	@echo "== installing the five packages (editable)"
	@$(PY) -m pip install --quiet --no-deps --no-build-isolation $(foreach p,$(PACKAGES),-e ./$(p))
	@echo "== compiling the numba kernels into their cache (about 20 s the first time)"
	@$(PY) -c 'import exo_controller'
	@touch $(STAMP)
	@echo "== $(VENV) ready"

test: $(STAMP)
	@$(PY) -m pytest $(PYTEST_ARGS)

stress: $(STAMP)
	@$(PY) -m pytest tests/e2e -k busy_machine $(PYTEST_ARGS)

demo: $(STAMP)
	@$(PY) demo/run_demo.py

bench: $(STAMP)
	@$(PY) benchmarks/run_all.py

clean:
	rm -rf $(VENV) build install log .pytest_cache demo_output

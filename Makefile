# ilc-motion: set-up, build, run and test. Every target builds what it needs.
SHELL := /bin/bash
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
STAMP := $(VENV)/.installed
ROS_ENV := scripts/ros_env.sh
SRC := $(shell find ros_ws/src -type f -not -path '*/__pycache__/*')
BUILD_STAMP := ros_ws/install/.built
BUILD_LOG := ros_ws/log/make_build.log
BUILD_LOG_TAIL := 40

# Arguments passed through to the experiment, e.g. make run ARGS="--iterations 10"
ARGS ?=

.PHONY: all check-python venv build run test unit integration bench soak clean distclean

all: build

# The venv: scripts/setup_venv.sh (one line per phase; pip's output in .venv/pip.log).
# PYTHON may be a path or a name (make test PYTHON=python3.12; pyenv versions are found
# too); a venv made with another Python is refused with a message, never mixed.
$(STAMP): requirements.txt requirements-tools.txt constraints.txt pyproject.toml \
    scripts/setup_venv.sh scripts/fix_wheel_cmake_paths.py | check-python
	@scripts/setup_venv.sh '$(PYTHON)' $(VENV)
	@touch $@

# Only when the caller chose PYTHON: is the existing venv made with it?
check-python:
ifneq ($(filter command line environment,$(origin PYTHON)),)
	@scripts/setup_venv.sh --check '$(PYTHON)' $(VENV)
endif

venv: $(STAMP)

# colcon's output goes to $(BUILD_LOG): on success only its 'Finished' lines are shown, on
# failure its last $(BUILD_LOG_TAIL) lines (the failing package's own error) and make
# stops with colcon's exit code, so a failed build is never stamped as done.
$(BUILD_STAMP): $(STAMP) $(SRC)
	@echo "colcon build (ros_ws) ..."
	@mkdir -p ros_ws/log; \
	if (cd ros_ws && ../$(ROS_ENV) colcon build --event-handlers console_cohesion- summary-) \
	    > $(BUILD_LOG) 2>&1; then \
	  grep -E '^Finished <<<' $(BUILD_LOG) || tail -n 3 $(BUILD_LOG); \
	else \
	  status=$$?; tail -n $(BUILD_LOG_TAIL) $(BUILD_LOG); \
	  echo "colcon build failed (exit $$status); full output: $(BUILD_LOG)" >&2; \
	  exit $$status; \
	fi
	@touch $@

build: $(BUILD_STAMP)

# The experiment (scripts/config/default_experiment.yaml: the paper's), then its report
# from the bags: runs/<run>/report/report.md and figures, its path printed last.
run: build
	$(ROS_ENV) python scripts/run_experiment.py $(ARGS)

test: build
	$(ROS_ENV) python -m pytest tests $(ARGS)

unit: build
	$(ROS_ENV) python -m pytest tests/unit $(ARGS)

integration: build
	$(ROS_ENV) python -m pytest tests/integration $(ARGS)

bench: build
	$(ROS_ENV) python benchmarks/run_benchmarks.py $(ARGS)

# Long run (not part of make test): make soak ARGS="--iterations 20"
soak: build
	$(ROS_ENV) python scripts/soak.py $(ARGS)

clean:
	rm -rf ros_ws/build ros_ws/install ros_ws/log

distclean: clean
	rm -rf $(VENV)

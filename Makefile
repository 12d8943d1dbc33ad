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

# Set-up timing (printed at the end of make run, ilc_motion/phase_timings.py):
# each set-up recipe this make runs appends "<MAKE_ID> <step> <nanoseconds>" to
# SETUP_TIMES; make run passes MAKE_ID, so only this make's set-up is counted.
MAKE_ID := $(shell date +%s%N)
SETUP_TIMES := ros_ws/log/setup_times.txt
now_ns = $$(date +%s%N)
# $(call setup_time,STEP,START_NS): append this make's time for STEP
setup_time = mkdir -p $(dir $(SETUP_TIMES)) && \
    echo "$(MAKE_ID) $(1) $$(( $(now_ns) - $(2) ))" >> $(SETUP_TIMES)

.PHONY: all check-python venv build run test unit integration bench soak clean distclean

all: build

# The venv: scripts/setup_venv.sh (one line per phase; pip's output in .venv/pip.log).
# PYTHON may be a path or a name (make test PYTHON=python3.12; pyenv versions are found
# too); a venv made with another Python is refused with a message, never mixed.
$(STAMP): requirements.txt requirements-tools.txt constraints.txt pyproject.toml \
    scripts/setup_venv.sh scripts/fix_wheel_cmake_paths.py scripts/uv_index_args.py | check-python
	@t0=$(now_ns); scripts/setup_venv.sh '$(PYTHON)' $(VENV) && $(call setup_time,venv,$$t0)
	@touch $@

# Only when the caller chose PYTHON: is the existing venv made with it?
check-python:
ifneq ($(filter command line environment,$(origin PYTHON)),)
	@scripts/setup_venv.sh --check '$(PYTHON)' $(VENV)
endif

venv: $(STAMP)

# The installed packages (ilc_motion included) are byte-compiled after the build (as the
# venv is, scripts/setup_venv.sh says why: no process compiles them again at its start).
# colcon's output goes to $(BUILD_LOG): on success only its 'Finished' lines are shown, on
# failure its last $(BUILD_LOG_TAIL) lines (the failing package's own error) and make
# stops with colcon's exit code, so a failed build is never stamped as done.
$(BUILD_STAMP): $(STAMP) $(SRC)
	@echo "colcon build (ros_ws) ..."
	@t0=$(now_ns); mkdir -p ros_ws/log; \
	if (cd ros_ws && ../$(ROS_ENV) colcon build --event-handlers console_cohesion- summary-) \
	    > $(BUILD_LOG) 2>&1; then \
	  grep -E '^Finished <<<' $(BUILD_LOG) || tail -n 3 $(BUILD_LOG); \
	  $(ROS_ENV) python -m compileall -q -j 0 ros_ws/install >/dev/null; \
	  $(call setup_time,build,$$t0); \
	else \
	  status=$$?; tail -n $(BUILD_LOG_TAIL) $(BUILD_LOG); \
	  echo "colcon build failed (exit $$status); full output: $(BUILD_LOG)" >&2; \
	  exit $$status; \
	fi
	@touch $@

build: $(BUILD_STAMP)

# The experiment (scripts/config/default_experiment.yaml: the paper's), then its report
# from the bags: runs/<run>/report/report.md and figures, its path printed last, just
# after the time each phase took (this make's set-up, start, trials, report).
run: export ILC_SETUP_TIMES = $(SETUP_TIMES)
run: export ILC_MAKE_ID = $(MAKE_ID)
run: build
	$(ROS_ENV) python scripts/run_experiment.py $(ARGS)

# The tests live beside their packages (ros_ws/src/<package>/test; ilc_motion/test/integration
# starts nodes and whole experiments). make test is colcon test: one pytest per package, one
# package after the other, its output as it runs; then colcon test-result lists every failed
# test, and make fails when a test failed or a package's tests could not run. ARGS go to
# every pytest (make test ARGS="-x -k recorder"; one word per argument).
COLCON := cd ros_ws && ../$(ROS_ENV) colcon
PYTEST_ARGS = $(if $(strip $(ARGS)),--pytest-args $(foreach a,$(ARGS),' $(a)'))
TEST_DIRS = $(wildcard ros_ws/src/*/test)
INTEGRATION_DIR := ros_ws/src/ilc_motion/test/integration

test: build
	@status=0; ($(COLCON) test --executor sequential --event-handlers console_direct+ \
	    --return-code-on-test-failure $(PYTEST_ARGS)) || status=$$?; \
	($(COLCON) test-result --verbose) || { [ $$status -ne 0 ] || status=1; }; exit $$status

# One pytest over the unit tests of every package, or over the integration tests alone.
unit: build
	$(ROS_ENV) python -m pytest $(TEST_DIRS) --ignore=$(INTEGRATION_DIR) $(ARGS)

integration: build
	$(ROS_ENV) python -m pytest $(INTEGRATION_DIR) $(ARGS)

bench: build
	$(ROS_ENV) python benchmarks/run_benchmarks.py $(ARGS)

# Long run (not part of make test): make soak ARGS="--iterations 20"
soak: build
	$(ROS_ENV) python scripts/soak.py $(ARGS)

clean:
	rm -rf ros_ws/build ros_ws/install ros_ws/log

distclean: clean
	rm -rf $(VENV)

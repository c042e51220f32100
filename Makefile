# The two commands of the README's quick start:
#   make reproduce   set up .venv and reproduce the paper's tables (ARGS="--quick" for the short run)
#   make test        set up .venv and run the test suite without the runs marked slow (what .ci/run calls first)
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
ARGS ?=
# test workers (pytest-xdist): one per core; JOBS=0 runs the tests in this process
JOBS ?= auto
# loadscope: a module's tests on one worker (its module fixtures built once); the long runs, few and
# unequal, go one test at a time to whichever worker is free (load)
DIST ?= loadscope
PYTEST = RL_LOGGING_LEVEL=WARNING $(BIN)/python -m pytest -q -n $(JOBS) --dist $(DIST)

# packages go in with uv (from PyPI, into the venv): the same versions pip resolves, in seconds
# instead of a minute and a half; torch first, pinned, from the CPU wheel on this machine's disk
# (WHEELS; an open range, or a machine without that wheel, pulls a multi-GB CUDA build)
WHEELS ?= /opt/wheels
UV = $(1)/bin/uv pip install -q --compile-bytecode --python $(1)/bin/python $(if $(wildcard $(WHEELS)),--find-links $(WHEELS))
$(VENV)/.installed: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q uv
	$(call UV,$(VENV)) "torch==2.13.0"
	$(call UV,$(VENV)) -e ".[test]"
	touch $@

# RLlib pins its own Gymnasium, so its client test runs in a venv of its own (optional; not in .ci/run)
RLLIB_VENV ?= .venv-rllib
$(RLLIB_VENV)/.installed: pyproject.toml
	$(PY) -m venv $(RLLIB_VENV)
	$(RLLIB_VENV)/bin/pip install -q uv
	$(call UV,$(RLLIB_VENV)) "torch==2.13.0"
	$(call UV,$(RLLIB_VENV)) -e ".[rllib]"
	touch $@

.PHONY: setup reproduce test test-slow test-ci-slow test-all bench test-rllib
setup: $(VENV)/.installed

reproduce: $(VENV)/.installed
	$(BIN)/dtlab reproduce $(ARGS)

# the edit-test loop: every test but the long end-to-end runs marked `slow`
test: $(VENV)/.installed
	$(PYTEST) -m "not slow" $(ARGS)

# the long end-to-end runs alone (example scripts, client recipes, the wheel install, Ray)
test-slow: DIST = load
test-slow: $(VENV)/.installed
	$(PYTEST) -m slow $(ARGS)

# what .ci/run runs after `make test`: the long runs less those marked `heavy`, the longest ones (the
# Ray cluster address, three seeds of a reproduction, the slew and eclipse export replays, ...)
test-ci-slow: DIST = load
test-ci-slow: $(VENV)/.installed
	$(PYTEST) -m "slow and not heavy" $(ARGS)

test-all: $(VENV)/.installed
	$(PYTEST) $(ARGS)

bench: $(VENV)/.installed
	$(BIN)/dtlab bench $(ARGS)

test-rllib: $(RLLIB_VENV)/.installed
	RL_LOGGING_LEVEL=WARNING $(RLLIB_VENV)/bin/python -m pytest -q tests/test_rllib.py $(ARGS)

# The two commands of the README's quick start:
#   make reproduce   set up .venv and reproduce the paper's tables (ARGS="--quick" for the short run)
#   make test        set up .venv and run the test suite without the runs marked slow (what .ci/run calls first)
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
ARGS ?=
# test workers (pytest-xdist): one per core; JOBS=0 runs the tests in this process
JOBS ?= auto
PYTEST := RL_LOGGING_LEVEL=WARNING $(BIN)/python -m pytest -q -n $(JOBS) --dist loadscope

$(VENV)/.installed: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# torch first, pinned: the CPU wheel on this machine's disk (an open range pulls a multi-GB CUDA build)
	$(BIN)/pip install -q "torch==2.13.0"
	$(BIN)/pip install -q -e ".[test]"
	touch $@

# RLlib pins its own Gymnasium, so its client test runs in a venv of its own (optional; not in .ci/run)
RLLIB_VENV ?= .venv-rllib
$(RLLIB_VENV)/.installed: pyproject.toml
	$(PY) -m venv $(RLLIB_VENV)
	$(RLLIB_VENV)/bin/pip install -q --upgrade pip
	$(RLLIB_VENV)/bin/pip install -q "torch==2.13.0"
	$(RLLIB_VENV)/bin/pip install -q -e ".[rllib]"
	touch $@

.PHONY: setup reproduce test test-slow test-ci-slow test-all bench test-rllib
setup: $(VENV)/.installed

reproduce: $(VENV)/.installed
	$(BIN)/dtlab reproduce $(ARGS)

# the edit-test loop: every test but the long end-to-end runs marked `slow`
test: $(VENV)/.installed
	$(PYTEST) -m "not slow" $(ARGS)

# the long end-to-end runs alone (example scripts, client recipes, the wheel install, Ray)
test-slow: $(VENV)/.installed
	$(PYTEST) -m slow $(ARGS)

# what .ci/run runs after `make test`: the long runs less those marked `heavy`, the longest ones (the
# Ray cluster address, three seeds of a reproduction, the slew and eclipse export replays, ...)
test-ci-slow: $(VENV)/.installed
	$(PYTEST) -m "slow and not heavy" $(ARGS)

test-all: $(VENV)/.installed
	$(PYTEST) $(ARGS)

bench: $(VENV)/.installed
	$(BIN)/dtlab bench $(ARGS)

test-rllib: $(RLLIB_VENV)/.installed
	RL_LOGGING_LEVEL=WARNING $(RLLIB_VENV)/bin/python -m pytest -q tests/test_rllib.py $(ARGS)

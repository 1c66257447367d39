# Two entry points set everything up on a fresh machine:
#   make demo   -> end-to-end run on built-in defaults (writes runs/demo/)
#   make test   -> lint (ruff, mypy) then the whole test suite (slow tests included, as in CI)
# Both create .venv on first use. torch==2.13.0 is installed first so pip keeps
# the CPU build on machines that have it; the package's own requirement is a range.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: setup demo test test-fast lint bench doctor clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet "torch==2.13.0" || $(BIN)/python -m pip install --quiet "torch>=2.2"
	$(BIN)/python -m pip install --quiet -e ".[dev,ray,export,teleop,multiagent,rl]"
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/rc-testbed demo --out runs/demo

test: lint
	$(BIN)/python -m pytest -q

test-fast: lint
	$(BIN)/python -m pytest -q -m "not slow"

# The same checks as .pre-commit-config.yaml: lint, format, types (strict on data, world, fisheye).
lint: $(STAMP)
	$(BIN)/ruff check rc_testbed tests tools
	$(BIN)/ruff format --check rc_testbed tests tools
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/rc-testbed bench

doctor: $(STAMP)
	$(BIN)/rc-testbed doctor

clean:
	rm -rf $(VENV) runs .pytest_cache

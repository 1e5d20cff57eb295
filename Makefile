# Every target sets itself up on a fresh machine: a virtual environment in .venv, torch first
# (the CPU wheel; override with `make test TORCH_SPEC='torch==2.x'`), then the project.
PYTHON ?= python3
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
EXTRAS ?= dev,ray
BIN := $(VENV)/bin
STAMP := $(VENV)/.uavrl-installed

.PHONY: setup test lint reproduce reproduce-full bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q "$(TORCH_SPEC)"
	$(BIN)/python -m pip install -q -e ".[$(EXTRAS)]"
	touch $(STAMP)

setup: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint
	$(BIN)/python -m pytest -q -n 2

reproduce: $(STAMP)
	$(BIN)/uavrl reproduce --mode quick

reproduce-full: $(STAMP)
	$(BIN)/uavrl reproduce --mode full

bench: $(STAMP)
	$(BIN)/uavrl bench

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache .ruff_cache

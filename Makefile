# Every target sets itself up on a fresh machine: a virtual environment in .venv, torch first,
# then the project with the extras that target needs.
#   TORCH_SPEC   the torch requirement (default the CPU build of 2.13.0 where a local wheel has it)
#   TORCH_INDEX  an index for torch alone, e.g. https://download.pytorch.org/whl/cpu (torch's
#                CPU-only build on a machine without a local wheel; no CUDA download)
#   EXTRAS       extras of setup/lint/test (default dev,ray,tune: the tools, the Ray launcher and Optuna tests)
#   RUN_EXTRAS   extras of reproduce/bench (default none: no Ray, no test tools)
#   JOBS         parallel runs of reproduce (default 2)
#   REPRODUCE_FLAGS  how reproduce treats runs already on disk: --resume (default: continue them,
#                or do nothing when they are finished) or --overwrite (train them again)
# e.g. make test TORCH_SPEC='torch==2.5.1' TORCH_INDEX=https://download.pytorch.org/whl/cpu
PYTHON ?= python3
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
TORCH_INDEX ?=
EXTRAS ?= dev,ray,tune
RUN_EXTRAS ?=
JOBS ?= 2
REPRODUCE_FLAGS ?= --resume
BIN := $(VENV)/bin
STAMP := $(VENV)/.uavrl-installed

.PHONY: setup test lint reproduce reproduce-full bench clean

# $(call install,EXTRAS,STAMP): the venv, torch, then the project with EXTRAS
define install
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q $(if $(strip $(TORCH_INDEX)),--index-url $(TORCH_INDEX)) "$(TORCH_SPEC)"
	$(BIN)/python -m pip install -q -e "$(if $(strip $(1)),.[$(strip $(1))],.)"
	touch $(2) $(STAMP)
endef

$(VENV)/.uavrl-extras-dev: pyproject.toml
	$(call install,$(EXTRAS),$@)

$(VENV)/.uavrl-extras-run: pyproject.toml
	$(call install,$(RUN_EXTRAS),$@)

setup: $(VENV)/.uavrl-extras-dev

lint: $(VENV)/.uavrl-extras-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup --durations=25

reproduce: $(VENV)/.uavrl-extras-run
	$(BIN)/uavrl reproduce --mode quick --jobs $(JOBS) $(REPRODUCE_FLAGS)

reproduce-full: $(VENV)/.uavrl-extras-run
	$(BIN)/uavrl reproduce --mode full --jobs $(JOBS) $(REPRODUCE_FLAGS)

bench: $(VENV)/.uavrl-extras-run
	$(BIN)/uavrl bench

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache .ruff_cache

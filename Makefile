# The two commands of the README:
#   make repro   set up the environment (when missing) and run the pipeline (`dvc repro`)
#   make test    set up the environment (when missing) and run the test suite
# A profile:     make repro PROFILE=paper   (applies profiles/paper.yaml onto params.yaml first)

SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
BIN := $(abspath $(VENV))/bin
STAMP := $(VENV)/.installed
KERNEL := uavterrain
PROFILE ?=
PYTEST_ARGS ?=

export PATH := $(BIN):$(PATH)
export MPLBACKEND := Agg

.PHONY: setup repro test bench lab clean-env

$(STAMP): environment.txt pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r environment.txt
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	$(BIN)/python -m ipykernel install --sys-prefix --name $(KERNEL) --display-name "Python (uavterrain)"
	touch $(STAMP)

setup: $(STAMP)

repro: $(STAMP)
ifneq ($(PROFILE),)
	$(BIN)/uavterrain-profile apply $(PROFILE)
endif
	$(BIN)/dvc repro

test: $(STAMP)
	$(BIN)/python -m pytest $(PYTEST_ARGS)

bench: $(STAMP)
	for script in benchmarks/bench_*.py; do $(BIN)/python $$script || exit 1; done

lab: $(STAMP)
	$(BIN)/jupyter lab --notebook-dir=notebooks

clean-env:
	rm -rf $(VENV)

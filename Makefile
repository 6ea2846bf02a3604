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
PYTEST_ARGS ?= --durations=15

export PATH := $(BIN):$(PATH)
# Agg only for the processes that draw without a notebook; a stage's kernel draws inline (the
# runner sets its backend) and `make lab` gets no MPLBACKEND at all, so its figures show
lint test bench: export MPLBACKEND := Agg

.PHONY: setup repro lint test bench lab readme clean-env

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

# ruff (rule sets in pyproject.toml), and pylint's duplicate-code check over the package
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/pylint --rcfile=pyproject.toml src/uavterrain

test: lint
	$(BIN)/python -m pytest $(PYTEST_ARGS)

# the paper check's rendered blocks into README.md and docs/results.md (after `make repro`)
readme: $(STAMP)
	$(BIN)/python -c "from uavterrain.report.render import main; raise SystemExit(main())"

bench: $(STAMP)
	for script in benchmarks/bench_*.py; do $(BIN)/python $$script || exit 1; done

# JupyterLab at the repository root (notebooks/ beside reports/, figures/, tables/), with the
# project's settings defaults from jupyter/labconfig/ (a notebooks/*.py opens as a notebook):
# JUPYTER_CONFIG_PATH adds that folder to the search path, the user's own ~/.jupyter still rules
lab: $(STAMP)
	env -u MPLBACKEND JUPYTER_CONFIG_PATH="$(CURDIR)/jupyter$${JUPYTER_CONFIG_PATH:+:$$JUPYTER_CONFIG_PATH}" \
		$(BIN)/jupyter lab --ServerApp.root_dir="$(CURDIR)"

clean-env:
	rm -rf $(VENV)

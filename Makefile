# tetrad: `make` runs the demo (the default flight through every stage that exists),
# `make test` the test suite.  Both build .venv from pyproject.toml when it is missing
# or older than pyproject.toml.
.DELETE_ON_ERROR:
.DEFAULT_GOAL := demo
SHELL := /bin/bash

PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed
BIN := $(VENV)/bin
TETRAD := $(BIN)/tetrad
OUT := out

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q -e '.[test]'
	@touch $@

.PHONY: venv demo test bench clean
venv: $(STAMP)

demo: $(STAMP)
	@echo "demo: nothing to run yet"

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	@for b in bench/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(OUT)

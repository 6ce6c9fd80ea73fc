# tetrad: `make` runs the demo (the default flight through every stage), `make test`
# the test suite.  Both build .venv from pyproject.toml when it is missing or older
# than pyproject.toml.
#
# Every stage is a pattern rule over a flight folder out/NAME/ with real file
# dependencies: `make out/enroute-crows/tiltdrift.json` builds just what that needs,
# and after the tape changes only the stages downstream of it run again.
.DELETE_ON_ERROR:
.DEFAULT_GOAL := demo
.SECONDARY:
SHELL := /bin/bash

PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed
BIN := $(VENV)/bin
TETRAD := $(BIN)/tetrad
OUT := out
PLAN ?= triangle
FAULTS ?= typical
SEED ?= 1
# a stage that ran but reports a degraded result exits 1: the demo goes on, the user has the report
DEGRADED_OK = || test $$? -eq 1

# what the simulator is made of (a change re-simulates): the airborne side and the floors under it
NAVSIM_SRC := $(shell find navsim tetradcore tapeformat reference -name '*.py' -o -name '*.toml' -o -name '*.csv')
# what FLTST is made of (a change re-decodes)
FLTST_SRC := pipeline/fltst.py $(wildcard pipeline/decode/*.py) pipeline/fastrepair.py pipeline/tables.py pipeline/suspects.py

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q -e '.[test]'
	@touch $@

.PHONY: venv demo test bench clean faultstudy
venv: $(STAMP)

# --- the reduction chain, per flight folder --------------------------------------------
$(OUT)/%/tape.tap $(OUT)/%/truth.parquet: $(STAMP) $(NAVSIM_SRC)
	$(TETRAD) simulate $* -o $(OUT)/$* --seed $(SEED) --faults $(FAULTS)

$(OUT)/%/quicklook.txt: $(OUT)/%/tape.tap
	$(TETRAD) quicklook $< --every 60 > $@ $(DEGRADED_OK)

$(OUT)/%/state.parquet $(OUT)/%/fast.parquet $(OUT)/%/fltst.txt: $(OUT)/%/tape.tap $(FLTST_SRC)
	$(TETRAD) fltst $< -o $(OUT)/$* $(DEGRADED_OK)

$(OUT)/%/plots/yprgrf.png: $(OUT)/%/state.parquet $(OUT)/%/truth.parquet
	$(TETRAD) yprgrf $(OUT)/$* $(DEGRADED_OK)

$(OUT)/%/dme.parquet $(OUT)/%/residuals.parquet: $(OUT)/%/state.parquet
	$(TETRAD) dmetoo $(OUT)/$* $(DEGRADED_OK)

$(OUT)/%/plots/llplot.png: $(OUT)/%/state.parquet $(OUT)/%/dme.parquet
	$(TETRAD) llplot $(OUT)/$* $(DEGRADED_OK)

# laboratory runs (motion simulator, no DME): the error is the drift from the rest position
$(OUT)/%/tiltdrift.json: $(OUT)/%/residuals.parquet
	$(TETRAD) gtonyk $(OUT)/$* $(if $(filter lab-%,$*),--reference static --mode both) $(DEGRADED_OK)

$(OUT)/%/parity.parquet: $(OUT)/%/fast.parquet
	$(TETRAD) mygraf $(OUT)/$* $(DEGRADED_OK)

$(OUT)/%/foorea.csv: $(OUT)/%/fast.parquet
	$(TETRAD) foorea $(OUT)/$* $(DEGRADED_OK)

# --- the failure study: four short recordings, then the study over them ------------------
FS_ENVS := static sine-0.1hz sine-2hz flight
FS_DIRS := $(addprefix $(OUT)/fs-,$(FS_ENVS))

$(OUT)/fs-%/tape.tap $(OUT)/fs-%/truth.parquet: navsim/plans/faultstudy/%.toml $(STAMP) $(NAVSIM_SRC)
	$(TETRAD) simulate $< -o $(OUT)/fs-$* --seed $(SEED)

$(OUT)/faultstudy/faultstudy.csv: $(addsuffix /fast.parquet,$(FS_DIRS))
	$(TETRAD) faultstudy $(FS_DIRS) -o $(OUT)/faultstudy

faultstudy: $(OUT)/faultstudy/faultstudy.csv
	@sed -n '1,200p' $(OUT)/faultstudy/faultstudy.txt

FLIGHT_PRODUCTS = quicklook.txt state.parquet plots/yprgrf.png residuals.parquet \
	plots/llplot.png tiltdrift.json parity.parquet foorea.csv

demo: $(addprefix $(OUT)/$(PLAN)/,$(FLIGHT_PRODUCTS))
	@echo
	@echo "== $(OUT)/$(PLAN): quick look (first lines)"
	@head -n 12 $(OUT)/$(PLAN)/quicklook.txt
	@echo "== FLTST navigation performance"
	@cat $(OUT)/$(PLAN)/fltst.txt | sed -n '1,40p'
	@echo "== GTONYK"
	@cat $(OUT)/$(PLAN)/gtonyk.txt
	@echo
	@echo "plots: $$(ls $(OUT)/$(PLAN)/plots | tr '\n' ' ')"

# the whole suite, slow tests included, on both cores (pytest -m "not slow" is the quick loop)
test: $(STAMP)
	$(BIN)/python -m pytest -n 2 --dist loadfile

bench: $(STAMP)
	@for b in bench/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(OUT)

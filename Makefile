# tetrad: `make` runs the demo (the default flight through every stage), `make test`
# the test suite.  Both build .venv from pyproject.toml when it is missing or older
# than pyproject.toml.
#
# Every stage is a pattern rule over a flight folder with real file dependencies. A
# flight folder is named by what made it, out/PLAN-sSEED-FAULTS/ (out/triangle-s1-typical):
# `make out/enroute-crows-s3-harsh/tiltdrift.json` builds just what that needs, another
# seed or fault preset is another folder, and a change of the plan file or of the
# simulator's sources re-simulates. PLAN is a built-in plan (navsim/plans/NAME.toml) or a
# TOML file anywhere (its folder is named by the file's stem).
.DELETE_ON_ERROR:
.DEFAULT_GOAL := demo
.SECONDARY:
SHELL := /bin/bash

PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed
# every numba kernel compiled into its cache once per venv (tetrad warmup)
WARM_STAMP := $(VENV)/.warmed
BIN := $(VENV)/bin
TETRAD := $(BIN)/tetrad
OUT := out
PLAN ?= triangle
FAULTS ?= typical
SEED ?= 1
# a stage that ran but reports a degraded result exits 1: the demo goes on, the user has the report
DEGRADED_OK = || test $$? -eq 1

PLAN_NAME := $(basename $(notdir $(PLAN)))
FLIGHT := $(PLAN_NAME)-s$(SEED)-$(FAULTS)
# a flight folder's name (stem) -> its fault preset, seed, plan name and plan file
faults_of = $(lastword $(subst -, ,$1))
seed_of = $(patsubst s%,%,$(word $(words $(subst -, ,$1)),x $(subst -, ,$1)))
plan_of = $(patsubst %-s$(call seed_of,$1)-$(call faults_of,$1),%,$1)
plan_file = $(if $(and $(filter $(call plan_of,$1),$(PLAN_NAME)),$(wildcard $(PLAN))),$(PLAN),navsim/plans/$(call plan_of,$1).toml)

# what the simulator is made of (a change re-simulates): the airborne side and the floors under it
NAVSIM_SRC := $(shell find navsim tetradcore tapeformat reference -name '*.py' -o -name '*.toml' -o -name '*.csv')
# what FLTST is made of (a change re-decodes)
FLTST_SRC := pipeline/fltst.py $(wildcard pipeline/decode/*.py) pipeline/fastrepair.py pipeline/tables.py pipeline/suspects.py

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q -e '.[test]'
	@touch $@

# numba caches each compiled kernel next to its module (__pycache__, ignored by git); on a
# fresh clone the cache is empty and every process of the first make or test run would
# compile the same kernels (13-34 s each). The warm-up compiles them once, after the venv.
$(WARM_STAMP): | $(STAMP)
	$(TETRAD) warmup $(DEGRADED_OK)
	@touch $@

# JupyterLab (the optional 'lab' extra) in the same venv, so the notebooks' kernel
# ("python3", the venv's ipykernel) imports this checkout
LAB_STAMP := $(VENV)/.installed-lab
$(LAB_STAMP): $(STAMP)
	$(BIN)/python -m pip install -q -e '.[test,lab]'
	@touch $@

.PHONY: venv warmup demo test bench clean faultstudy lab campaign
venv: $(STAMP)
warmup: $(WARM_STAMP)

# JupyterLab on notebooks/ with the venv's kernel (Ctrl-C stops it)
lab: $(LAB_STAMP)
	$(BIN)/jupyter lab --notebook-dir=notebooks

# --- the reduction chain, per flight folder --------------------------------------------
.SECONDEXPANSION:
$(OUT)/%/tape.tap $(OUT)/%/truth.parquet: $$(call plan_file,$$*) $(STAMP) $(NAVSIM_SRC) | $(WARM_STAMP)
	$(TETRAD) simulate $(call plan_file,$*) -o $(OUT)/$* --seed $(call seed_of,$*) --faults $(call faults_of,$*)

$(OUT)/%/quicklook.txt: $(OUT)/%/tape.tap
	$(TETRAD) quicklook $< --every 60 > $@ $(DEGRADED_OK)

$(OUT)/%/state.parquet $(OUT)/%/fast.parquet $(OUT)/%/fltst.txt: $(OUT)/%/tape.tap $(FLTST_SRC)
	$(TETRAD) fltst $< -o $(OUT)/$* $(DEGRADED_OK)

$(OUT)/%/plots/yprgrf.png: $(OUT)/%/state.parquet $(OUT)/%/truth.parquet $(OUT)/%/residuals.parquet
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

$(OUT)/%/foorea-gyro2.csv: $(OUT)/%/fast.parquet
	$(TETRAD) foorea $(OUT)/$* $(DEGRADED_OK)

# the flight report: one self-contained page over everything above (open it in a browser)
REPORT_INPUTS = quicklook.txt state.parquet plots/yprgrf.png residuals.parquet plots/llplot.png \
	tiltdrift.json parity.parquet foorea-gyro2.csv
$(OUT)/%/report.html: $$(addprefix $(OUT)/%/,$$(REPORT_INPUTS)) pipeline/report.py
	$(TETRAD) report $(OUT)/$* $(DEGRADED_OK)

# --- the failure study: four short recordings, then the study over them ------------------
FS_ENVS := static sine-0.1hz sine-2hz flight
FS_DIRS := $(addprefix $(OUT)/fs-,$(FS_ENVS))

$(OUT)/fs-%/tape.tap $(OUT)/fs-%/truth.parquet: navsim/plans/faultstudy/%.toml $(STAMP) $(NAVSIM_SRC) | $(WARM_STAMP)
	$(TETRAD) simulate $< -o $(OUT)/fs-$* --seed $(SEED)

$(OUT)/faultstudy/faultstudy.csv: $(addsuffix /fast.parquet,$(FS_DIRS))
	$(TETRAD) faultstudy $(FS_DIRS) -o $(OUT)/faultstudy

faultstudy: $(OUT)/faultstudy/faultstudy.csv
	@sed -n '1,200p' $(OUT)/faultstudy/faultstudy.txt

# --- the whole 1977-80 program (docs/campaign.md): every row of the campaign file,
# simulated and reduced on a local dask cluster, resumably (a flight whose outputs are newer
# than its plan.toml is not redone); exit 1 (some flight degraded or failed) goes on
CAMPAIGN_WORKERS ?= 2
campaign: $(STAMP) | $(WARM_STAMP)
	$(TETRAD) campaign -o $(OUT)/campaign --workers $(CAMPAIGN_WORKERS) $(DEGRADED_OK)
	@sed -n '/^PROGRAM STATISTICS/,/^$$/p' $(OUT)/campaign/campaign.txt

# the demo: the plan's folder through every stage after the simulation in one `tetrad run`
# (the imports paid once, independent stages side by side on two cores; a stage whose
# outputs are newer than its inputs and code is not run again, as the rules above decide,
# so they agree on what is up to date), and out/PLAN as a link to the last one made (the
# notebooks read it)
demo: $(OUT)/$(FLIGHT)/tape.tap
	$(TETRAD) run $(OUT)/$(FLIGHT) $(DEGRADED_OK)
	@if test -L $(OUT)/$(PLAN_NAME) -o ! -e $(OUT)/$(PLAN_NAME); then ln -sfn $(FLIGHT) $(OUT)/$(PLAN_NAME); fi
	@echo
	@echo "== $(OUT)/$(FLIGHT): quick look (first lines)"
	@head -n 12 $(OUT)/$(FLIGHT)/quicklook.txt
	@echo "== FLTST navigation performance"
	@cat $(OUT)/$(FLIGHT)/fltst.txt | sed -n '1,40p'
	@echo "== GTONYK"
	@cat $(OUT)/$(FLIGHT)/gtonyk.txt
	@echo
	@echo "plots ($(OUT)/$(FLIGHT)/plots): $$(ls $(OUT)/$(FLIGHT)/plots | tr '\n' ' ')"
	@echo "flight report (open in a browser): $(OUT)/$(FLIGHT)/report.html"

# the whole suite, slow tests included, on both cores (pytest -m "not slow" is the quick loop)
test: $(STAMP) | $(WARM_STAMP)
	$(BIN)/python -m pytest -n 2 --dist loadfile

# every bench (quick mode), one summary table; bench/all.py --help for the long ones
bench: $(STAMP) | $(WARM_STAMP)
	$(BIN)/python bench/all.py

clean:
	rm -rf $(OUT)

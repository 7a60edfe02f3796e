# One command each for a fresh machine (Linux, Python >= 3.11 with venv):
#   make main    set up .venv and run the main job (results in results/)
#   make test    set up .venv and run the test suite
#   make bench   set up .venv and run the benchmarks (writes docs/benchmarks.md)
#   make interop / make campaign-bench   third-party masters / Dask campaigns (docs/interop.md, docs/campaigns.md)
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed

.PHONY: setup main test bench interop campaign-bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

setup: $(STAMP)

# The main job: take the shipped reference gain table (default grid) and build the FMUs when
# missing or stale (into fmus/), co-simulate the S-manoeuvre of Table I with the fmpy master, and
# write results/s_manoeuvre/ (results.csv, summary.json, figures/).
main: $(STAMP)
	$(BIN)/gsfmu run scenarios/s_manoeuvre.toml -o results/s_manoeuvre

# Two test processes (pytest-xdist; a file's tests stay together, so module fixtures are made
# once): 10.4 min against 17.5 min in one process on 2 cores (docs/benchmarks.md "Test suite").
# --durations=20: every run ends with its 20 slowest tests.
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadfile --durations=20

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py $(BENCH_ARGS)

interop: $(STAMP)
	$(BIN)/python benchmarks/interop.py scenarios/s_manoeuvre.toml
	$(BIN)/python benchmarks/interop.py scenarios/s_manoeuvre_ramped.toml

campaign-bench: $(STAMP)
	$(BIN)/python benchmarks/campaign.py $(BENCH_ARGS)

clean:
	rm -rf $(VENV) results build

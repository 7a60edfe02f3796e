# One command each for a fresh machine (Linux, Python >= 3.11 with venv):
#   make main    set up .venv and run the main job (results in results/)
#   make test    set up .venv and run the test suite
#   make bench   set up .venv and run the benchmarks (writes docs/benchmarks.md)
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed

.PHONY: setup main test bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

setup: $(STAMP)

# The main job.  It grows with the project (design -> build FMUs -> co-simulate the
# S-manoeuvre); today it trims the vehicle at the paper's six design points, designs the
# gain table there and builds the three FMUs into fmus/.
main: $(STAMP)
	$(BIN)/gsfmu trim --table-i -o results/trims.json
	$(BIN)/gsfmu design --grid paper -o results/gain_table.json
	$(BIN)/gsfmu build -o fmus --gain-table results/gain_table.json

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py $(BENCH_ARGS)

clean:
	rm -rf $(VENV) results build

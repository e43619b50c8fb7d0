# The two commands of the README: `make demo` flies a SITL mission end to end,
# `make test` runs lint, format check, strict mypy and the test suite.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench reproduce reliability clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/guidance demo --out out/demo

reproduce: $(STAMP)
	$(BIN)/guidance reproduce --out out/reproduce --beyond

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/pytest

reliability: $(STAMP)
	$(BIN)/pytest tests/test_reliability_*.py -s
	$(BIN)/python tests/reliability_report.py

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

clean:
	rm -rf $(VENV) out .mypy_cache .pytest_cache .ruff_cache .hypothesis

# dcl_sym — every target bootstraps its own virtual environment on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: verify test lint clean venv

venv: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

## verify: machine-check every claim of the paper; writes build/verify.json
verify: $(STAMP)
	$(BIN)/dcl-sym verify --out build

## test: the test suite (pytest's "no tests collected", exit 5, counts as failure)
test: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check dcl_sym tests

clean:
	rm -rf build .pytest_cache .ruff_cache

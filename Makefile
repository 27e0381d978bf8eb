# dcl_sym — every target bootstraps its own virtual environment on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: verify codegen firmware figures bench notebooks docs test lint clean venv

venv: $(STAMP)

# One line while it works; pip's output goes to $(LOG), shown only if the set-up fails.
LOG := $(VENV)/install.log

$(STAMP): pyproject.toml
	@echo "setting up $(VENV): pip install -e '.[dev]' (log: $(LOG))"
	@$(PYTHON) -m venv $(VENV) && \
	{ $(BIN)/pip install --quiet --upgrade pip && $(BIN)/pip install --quiet -e '.[dev]'; } \
	  > $(LOG) 2>&1 || { cat $(LOG) >&2; echo "error: setting up $(VENV) failed (log above, \
	and in $(LOG)); fix the cause and run make again" >&2; exit 1; }
	@touch $(STAMP)

## verify: machine-check every claim of the paper; writes build/verify.json
verify: $(STAMP)
	$(BIN)/dcl-sym verify --out build

## codegen: regenerate the C code in generated/ (byte for byte reproducible)
codegen: $(STAMP)
	$(BIN)/dcl-sym codegen --out generated

## figures: simulate the paper's scenario and draw Figs 3-6 and the torques into build/figures
figures: $(STAMP)
	$(BIN)/dcl-sym simulate --out build/paper.npz --plots build/figures

## bench: speed and accuracy figures, into build/bench.json
bench: $(STAMP)
	$(BIN)/python benchmarks/bench.py --out build/bench.json

## notebooks: execute every notebook from a clean kernel into build/notebooks
notebooks: $(STAMP)
	$(BIN)/python notebooks/execute.py --out build/notebooks

## docs: the site into build/docs/html (Sphinx, warnings as errors): the guide, the studies
## (the notebooks executed, cached in build/docs: a rebuild without changes is fast;
## DOCS_SMALL=1 runs them in their reduced size) and the API reference. Its tables are
## generated from build/verify.json, build/bench.json and build/compare/compare.csv,
## made first when absent (make verify, make bench, dcl-sym compare --tuned). Every page is
## read afresh (-E), so a table follows its data and the extension that draws it.
DOCS_SMALL ?= 0
docs: $(STAMP) build/verify.json build/bench.json build/compare/compare.csv
	DCL_SYM_SMALL=$(DOCS_SMALL) $(BIN)/sphinx-build -q -E -W --keep-going -b html \
	  -d build/docs/doctrees docs build/docs/html

build/verify.json: | $(STAMP)
	$(BIN)/dcl-sym verify --out build
build/bench.json: | $(STAMP)
	$(BIN)/python benchmarks/bench.py --out build/bench.json
build/compare/compare.csv: | $(STAMP)
	$(BIN)/dcl-sym compare --controllers all --scenarios all --tuned --out build/compare

## test: the test suite on every core, a test file to a worker (its module fixtures built
## once); pytest's "no tests collected", exit 5, counts as failure
test: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --dist loadfile

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf build .pytest_cache .ruff_cache

## firmware: cross-compile the firmware step for Cortex-M4F/M7, count its instructions per call
## (typical, worst) under qemu-arm and estimate cycles; writes build/firmware.json, exits 1
## naming each missed target (needs gcc-arm-none-eabi, qemu-user)
firmware: $(STAMP)
	$(BIN)/dcl-sym firmware --out build/firmware.json

# Two commands get a new user going: `make reproduce` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: test fuzz reproduce bench lint typecheck install clean

# The stamp makes installing idempotent: a second run installs nothing unless pyproject.toml changed.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev,learn]"
	touch $(STAMP)

install: $(STAMP)

# The suite runs on every core up to TEST_WORKERS (pytest-xdist): on 2 cores about 10 minutes,
# a third less than in one process. `TEST_WORKERS=0` runs it in one process.
TEST_WORKERS ?= 4
test: $(STAMP)
	$(BIN)/python -m pytest -q $(if $(filter 0,$(TEST_WORKERS)),,-n auto --maxprocesses $(TEST_WORKERS))

# Long fuzzing of every reader (fresh examples each run; the default suite runs a short one).
FUZZ_EXAMPLES ?= 2000
fuzz: $(STAMP)
	SPINBACK_FUZZ_EXAMPLES=$(FUZZ_EXAMPLES) HYPOTHESIS_PROFILE=explore \
		$(BIN)/python -m pytest -q -m fuzz tests/fuzz --hypothesis-show-statistics

reproduce: $(STAMP)
	$(BIN)/spinback reproduce --out runs/paper

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

# ruff, then mypy over src (settings in pyproject.toml).
lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/mypy

# mypy alone.
typecheck: $(STAMP)
	$(BIN)/mypy

clean:
	rm -rf $(VENV) build dist src/*.egg-info .pytest_cache .ruff_cache

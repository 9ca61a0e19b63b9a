# Two entry points (README "Quick start"): `make study` and `make test`.
# Every target creates the virtual environment .venv and installs the package first.
VENV    ?= .venv
PYTHON  ?= python3
BIN      = $(VENV)/bin
JOBS    ?= 2

.PHONY: install study quick test lint readme bench clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test,slurm,lint]"
	touch $@

install: $(BIN)/.installed

study: install          ## the full default study (config.yaml) on $(JOBS) cores
	$(BIN)/snakemake -j$(JOBS)

quick: install          ## the small study (config/quick.yaml), about 6 minutes (docs/workflow.md, Performance)
	$(BIN)/snakemake -j$(JOBS) --configfile config/quick.yaml

test: install           ## the test suite (the command CI runs)
	$(BIN)/python -m pytest

lint: install           ## the style checks CI runs (config in pyproject.toml)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/snakefmt --check Snakefile workflow/

readme: install         ## rewrite the README's generated blocks from the committed snapshots
	$(BIN)/python scripts/readme_tables.py

bench: install          ## engine benchmark against solve_ivp
	$(BIN)/python benchmarks/bench_engine.py

clean:
	rm -rf results/* .snakemake

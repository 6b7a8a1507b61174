# Two entry points: `make demo` and `make test`. Each sets up .venv on first use.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.glaresim-installed

.PHONY: setup demo test model lint bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints.txt -e '.[dev,cluster,rs,tsdf-ref]'
	$(BIN)/glaresim doctor
	touch $@

demo: setup
	$(BIN)/glaresim demo --out demo-out

test: setup
	$(BIN)/python -m pytest -q tests

# Rebuild the shipped DRM-Net from its card's commands (hours on 2 cores; resumable: run it again after a stop).
model: setup
	$(BIN)/python -m pipeline.model --out model-rebuild

lint: setup
	$(BIN)/ruff check glaresim tests benchmarks pipeline

bench: setup
	for f in benchmarks/bench_*.py; do echo "== $$f"; $(BIN)/python $$f || exit 1; done

clean:
	rm -rf $(VENV) demo-out .pytest_cache

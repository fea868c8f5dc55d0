# camt-cosim: the one entry point for humans and CI.
#   make demo   set up .venv and run the main job (writes out/demo/)
#   make test   set up .venv, lint, run the whole test suite
#   make bench  micro-benchmarks (ratios against baselines measured in the same run)
#   make lint   ruff check + format check

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: setup demo test lint format bench clean

setup: $(STAMP)

# Re-install whenever the pins change. Debian packages that a dependency needs are installed
# here too (none yet for the plant and controller).
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m orchestration.plant_demo --out out/demo

lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

format: $(STAMP)
	$(PY) -m ruff format .
	$(PY) -m ruff check --fix .

test: lint
	$(PY) -m pytest

bench: $(STAMP)
	$(PY) -m bench.run

clean:
	rm -rf $(VENV) out report fmus/build .pytest_cache .ruff_cache

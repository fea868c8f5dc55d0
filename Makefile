# camt-cosim: the one entry point for humans and CI.
#   make demo   set up .venv and run the paper's Figure 5 scenario (writes out/demo/)
#   make test   set up .venv, lint, run the whole test suite
#   make bench  micro-benchmarks (ratios against baselines measured in the same run)
#   make fmus   build fmus/build/CamtPlant.fmu and ShiftController.fmu (FMI 2.0) and their
#               FMI 3.0 builds *-fmi3.fmu, fmpy-validate them
#   make lint   ruff check + format check

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: setup demo test lint format bench bench-sweep fmus paper fuzz golden clean

setup: $(STAMP)

# Re-install whenever the pins change. Debian packages the project needs are installed here
# too (as root; one apt-get update): gcc for the C core and the native FMUs, valgrind for the
# native-host memory check, libtbb12 for ecospy's `ecos` CLI (a non-Python FMI host).
DEBIAN_NEEDS = $(if $(shell command -v cc),,gcc libc6-dev) \
	$(if $(shell command -v valgrind),,valgrind) \
	$(if $(shell ldconfig -p | grep libtbb.so.12),,libtbb12)
$(STAMP): pyproject.toml setup.py
	@if [ -n "$(strip $(DEBIAN_NEEDS))" ]; then \
		if [ "$$(id -u)" = 0 ]; then \
			apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(DEBIAN_NEEDS); \
		else echo "note: install Debian's $(DEBIAN_NEEDS) (as root)"; fi; \
	fi
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# The main job on its embedded default: the paper's Figure 5 scenario through the
# co-simulation of the two FMUs (built on first use), metrics table printed, plot written.
demo: $(STAMP)
	$(VENV)/bin/camt run scenarios/paper_fig5_td200.yaml --out out/demo

lint: $(STAMP)
	$(PY) -m ruff check --no-cache .
	$(PY) -m ruff format --no-cache --check .

format: $(STAMP)
	$(PY) -m ruff format .
	$(PY) -m ruff check --fix .

# The suite on PYTEST_WORKERS processes (pytest-xdist; a test file's tests stay in one
# worker, so its module fixtures run once): about half the time on 2 cores.
# PYTEST_WORKERS=0 runs everything in this one process.
PYTEST_WORKERS ?= 2
test: lint
	$(PY) -m pytest $(if $(filter 0,$(PYTEST_WORKERS)),,-n $(PYTEST_WORKERS) --dist loadfile)

# The long fuzz campaign: every hypothesis test under tests/robustness on the "long" profile
# (5000 cases per test instead of the fast profile's 60 in make test); each fuzz module
# prints how many cases it ran.
fuzz: $(STAMP)
	CAMT_HYPOTHESIS_PROFILE=long $(PY) -m pytest tests/robustness -q

bench: $(STAMP)
	$(PY) -m bench.run

bench-sweep: $(STAMP)
	$(PY) -m bench.bench_sweep

fmus: $(STAMP)
	$(PY) -m camt.fmus.build
	$(PY) -m camt.fmus.build_fmi3

# The paper's study: every scenarios/paper_*.yaml through the co-simulation of the FMUs,
# figures in the paper's layout, comparison plot and report/README.md.
paper: $(STAMP)
	$(PY) -m camt.orchestration.studies.paper --out report

# Re-record the golden traces (tests/golden/data) from the code of COMMIT: every shipped
# scenario through the monolithic backend. The default is 46c2e2d, the last pure-Python
# implementation, which the C core must reproduce; review the diff before committing.
COMMIT ?= 46c2e2d
golden: $(STAMP)
	rm -rf build/golden-tree && mkdir -p build/golden-tree
	git archive $(COMMIT) | tar -x -C build/golden-tree
	$(PY) tests/golden/make_golden.py --tree build/golden-tree --commit $(COMMIT)
	rm -rf build/golden-tree

clean:
	rm -rf $(VENV) out report fmus/build build .pytest_cache .ruff_cache

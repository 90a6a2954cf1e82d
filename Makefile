# make demo : build the FMUs and SSP, run the paper's scenario, write plots and a summary
# make test : run the test suite (the fast one: about a minute)
# make test-slow / test-all / lint : the slow end-to-end tests / everything / ruff + mypy
# Each target bootstraps .venv from nothing with the pinned versions of requirements.lock.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test test-slow test-all lint bench clean venv

venv: $(STAMP)

$(STAMP): requirements.lock pyproject.toml setup.py
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.lock
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: $(STAMP)
	$(PY) build_fmu.py --out dist
	$(PY) -m lanekeep.cli paper --ssp dist/LaneKeeping.ssp --out out/paper
	$(PY) -m lanekeep.cli simulate dist/LaneKeeping.ssp --parameter-set tight_bound \
		--stop-time 20 --out out/simulate --plot --quiet
	@echo "demo: see out/paper/summary.md, out/paper/*.png, out/simulate/ and dist/"

# The suites write Python's bytecode caches (__pycache__, ignored by git) even where
# PYTHONDONTWRITEBYTECODE is set: without them every process a test starts compiles the
# package's sources again, and pytest rewrites every test module again (make test
# 50-52 s -> 36-40 s on a 2-core machine).
PYTEST := PYTHONDONTWRITEBYTECODE= $(PY) -m pytest

# -n auto: one pytest-xdist worker per core; --dist loadfile: a module's tests (and its
# module-scoped builds) stay on one worker
test: $(STAMP)
	$(PYTEST) -q -m "not slow" -n auto --dist loadfile

test-slow: $(STAMP)
	$(PYTEST) -q -m slow

test-all: $(STAMP)
	$(PYTEST) -q

lint: $(STAMP)
	$(PY) -m ruff check
	$(PY) -m mypy

bench: $(STAMP)
	$(PY) bench/gains.py
	$(PY) bench/fmu_step.py
	$(PY) bench/cosim.py
	$(PY) bench/sweep.py
	$(PY) bench/sweep_flavors.py
	$(PY) bench/compare.py
	$(PY) bench/barrier_findings.py

clean:
	rm -rf $(VENV) dist out build .pytest_cache src/lanekeep/system/_step_loop*

# make demo : build the FMUs and SSP, run the paper's scenario, write plots and a summary
# make test : run the test suite
# Each target bootstraps .venv from nothing with the pinned versions of requirements.lock.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test bench clean venv

venv: $(STAMP)

$(STAMP): requirements.lock pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.lock
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m lanekeep.cli paper --out out/paper
	@echo "demo: see out/paper/summary.md and out/paper/*.png"

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) bench/gains.py

clean:
	rm -rf $(VENV) dist out build .pytest_cache

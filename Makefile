# soarbench: `make test` and `make bench` build .venv from nothing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: venv test bench lint clean

venv: $(STAMP)

# torch==2.13.0 first: it is the CPU build on these machines; an open range would pull a CUDA build of several GB.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q -n 2

# The main job: the paper suite with every registered controller, then the comparison report.
bench: $(STAMP)
	$(VENV)/bin/soarbench run --suite paper --controller all --results results -j 2
	$(VENV)/bin/soarbench results results
	$(VENV)/bin/soarbench report results --out reports/latest

lint: $(STAMP)
	$(VENV)/bin/ruff check soarbench baselines optimal tests benchmarks

clean:
	rm -rf $(VENV) .soarbench-cache

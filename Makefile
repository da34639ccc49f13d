# soarbench: `make test` and `make bench` build .venv from nothing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: venv test test-fast bench paper lint typecheck clean

venv: $(STAMP)

# torch==2.13.0 first: it is the CPU build on these machines; an open range would pull a CUDA build of several GB.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# --dist loadgroup: tests that share one expensive optimal-control solve (xdist_group) run on one worker;
# --durations: the slowest tests, where to look when the suite grows slow.
test: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadgroup --durations=15

# Everything but the tests marked slow (NLP solves, the browser, training, kill -9 / SIGTERM and hostile runs,
# and every test that takes seconds: CLI runs in subprocesses, controller hosts, report builds; tests/conftest.py
# and @pytest.mark.slow); make test still runs them all.
test-fast: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadgroup -m "not slow"

# The main job: the paper suite with every registered non-expensive controller, its optimal-control
# references (shipped with soarbench: each re-flown through the simulator and checked; nothing is solved, and
# what is not shipped yet is listed), the comparison report. docs/performance.md has the measured times.
bench: $(STAMP)
	$(VENV)/bin/soarbench run --suite paper --controller all --results results -j 2
	$(VENV)/bin/soarbench optimal --suite paper --max-seeds 5 --results results --shipped-only
	$(VENV)/bin/soarbench results results
	$(VENV)/bin/soarbench report results --out reports/latest

# The committed reference report of the paper suite (reports/paper/) and the shipped references
# (optimal/data/references.json), from results stores of their own, every reference solved afresh
# (hours on 2 cores: run it in the background; every step resumes where it stopped). Every training seed of
# each trained agent flies too (POPULATIONS), so each finding is stated over all of them. The references are the
# global search polished by IPOPT (--starts 0); --improve then re-solves any that a stored flight beats.
POPULATIONS := td3@all,td3-symmetry@all,td3-correction@all,optimised-td3@all,sac@all,ppo@all,td3-general@all,sac-general@all
paper: $(STAMP)
	$(VENV)/bin/soarbench run --suite paper --controller all,$(POPULATIONS) --results results/paper -j 2
	$(VENV)/bin/soarbench optimal --suite paper --max-seeds 5 --results results/paper -j 2 --shipped none --starts 0
	$(VENV)/bin/soarbench run --suite paper-t2 --controller optimal-mpc --results results/paper -j 2
	$(VENV)/bin/soarbench optimal --suite paper --max-seeds 5 --results results/paper --improve --shipped none
	$(VENV)/bin/soarbench report results/paper --out reports/paper --title "soarbench: the paper suite"
	$(VENV)/bin/soarbench run --suite general --controller all,$(POPULATIONS) --results results/general -j 2
	$(VENV)/bin/soarbench optimal --suite general --max-seeds 5 --results results/general -j 2 --shipped none --starts 0
	$(VENV)/bin/soarbench optimal --suite general --max-seeds 5 --results results/general --improve --shipped none
	$(VENV)/bin/soarbench optimal export --suites paper,general results/paper results/general
	# last: searches the solver did not use, against what was just shipped (exit 1 names a beaten reference)
	$(VENV)/bin/soarbench optimal --suite paper,general --max-seeds 5 --attack

lint: $(STAMP)
	$(VENV)/bin/ruff check soarbench baselines optimal tests benchmarks docs

# mypy on the soarbench package, which ships py.typed ([tool.mypy] in pyproject.toml: what it checks, and
# why some modules leave some codes out)
typecheck: $(STAMP)
	$(VENV)/bin/mypy

clean:
	rm -rf $(VENV) .soarbench-cache

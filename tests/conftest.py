"""Whole modules marked ``slow`` (pyproject.toml registers the marker; ``make test-fast`` leaves them out).

A module is slow when most of its tests solve an optimal-control NLP, drive a browser, train a policy or
spawn runs that wait out a watchdog. Single slow tests elsewhere carry ``@pytest.mark.slow`` themselves: each
one that takes seconds (a CLI run in a subprocess, controller hosts, a report build), so that ``make test-fast``
stays a quick loop.
The list names files, so a renamed or removed one is an error here, not a slow module run by test-fast.
"""

from __future__ import annotations

from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent

SLOW_MODULES = (
    # NLP solves (IPOPT on compiled CasADi NLPs: tens of seconds to minutes each on a cold compile cache)
    "optimal/test_references.py",
    "optimal/test_shipped.py",
    "optimal/test_cli_optimal.py",
    "optimal/test_optimal_cli.py",
    "optimal/test_turbulent_interface.py",
    "optimal/test_airframe_realisation.py",
    # headless Chromium
    "report/test_browser.py",
    # training (stable-baselines3 SAC through soarbench train sb3)
    "test_sb3.py",
    # every hostile controller through the CLI: each hang waits out its watchdog's grace
    "harness/test_hostile_controllers.py",
    # every everyday controller over paper-t2 and paper-t4 (the paper_flights fixture below: a minute)
    "optimal/test_paper_ceilings.py",
)


def _slow_paths() -> frozenset[Path]:
    missing = [name for name in SLOW_MODULES if not (TESTS / name).is_file()]
    if missing:
        raise pytest.UsageError(f"tests/conftest.py SLOW_MODULES names files that do not exist: {missing}")
    return frozenset(TESTS / name for name in SLOW_MODULES)


@pytest.hookimpl(tryfirst=True)  # before -m slow / -m 'not slow' deselects
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    slow = _slow_paths()
    for item in items:
        if Path(item.path).resolve() in slow:
            item.add_marker(pytest.mark.slow)


# every everyday controller on every scenario of these suites (seed 0, 6-DOF): flown once per test worker and
# shared by the modules that check those flights (mark them xdist_group(PAPER_FLIGHTS_GROUP): one worker)
PAPER_FLIGHT_SUITES = ("paper-t2", "paper-t4")
PAPER_FLIGHTS_GROUP = "paper-flights"


@pytest.fixture(scope="session")
def paper_flights(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The results store of ``soarbench.run(PAPER_FLIGHT_SUITES, "all")``, as ``soarbench run --controller all``
    flies it (one worker builds each controller once for all eleven scenarios)."""
    import soarbench

    store = tmp_path_factory.mktemp("paper-flights") / "results.sqlite"
    result = soarbench.run(list(PAPER_FLIGHT_SUITES), "all", results=store, jobs=1)
    assert result.errors == 0, result.lines()
    return store

"""Every registered controller flies the paper-t2 and paper-t4 episodes through the harness (the expensive MPC has
its own, shorter test in tests/optimal)."""

from __future__ import annotations

import math

import pytest

from soarbench.controllers import available_controllers, everyday_controllers
from soarbench.harness.records import Status
from soarbench.harness.store import ResultStore
from soarbench.suites import load_suite
from tests.conftest import PAPER_FLIGHT_SUITES, PAPER_FLIGHTS_GROUP

EXPECTED = {"wings-level", "fixed-attitude", "fixed-attitude-tuned", "fixed-attitude-trained", "pilot-centring",
            "ardusoar", "td3", "optimised-td3", "td3-symmetry", "td3-correction", "sac", "ppo", "td3-general",
            "sac-general"}
PAPER_TD3 = ("td3", "optimised-td3", "td3-symmetry", "td3-correction")  # the paper's agent and its two modules


def test_the_baselines_are_registered():
    assert EXPECTED <= set(everyday_controllers())
    assert set(everyday_controllers()) | {"optimal-mpc"} == set(available_controllers())


@pytest.mark.slow
@pytest.mark.xdist_group(PAPER_FLIGHTS_GROUP)  # the worker that flew them (tests/conftest.py's paper_flights)
@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_each_controller_flies_the_paper_t2_and_t4_episodes(name, paper_flights):
    with ResultStore(paper_flights) as store:
        records = store.records(controller=name, with_trajectories=True)
    flown = {(r.suite, r.scenario_name) for r in records}
    scenarios = {(suite, scenario.name) for suite in PAPER_FLIGHT_SUITES for scenario in load_suite(suite).scenarios}
    assert flown == scenarios
    for record in records:
        assert record.status in (Status.OK, Status.TERMINATED), record.message
        assert record.controller == name and record.controller_version
        assert math.isfinite(record.metrics["energy_gain_J_per_kg"])
        assert len(record.trajectory["t"]) == round(record.metrics["duration_s"]) + 1  # one row per 1 s step
        if name in PAPER_TD3 and record.suite == "paper-t2":
            assert record.status == Status.OK, record.message  # the paper's agents fly its flights to the end

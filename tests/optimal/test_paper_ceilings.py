"""On paper-t2 and paper-t4 the interface-optimal energy is >= every shipped controller's.

Solving the eleven 100 s references takes an hour, so the test takes them from the shipped file
(``optimal/data/references.json``, written by ``make paper``; :mod:`soarbench.optimal.shipped`): each entry's
commands must re-fly to exactly its energy through the harness (else the model has changed since, and
the file must be regenerated), and no shipped controller may gain more on that scenario. The controllers fly
once, through :func:`soarbench.run` as ``soarbench run --controller all`` does (``tests/conftest.py``'s
``paper_flights``), into a store every case reads.
"""

from __future__ import annotations

import pytest

import soarbench
from soarbench.controllers import everyday_controllers
from soarbench.harness.records import Status
from soarbench.harness.runner import EpisodeTask, run_episode
from soarbench.optimal.references import INTERFACE, REPLAY_BUDGET_S, ReplayCommands, plan, shipped_key
from soarbench.optimal.shipped import load_entries
from soarbench.suites import load_suite
from tests.conftest import PAPER_FLIGHT_SUITES, PAPER_FLIGHTS_GROUP

SUITES = PAPER_FLIGHT_SUITES
ENTRIES = load_entries()
TASKS = plan([(s, sc, [0]) for s in SUITES for sc in load_suite(s).scenarios], [INTERFACE])

pytestmark = pytest.mark.xdist_group(PAPER_FLIGHTS_GROUP)  # the worker that flies the controllers once


@pytest.fixture(scope="module")
def controller_flights(paper_flights):
    """Every everyday controller's episode on both suites (seed 0, 6-DOF), as a frame."""
    return soarbench.load_results(paper_flights)


def test_every_paper_t2_and_t4_scenario_has_a_shipped_reference():
    missing = [task.targets[0] for task in TASKS if shipped_key(task) not in ENTRIES]
    assert not missing, "no shipped reference of this model and reference version: run make paper"


@pytest.mark.parametrize("task", TASKS, ids=lambda t: t.targets[0][2])
def test_interface_ceiling_is_above_every_shipped_controller(task, controller_flights):
    entry = ENTRIES[shipped_key(task)]
    assert entry["status"] == Status.OK, entry["how"]
    suite, seed, scenario = task.targets[0]
    replay = run_episode(EpisodeTask(suite, task.scenario, INTERFACE, seed, "sixdof", REPLAY_BUDGET_S),
                         controller=ReplayCommands([tuple(c) for c in entry["commands"]]))
    assert replay.status == Status.OK
    ceiling = replay.metrics["energy_gain_J_per_kg"]
    assert ceiling == pytest.approx(entry["energy_gain_J_per_kg"], abs=1e-6), "the model changed: regenerate"
    flights = controller_flights[(controller_flights.suite == suite) & (controller_flights.scenario == scenario)
                                 & (controller_flights.seed == seed)]
    assert sorted(flights.controller) == sorted(everyday_controllers())  # every controller flew this scenario
    for row in flights.itertuples():
        assert row.status in (Status.OK, Status.TERMINATED), (row.controller, row.message)
        assert row.energy_gain_raw_J_per_kg <= ceiling, row.controller

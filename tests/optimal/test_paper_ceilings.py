"""On paper-t2 and paper-t4 the interface-optimal energy is >= every shipped controller's (issue 4).

Solving the eleven 100 s references takes an hour, so the test takes them from the shipped file
(``optimal/data/references.json``, written by ``make paper``; :mod:`soarbench.optimal.shipped`): each entry's
commands must re-fly to exactly its energy through the harness (else the model has changed since, and
the file must be regenerated), and no shipped controller may gain more on that scenario.
"""

from __future__ import annotations

import pytest

from soarbench.controllers import everyday_controllers
from soarbench.harness.records import Status
from soarbench.harness.runner import EpisodeTask, run_episode
from soarbench.optimal.references import INTERFACE, REPLAY_BUDGET_S, ReplayCommands, plan, shipped_key
from soarbench.optimal.shipped import load_entries
from soarbench.suites import load_suite

ENTRIES = load_entries()
TASKS = plan([(s, sc, [0]) for s in ("paper-t2", "paper-t4") for sc in load_suite(s).scenarios], [INTERFACE])


def test_every_paper_t2_and_t4_scenario_has_a_shipped_reference():
    missing = [task.targets[0] for task in TASKS if shipped_key(task) not in ENTRIES]
    assert not missing, "no shipped reference of this model and reference version: run make paper"


@pytest.mark.parametrize("task", TASKS, ids=lambda t: t.targets[0][2])
def test_interface_ceiling_is_above_every_shipped_controller(task):
    entry = ENTRIES[shipped_key(task)]
    assert entry["status"] == Status.OK, entry["how"]
    suite, seed, _ = task.targets[0]
    replay = run_episode(EpisodeTask(suite, task.scenario, INTERFACE, seed, "sixdof", REPLAY_BUDGET_S),
                         controller=ReplayCommands([tuple(c) for c in entry["commands"]]))
    assert replay.status == Status.OK
    ceiling = replay.metrics["energy_gain_J_per_kg"]
    assert ceiling == pytest.approx(entry["energy_gain_J_per_kg"], abs=1e-6), "the model changed: regenerate"
    for name in everyday_controllers():
        record = run_episode(EpisodeTask(suite, task.scenario, name, seed, "sixdof"))
        assert record.status in (Status.OK, Status.TERMINATED), (name, record.message)
        assert record.metrics["energy_gain_J_per_kg"] <= ceiling, name

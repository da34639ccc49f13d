"""On paper-t2 and paper-t4 the interface-optimal energy is >= every shipped controller's (issue 4).

Solving the eleven 100 s references takes ~15 min, so the test replays their stored command sequences
(``data/paper_interface_references.json``, written by ``make paper`` and
``python -m optimal.references results/paper tests/optimal/data/paper_interface_references.json``)
through the harness: each replay must give exactly the stored energy (else the model has changed
since, and the file must be regenerated), and no shipped controller may gain more on that scenario.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from optimal.references import INTERFACE, REPLAY_BUDGET_S, ReplayCommands, reference_version
from soarbench.controllers import everyday_controllers
from soarbench.harness.records import Status
from soarbench.harness.runner import EpisodeTask, run_episode
from soarbench.scenarios import load_suite

DATA = json.loads((Path(__file__).parent / "data" / "paper_interface_references.json").read_text())
SCENARIOS = {(s, sc.name): sc for s in ("paper-t2", "paper-t4") for sc in load_suite(s).scenarios}


def test_every_paper_t2_and_t4_scenario_has_a_stored_reference():
    assert {(d["suite"], d["scenario_name"]) for d in DATA} == set(SCENARIOS)
    assert all(d["reference_version"] == reference_version(INTERFACE) for d in DATA), \
        "stored references are of another reference version: regenerate (module docstring)"


@pytest.mark.parametrize("entry", DATA, ids=lambda d: d["scenario_name"])
def test_interface_ceiling_is_above_every_shipped_controller(entry):
    scenario = SCENARIOS[(entry["suite"], entry["scenario_name"])]
    assert scenario.digest() == entry["scenario_digest"], "the suite changed: regenerate (module docstring)"
    replay = run_episode(EpisodeTask(entry["suite"], scenario, INTERFACE, entry["seed"], "sixdof", REPLAY_BUDGET_S),
                         controller=ReplayCommands([tuple(c) for c in entry["commands"]]))
    assert replay.status == Status.OK
    ceiling = replay.metrics["energy_gain_J_per_kg"]
    assert ceiling == pytest.approx(entry["energy_gain_J_per_kg"], abs=1e-6), "the model changed: regenerate"
    for name in everyday_controllers():
        record = run_episode(EpisodeTask(entry["suite"], scenario, name, entry["seed"], "sixdof"))
        assert record.status in (Status.OK, Status.TERMINATED), (name, record.message)
        assert record.metrics["energy_gain_J_per_kg"] <= ceiling, name

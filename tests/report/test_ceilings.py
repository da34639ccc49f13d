"""The ceilings section (issue 29, item 5): per flight the best flight known (E_opt), how it was found, S's span,
the best controller flight and its S, and the other references beside E_opt with their difference."""

from __future__ import annotations

import pytest

from soarbench.atmosphere import BellThermal
from soarbench.report.ceilings import ceilings_section, how_found
from soarbench.report.context import make_context
from tests.report.fixtures import flight, record, scenario


def _flights(scene, energies: dict[str, float], messages: dict[str, str] | None = None) -> list:
    start = (scene.start.x, scene.start.y)
    return [record("general", scene, name, flight(start, "circle"), energy_override=energy,
                   privileged=name.startswith("optimal") or name == "cheat",
                   message=(messages or {}).get(name)) for name, energy in energies.items()]


def _rows(section) -> list[dict[str, str]]:
    table = next(block for block in section.blocks if getattr(block, "id", None) == "ceilings")
    return [dict(zip(table.header, (c.text for c in row), strict=True)) for row in table.rows]


def test_each_flight_gives_its_best_known_flight_the_best_controller_and_the_estimates_beside_it():
    bell = scenario("bell-a", (BellThermal(w_max=3.0, radius=60.0),))
    weak = scenario("bell-b", (BellThermal(w_max=2.0, radius=60.0),), 50.0, 50.0)
    records = (_flights(bell, {"wings-level": -300.0, "optimal-interface": 1700.0, "optimal-airframe": 1750.0,
                               "td3": 1200.0, "pilot-centring": 1300.0, "cheat": 1900.0},
                        {"optimal-interface": "IPOPT Solve_Succeeded; search flight (orbit) 1650.0"})
               + _flights(weak, {"wings-level": -300.0, "optimal-interface": 700.0, "optimal-airframe": 650.0,
                                 "td3": 750.0},
                          {"optimal-interface": "IPOPT Maximum_Iterations_Exceeded: the best flown iterate"})
               + _flights(scenario("no-reference", (BellThermal(w_max=4.0, radius=60.0),), 0.0, 80.0),
                          {"wings-level": -300.0, "td3": 100.0}))
    section = ceilings_section(make_context(records, None, 100))
    rows = {row["scenario"]: row for row in _rows(section)}
    assert set(rows) == {"bell-a", "bell-b"}  # a flight without an interface reference has no row
    a, b = rows["bell-a"], rows["bell-b"]
    assert a["E_opt: best flight known (J/kg)"] == "1700.0" and a["E_opt − E_ref (J/kg)"] == "2000.0"
    # the privileged controller (1900) is not a competitor: the best is pilot-centring's 1300, S = 1600/2000
    assert a["best controller flight (J/kg)"] == "pilot-centring 1300.0" and a["its S"] == "0.80"
    assert a["optimal-airframe − E_opt (J/kg)"] == "50.0"
    assert b["optimal-airframe − E_opt (J/kg)"] == "-50.0" and b["its S"] == "1.05"  # a beaten reference shows
    assert (a["found as"], b["found as"]) == ("search flight", "IPOPT iterate")
    text = " ".join(block.text for block in section.blocks if hasattr(block, "text"))
    assert "no upper bound" in text and "above E_opt on 1 of the 2 flights where it is stored" in text


def test_no_interface_reference_anywhere_is_no_section():
    scene = scenario("bell-a", (BellThermal(w_max=3.0, radius=60.0),))
    assert ceilings_section(make_context(_flights(scene, {"wings-level": -300.0, "td3": 10.0}), None, 100)) is None


@pytest.mark.parametrize(("message", "found"), [
    ("IPOPT Solve_Succeeded (shipped reference)", "KKT point"),
    ("adopted from python -m soarbench.optimal.attack (ramps) 1850.1", "attack flight"),
    ("the mirror image of t2-start-ne's optimum, flown here", "mirror image"),
    (None, "—"),
])
def test_how_a_reference_was_found_is_read_from_its_message(message, found):
    assert how_found(message) == found

"""Through turbulence the interface reference is the best flight among IPOPT's iterates.

The flight is chaotic there (soarbench.optimal.interface.COMMAND_MARGIN), so the reference is not the KKT point
but the best command sequence IPOPT visited that flies within the limits: its energy must be its own
flight's, it must exist when IPOPT stops at its cap, and more iterations can only add flights to pick
from. A 6 s flight through 4 modes per field keeps the realisation's NLPs small enough for CasADi's virtual machine.
"""

from __future__ import annotations

import numpy as np
import pytest

from soarbench.atmosphere import Air, BellThermal, DrydenTurbulence
from soarbench.model.plant import Fidelity, make_plant
from soarbench.optimal import interface
from soarbench.optimal.guesses import candidate_guesses, pick_starts
from soarbench.optimal.interface import fly_commands, interface_optimal
from soarbench.scenarios import Scenario, StartState

GUSTY = Scenario("gusty-short", air=Air((BellThermal(w_max=3.0, radius=60.0),
                                         DrydenTurbulence(intensity="moderate", seed=2, n_modes=4))),
                 start=StartState(x=-30.0, y=0.0, h=100.0), horizon=6.0)


@pytest.fixture(scope="module")
def start():
    plant = make_plant(Fidelity.SIXDOF, GUSTY.air, GUSTY.airframe)
    return pick_starts(candidate_guesses(plant, GUSTY), 1)


def _solve(start, monkeypatch, limited_memory: int, exact: int):
    # in CasADi's virtual machine (the same numbers): compiling this NLP would cost ~1 min of a cold cache,
    # more than the two tests' solves take uncompiled (~20 s)
    monkeypatch.setenv("SOARBENCH_NO_COMPILE", "1")
    monkeypatch.setattr(interface, "TURBULENT_INTERFACE_ITERATIONS", (limited_memory, exact))
    return interface_optimal(GUSTY, start, max_iter=exact)


def test_a_turbulent_reference_stopped_at_the_cap_is_its_best_flown_iterate(start, monkeypatch):
    result = _solve(start, monkeypatch, limited_memory=4, exact=3)
    assert result.clairvoyant and result.ok
    assert result.ipopt_status == "Maximum_Iterations_Exceeded"
    # the number is the flight of the stored commands, to the last bit, and that flight keeps the limits
    plant = make_plant(Fidelity.SIXDOF, GUSTY.air, GUSTY.airframe)
    flown, inside, _ = fly_commands(plant, GUSTY, np.array(result.commands).T)
    assert inside and flown == result.energy_gain_J_per_kg
    assert any(n.startswith("best flown iterate") and "lower bound" in n for n in result.notes)
    assert "best flown iterate" in result.model_version


def test_more_iterations_only_add_flights_to_choose_from(start, monkeypatch):
    few = _solve(start, monkeypatch, limited_memory=4, exact=3)
    more = _solve(start, monkeypatch, limited_memory=4, exact=12)
    # the same start, the same first iterates: the best of a longer run can only be as good or better
    assert more.energy_gain_J_per_kg >= few.energy_gain_J_per_kg
    assert more.iterations > few.iterations


def test_a_shipped_entry_keeps_which_iterate_its_reference_is():
    from soarbench.optimal.shipped import _how_it_was_made

    message = ("IPOPT Maximum_Iterations_Exceeded; re-simulated 636.000 J/kg; best flown iterate: limited-memory"
               " iteration 384 of start mean-air-optimum, IPOPT then ended with Maximum_Iterations_Exceeded; a flight"
               " of these commands, a lower bound of the ceiling, not a KKT point; clairvoyant: knows this seed's"
               " realised gusts")
    how = _how_it_was_made(message, "ok")
    assert how.startswith("IPOPT Maximum_Iterations_Exceeded; best flown iterate: limited-memory iteration 384")
    assert "a lower bound of the ceiling" in how and how.endswith("clairvoyant: knows this seed's realised gusts")
    assert "re-simulated" not in how  # the number is the entry's own field


def test_every_shipped_turbulent_reference_re_flies_and_one_moved_command_is_refused():
    from soarbench.optimal.shipped import RefusedReference, load_entries, result_of
    from soarbench.suites import load_suite

    scenarios = {sc.digest(): sc for name in ("paper", "general") for sc in load_suite(name).scenarios}
    turbulent = [e for e in load_entries().values() if e["seed"] is not None and e["status"] == "ok"
                 and e["reference"] == "optimal-interface"]
    assert turbulent, "the shipped file holds turbulent interface references (paper-t6)"
    for entry in turbulent:
        flight = scenarios[entry["scenario_digest"]].with_seed(entry["seed"])
        result = result_of(entry, flight)
        assert result.clairvoyant and result.energy_gain_J_per_kg == pytest.approx(entry["energy_gain_J_per_kg"],
                                                                                   abs=1e-3)
        # a tampered entry (one command changed by 1e-2 rad) is refused, naming the scenario. (How sharp a
        # flight is depends on the flight: paper-t6 seed 0's IPOPT iterate moved >1e-3 J/kg for a 1e-9 rad
        # change of its first roll command; the search flight that replaced it moves 2.6e-4 J/kg.)
        for change in (1e-2,):
            moved = {**entry, "commands": [list(c) for c in entry["commands"]]}
            roll = moved["commands"][0][1]  # moved towards 0: a command at the box's bound would be clipped back
            moved["commands"][0][1] = roll - change if roll > 0 else roll + change
            with pytest.raises(RefusedReference, match=entry["scenario_name"]):
                result_of(moved, flight)

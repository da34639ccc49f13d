"""The references' own feasibility checks apply every limit the harness does, the point mass's flight-path
limit included: a guess or a re-simulated flight that the environment would end is never called feasible."""

import numpy as np
import pytest

from soarbench.model import pointmass
from soarbench.model.plant import Fidelity, make_plant
from soarbench.optimal.guesses import circling_guess, rolled_guess
from soarbench.optimal.interface import within_limits
from soarbench.scenarios import Scenario, StartState


def _scenario() -> Scenario:
    return Scenario("limits", start=StartState(h=200.0, airspeed=10.0), min_altitude=50.0, horizon=20)


@pytest.mark.parametrize("fidelity", [Fidelity.POINTMASS, Fidelity.SIXDOF])
def test_a_steep_node_makes_a_point_mass_guess_infeasible_and_nothing_else(fidelity):
    scenario = _scenario()
    plant = make_plant(fidelity, scenario.air, scenario.airframe)
    flown = circling_guess(plant, scenario, 0.3)
    assert flown.feasible
    states = flown.states.copy()
    if fidelity is Fidelity.POINTMASS:  # one node past the point mass's flight-path limit (the harness ends there)
        states[plant.index("flight_path"), 7] = -(pointmass.MAX_FLIGHT_PATH + 1e-6)
    steep = rolled_guess(plant, scenario, "steep", 1, flown.commands, states)
    assert steep.feasible is (fidelity is Fidelity.SIXDOF)
    air = scenario.air.parameter_vector()
    readings = np.asarray(plant.batch_readings(states.shape[1])(states, np.tile(air[:, None], (1, states.shape[1]))))
    assert within_limits(plant, scenario, states, readings) is (fidelity is Fidelity.SIXDOF)
    # the start node is not a flown node: a steep start alone breaks nothing (the harness tests nodes 1..N)
    start_only = flown.states.copy()
    if fidelity is Fidelity.POINTMASS:
        start_only[plant.index("flight_path"), 0] = pointmass.MAX_FLIGHT_PATH + 1e-6
    assert rolled_guess(plant, scenario, "steep start", 1, flown.commands, start_only).feasible

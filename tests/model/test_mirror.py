"""Mirror symmetry: y -> -y with mirrored roll commands gives the mirrored trajectory."""

import numpy as np
import pytest

from soarbench.atmosphere import Air, BellThermal, DrydenTurbulence, MeanWind, drifting
from soarbench.model.plant import Fidelity, initial_state, make_plant
from soarbench.scenarios import Scenario, StartState

# state components that change sign under y -> -y
MIRRORED = {
    Fidelity.SIXDOF: ("y", "v_body", "roll", "yaw", "p", "r", "roll_integral"),
    Fidelity.POINTMASS: ("y", "heading", "roll"),
}


WINDY = Air((drifting(BellThermal(w_max=5.0, radius=40.0, x=10.0, y=25.0), MeanWind(1.0, 2.0)),
             MeanWind(1.0, 2.0), DrydenTurbulence(seed=4)))


@pytest.mark.parametrize("fidelity", list(Fidelity))
@pytest.mark.parametrize("air", [Air((BellThermal(w_max=5.0, radius=40.0, x=10.0, y=25.0),)), WINDY],
                         ids=["thermal", "drifting-thermal-wind-dryden"])
def test_mirrored_scenario_flies_mirrored_trajectory(fidelity, air):
    scenario = Scenario("offset", air=air, start=StartState(x=-60.0, y=-20.0, heading=0.3))
    mirror = scenario.mirrored()
    rng = np.random.default_rng(1)
    commands = np.column_stack([rng.uniform(np.radians(-10), 0, 30), rng.uniform(-0.7, 0.7, 30)])
    trajectories = []
    for sc, sign in ((scenario, 1.0), (mirror, -1.0)):
        plant = make_plant(fidelity, sc.air)
        s = sc.start
        state = initial_state(plant, sc.air, s.x, s.y, s.h, s.airspeed, s.heading, s.roll, s.pitch)
        rows = [state]
        for pitch, roll in commands:
            state = np.asarray(plant.step(state, [pitch, sign * roll], sc.air.parameter_vector())).ravel()
            rows.append(state)
        trajectories.append(np.array(rows))
    plant = make_plant(fidelity, scenario.air)
    flip = np.ones(plant.n_state)
    for name in MIRRORED[fidelity]:
        flip[plant.index(name)] = -1.0
    np.testing.assert_allclose(trajectories[1], trajectories[0] * flip, atol=1e-9)
    assert np.ptp(trajectories[0][:, plant.index("roll")]) > 0.5  # the flight really turned

"""realisation_step: the 6-DOF step of one air realisation with its winds called, for the interface NLP
through turbulence. It must be the plant's step, value and derivatives, only built differently."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from soarbench.atmosphere import Air, BellThermal, DrydenTurbulence, MeanWind
from soarbench.model.plant import Fidelity, initial_state, make_plant, realisation_step

AIR = Air((BellThermal(w_max=4.0, radius=50.0, x=30.0, y=-20.0), MeanWind(north=2.0, east=-1.0),
           DrydenTurbulence(intensity="moderate", seed=3, drift_north=2.0)))


def _flight_states(plant, air, holds: int = 3) -> list[tuple[np.ndarray, np.ndarray]]:
    """(state, command) at the start of each hold of a turning, pitching flight through ``air``."""
    state = initial_state(plant, air, -40.0, 10.0, 100.0, 9.0, heading=0.4)
    params = air.parameter_vector()
    pairs = []
    for k in range(holds):
        command = np.array([0.08 * (-1) ** k, 0.5 - 0.3 * k])
        pairs.append((state, command))
        state = np.asarray(plant.step(state, command, params), dtype=float).ravel()
    return pairs


def test_the_called_wind_step_flies_the_plants_step():
    plant = make_plant(Fidelity.SIXDOF, AIR)
    step = realisation_step(plant, AIR)
    params = AIR.parameter_vector()
    for state, command in _flight_states(plant, AIR):
        ours = np.asarray(step(state, command, params), dtype=float).ravel()
        theirs = np.asarray(plant.step(state, command, params), dtype=float).ravel()
        # the same operations on the same numbers: equal to rounding (measured: bit-identical)
        np.testing.assert_allclose(ours, theirs, rtol=1e-13, atol=1e-12)
        assert np.linalg.norm(theirs[0:2] - state[0:2]) > 5.0  # the 1 s hold did fly the glider ~9 m


@pytest.mark.slow
def test_its_derivatives_are_the_plants():
    """The NLP takes the Jacobian and Hessian from it: both must be the written-out step's."""
    plant = make_plant(Fidelity.SIXDOF, AIR)
    step = realisation_step(plant, AIR)
    params = ca.DM(AIR.parameter_vector())
    x, u, lam = ca.MX.sym("x", plant.n_state), ca.MX.sym("u", 2), ca.MX.sym("lam", plant.n_state)
    xu = ca.vertcat(x, u)

    def derivatives(function):
        next_state = function(x, u, params)
        lagrangian = ca.dot(lam, next_state)
        return ca.Function("d", [x, u, lam], [ca.jacobian(next_state, xu), ca.hessian(lagrangian, xu)[0]])

    ours, theirs = derivatives(step), derivatives(plant.step)
    weights = np.linspace(-1.0, 1.0, plant.n_state)
    state, command = _flight_states(plant, AIR, holds=2)[1]
    jac_a, hess_a = (np.asarray(m, dtype=float) for m in ours(state, command, weights))
    jac_b, hess_b = (np.asarray(m, dtype=float) for m in theirs(state, command, weights))
    np.testing.assert_allclose(jac_a, jac_b, rtol=1e-9, atol=1e-9 * np.max(np.abs(jac_b)))
    np.testing.assert_allclose(hess_a, hess_b, rtol=1e-8, atol=1e-8 * np.max(np.abs(hess_b)))
    # the gusts' gradients are really in there: a flight through still air has other derivatives
    still = make_plant(Fidelity.SIXDOF, Air())
    jac_still = np.asarray(ca.Function("j", [x, u], [ca.jacobian(still.step(x, u, ca.DM.zeros(0, 1)), xu)])(
        state, command), dtype=float)
    assert np.max(np.abs(jac_still - jac_b)) > 1e-3


def test_it_refuses_another_plant_or_air():
    with pytest.raises(ValueError, match="6-DOF"):
        realisation_step(make_plant(Fidelity.POINTMASS, AIR), AIR)
    with pytest.raises(ValueError, match="structure"):
        realisation_step(make_plant(Fidelity.SIXDOF, AIR), Air((BellThermal(w_max=4.0, radius=50.0),)))

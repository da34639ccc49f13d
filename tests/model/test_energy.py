"""Energy identity: d(g h + V^2/2)/dt = F_aero.V_air/m + g w_up - V_air.dW/dt, step by step.

The identity is exact for the equations of motion; the state and the budget quadrature are both
integrated by RK4, so they agree to its truncation error: measured 1.3e-5 J/kg for a 1 s hold of the
6-DOF plant at 50 sub-steps, 7.3e-7 at 100, 4.4e-8 at 200 (fourth order). RTOL bounds it relative to
the step's energy change (~3-6 J/kg).
"""

import numpy as np
import pytest

from soarbench.atmosphere import Air, BellThermal, DrydenTurbulence
from soarbench.model.airframe import GRAVITY
from soarbench.model.plant import Fidelity, initial_state, make_plant

RTOL = 1e-4


def _budget_steps(fidelity, air, steps=15):
    plant = make_plant(fidelity, air)
    p = air.parameter_vector()
    state = initial_state(plant, air, -50.0, -50.0, 100.0, 8.0)
    rng = np.random.default_rng(3)
    rows = []
    for _ in range(steps):
        command = [rng.uniform(np.radians(-10), 0.0), rng.uniform(-0.7, 0.7)]
        before = plant.read(state, p)["energy"]
        next_state, budget = plant.budget_step(state, command, p)
        next_state = np.asarray(next_state).ravel()
        # the budget integration carries the same state as the plain step
        np.testing.assert_array_equal(next_state, np.asarray(plant.step(state, command, p)).ravel())
        rows.append((plant.read(next_state, p)["energy"] - before, *np.asarray(budget).ravel()))
        state = next_state
    return np.array(rows)


@pytest.mark.parametrize("fidelity", list(Fidelity))
def test_still_air_energy_change_is_drag_work(fidelity):
    rows = _budget_steps(fidelity, Air())
    delta, aero, updraft, gust = rows.T
    assert np.all(aero < 0)  # drag only takes energy
    np.testing.assert_allclose(delta, aero, rtol=RTOL)
    assert np.all(updraft == 0) and np.all(gust == 0)


@pytest.mark.parametrize("fidelity", list(Fidelity))
def test_thermal_energy_identity(fidelity):
    rows = _budget_steps(fidelity, Air((BellThermal(w_max=6.0, radius=50.0),)))
    delta, aero, updraft, gust = rows.T
    np.testing.assert_allclose(delta, aero + updraft + gust, rtol=RTOL, atol=1e-4)
    assert np.all(updraft > 0)


@pytest.mark.parametrize("fidelity", list(Fidelity))
def test_uniform_updraft_adds_exactly_g_w(fidelity):
    # a thermal of 1000 km radius is uniform over the flight: no gradient, so no gust term
    w = 2.0
    rows = _budget_steps(fidelity, Air((BellThermal(w_max=w, radius=1.0e6),)))
    delta, aero, updraft, gust = rows.T
    np.testing.assert_allclose(updraft, GRAVITY * w, rtol=1e-6)
    np.testing.assert_allclose(delta - aero, GRAVITY * w, rtol=RTOL)


@pytest.mark.parametrize("fidelity", list(Fidelity))
def test_turbulent_energy_identity(fidelity):
    # Dryden moderate (paper-t6's air): the gust term is what a time-varying wind adds or takes, and the
    # three terms still sum to the energy change (the budget docs/checks/dryden_energy.py relies on);
    # measured residual <= 7.5e-5 J/kg per hold against terms of up to ~18 J/kg
    air = Air((DrydenTurbulence(intensity="moderate", seed=4),))
    rows = _budget_steps(fidelity, air, steps=10)
    delta, aero, updraft, gust = rows.T
    np.testing.assert_allclose(delta, aero + updraft + gust, rtol=RTOL, atol=1e-3)
    assert np.all(np.abs(gust) > 0) and np.all(updraft != 0)

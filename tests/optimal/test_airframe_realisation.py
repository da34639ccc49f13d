"""The airframe NLP through turbulence shoots with its realisation's winds called: the same rates, value
and derivatives, as the written-out 3-DOF equations the rest of the reference integrates; and at the
3-DOF plant's sub-step, fine enough for the gust field that its flights pass the re-simulation check."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from soarbench.atmosphere import Air, BellThermal, DrydenTurbulence, MeanWind
from soarbench.harness.records import Status
from soarbench.optimal import airframe
from soarbench.optimal.airframe import (
    MAX_SUBSTEP,
    _energy,
    _folded_interval_function,
    _integrate,
    _interval_function,
    _rates_function,
    _realisation_rates,
    _start,
    _substeps,
    resimulate_controls,
)
from soarbench.optimal.result import MAX_RELATIVE_DISCREPANCY
from soarbench.scenarios import Scenario, StartState

AIR = Air((BellThermal(w_max=3.0, radius=60.0, x=20.0), MeanWind(north=1.5),
           DrydenTurbulence(intensity="moderate", seed=5, drift_north=1.5)))


def _scenario() -> Scenario:
    return Scenario(name="dryden-check", air=AIR)


def test_called_rates_are_the_written_out_rates_with_their_derivatives():
    scenario = _scenario()
    written, called = _rates_function(scenario), _realisation_rates(scenario)
    params = ca.DM(AIR.parameter_vector())
    s, c, lam = ca.MX.sym("s", 6), ca.MX.sym("c", 2), ca.MX.sym("lam", 6)
    sc = ca.vertcat(s, c)

    def derivatives(rates):
        value = rates(s, c, params, 12.5)
        return ca.Function("d", [s, c, lam], [value, ca.jacobian(value, sc), ca.hessian(ca.dot(lam, value), sc)[0]])

    state, control, weights = np.array([-30.0, 15.0, 95.0, 9.5, -0.05, 0.7]), np.array([0.09, 0.4]), np.arange(1, 7.0)
    ours = [np.asarray(m, dtype=float) for m in derivatives(called)(state, control, weights)]
    theirs = [np.asarray(m, dtype=float) for m in derivatives(written)(state, control, weights)]
    for a, b in zip(ours, theirs, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * np.max(np.abs(b)))
    # the gust's gradient is in the rates: a different realisation gives other ones
    other = Scenario(name="other", air=Air((*AIR.components[:2], DrydenTurbulence(intensity="moderate", seed=6,
                                                                                  drift_north=1.5))))
    rates_other = np.asarray(_realisation_rates(other)(state, control, params, 12.5), dtype=float)
    assert np.max(np.abs(rates_other - ours[0])) > 1e-3


def test_called_interval_integrates_like_the_written_out_one():
    scenario = _scenario()
    n_air = AIR.n_parameters
    written = _interval_function(_rates_function(scenario), n_air, 0.5, 4)
    called = _interval_function(_realisation_rates(scenario), n_air, 0.5, 4, ca.MX)
    state, control = np.array([-30.0, 15.0, 95.0, 9.5, -0.05, 0.7]), np.array([0.09, 0.4])
    args = (state, control, AIR.parameter_vector(), 3.0)
    np.testing.assert_allclose(np.asarray(called(*args), dtype=float), np.asarray(written(*args), dtype=float),
                               rtol=1e-12, atol=1e-12)


def test_through_turbulence_the_grid_integrates_as_finely_as_the_re_simulation_checks():
    # 40 s of a steady left turn through moderate gusts, on the first (0.5 s) grid
    scenario = Scenario(name="dryden-check", air=AIR, horizon=40.0)
    controls = np.vstack([np.full(80, 0.10), np.full(80, 0.5)])
    x0, air, rates = _start(scenario), AIR.parameter_vector(), _rates_function(scenario)

    def gain(substeps: int) -> float:
        energy = _energy(_integrate(_interval_function(rates, AIR.n_parameters, 0.5, substeps), x0, controls, air, 0.5))
        return float(energy[-1] - energy[0])

    resimulated, inside, _ = resimulate_controls(scenario, controls, 0.5)
    assert inside
    nlp_error = abs(gain(_substeps(scenario, 0.5)) - resimulated)
    assert nlp_error <= 0.1 * MAX_RELATIVE_DISCREPANCY * abs(resimulated)
    # the deterministic flights' sub-step misses the gusts' short waves: far more than the plant's does
    coarse = math.ceil(0.5 / MAX_SUBSTEP)
    assert abs(gain(coarse) - resimulated) > 10 * nlp_error


def test_a_turbulent_airframe_reference_is_its_first_grid_a_flight_that_says_so(monkeypatch):
    # 6 s through 4 Dryden modes per field: small NLPs, solved in CasADi's virtual machine (no compile)
    monkeypatch.setenv("SOARBENCH_NO_COMPILE", "1")
    monkeypatch.setattr(airframe, "TURBULENT_LIMITED_MEMORY_ITERATIONS", 30)
    gusty = Scenario("gusty-short", air=Air((BellThermal(w_max=3.0, radius=60.0),
                                             DrydenTurbulence(intensity="moderate", seed=2, n_modes=4))),
                     start=StartState(x=-30.0, y=0.0, h=100.0), horizon=6.0)
    result = airframe.airframe_optimal(gusty, 1)
    assert result.clairvoyant and result.ok, (result.status, result.ipopt_status)
    assert result.control_interval_s == airframe.TURBULENT_GRIDS[-1] == airframe.DEFAULT_GRIDS[0]
    assert any("grid only" in n and "lower bound" in n for n in result.notes)
    assert "the first grid only" in result.model_version
    # searched with the plant's sub-step, then solved again, warm, with the final one
    assert result.starts[-1].label.startswith(f"sub-steps <= {airframe.TURBULENT_MAX_SUBSTEP:g} s")
    assert result.starts[-1].ipopt_status == "Solve_Succeeded"
    # its iterations count the search's and the warm solve's (the warm solve alone takes a handful)
    searched = max((s for s in result.starts[:-1] if s.nlp_energy_gain is not None), key=lambda s: s.nlp_energy_gain)
    assert result.iterations == searched.iterations + result.starts[-1].iterations > result.starts[-1].iterations
    # its energy is the re-simulated flight of its controls, which keeps the limits
    flown, inside, _ = resimulate_controls(gusty, np.array(result.commands).T, result.control_interval_s)
    assert inside and flown == result.energy_gain_J_per_kg
    assert result.discrepancy <= MAX_RELATIVE_DISCREPANCY * abs(flown)
    # and a shipped entry of it keeps that it is the first grid only
    from soarbench.optimal.shipped import _how_it_was_made

    message = f"3-DOF point mass, (alpha, bank) every 0.5 s; IPOPT {result.ipopt_status}; {'; '.join(result.notes)}"
    assert "through turbulence the 0.5 s grid only" in _how_it_was_made(message, Status.OK)


def test_the_folded_re_simulation_integrates_to_the_bit_as_the_written_out_one():
    scenario = _scenario()
    n_air, rates = AIR.n_parameters, _rates_function(scenario)
    args = (np.array([-30.0, 15.0, 95.0, 9.5, -0.05, 0.7]), np.array([0.09, 0.4]), AIR.parameter_vector(), 3.0)
    written = np.asarray(_interval_function(rates, n_air, 0.5, 16)(*args), dtype=float)
    folded = np.asarray(_folded_interval_function(rates, n_air, 0.5, 16)(*args), dtype=float)
    assert np.array_equal(folded, written)

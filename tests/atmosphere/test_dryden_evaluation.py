"""Dryden turbulence's evaluation: its harmonic recurrence, its span difference by angle addition and its
closed-form gradient are the cosine sums of its modes, and both plants fly the same with them as with three
winds evaluated apart and a differentiated gradient."""

from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np
import pytest

from soarbench.atmosphere import Air, AirComponent, BellThermal, DrydenTurbulence, MeanWind
from soarbench.atmosphere.dryden import BIN_RATIO, DIRECTIONS, HARMONIC_RATIO, MAX_WAVENUMBER
from soarbench.model.plant import Fidelity, initial_state, make_plant

TURBULENCE = DrydenTurbulence(intensity="severe", seed=7, drift_north=1.5, drift_east=-2.0, reference_altitude=60.0)


def _points(count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Points within 3 km of the origin, from below the clip's 10 ft to above its 1000 ft, and times (s)."""
    rng = np.random.default_rng(seed)
    return rng.uniform([-3e3, -3e3, -20.0], [3e3, 3e3, 400.0], (count, 3)), rng.uniform(0.0, 900.0, count)


def _cosine_sums(turbulence: DrydenTurbulence, points: np.ndarray, times: np.ndarray) -> np.ndarray:
    """The field written out: sum a cos(k . (x - W t) + phi) per field, the horizontal one times sigma_u's ratio."""
    drifted = points - times[:, None] * np.array([turbulence.drift_north, turbulence.drift_east, 0.0])
    h, v = turbulence.modes.horizontal, turbulence.modes.vertical
    horizontal = np.cos(drifted @ h.wavevectors.T + h.phases) @ h.amplitudes
    vertical = np.cos(drifted @ v.wavevectors.T + v.phases) @ v.amplitudes
    ratio = turbulence.sigmas_at(points[:, 2])[:, 0] / turbulence.scales.sigma_u
    return np.column_stack((ratio * horizontal[:, 0], ratio * horizontal[:, 1], vertical[:, 2]))


@dataclass(frozen=True)
class _ThreePoints(DrydenTurbulence):
    """The same field, each point evaluated on its own and the gradient by differentiating the wind."""

    kind: ClassVar[str] = "dryden_three_points"

    def wind_span(self, params, position, offset, t, max_offset):
        return AirComponent.wind_span(self, params, position, offset, t, max_offset)

    def wind_and_gradient(self, params, position, t):
        return None


def test_the_modes_are_harmonics_in_four_directions():
    modes = TURBULENCE.modes
    np.testing.assert_array_equal(modes.horizontal.wavevectors, modes.vertical.wavevectors)  # one set, two fields
    wavevectors = modes.horizontal.wavevectors
    n = TURBULENCE.n_modes
    groups = np.repeat(np.arange(DIRECTIONS), [len(range(g, n, DIRECTIONS)) for g in range(DIRECTIONS)])
    axes = []
    for g in range(DIRECTIONS):
        members = wavevectors[groups == g]
        np.testing.assert_allclose(members[1:], HARMONIC_RATIO * members[:-1], rtol=1e-15)
        axes.append(members[0] / np.linalg.norm(members[0]))
    axes = np.array(axes)
    np.testing.assert_allclose(axes.T @ axes, np.eye(3) * DIRECTIONS / 3, atol=1e-12)  # a spherical 2-design
    # one mode in each bin, the bins sqrt 2 apart from pi / 2^(n/2) to pi rad/m
    wavenumber = np.sort(np.linalg.norm(wavevectors, axis=1))
    edges = MAX_WAVENUMBER * BIN_RATIO ** (np.arange(n + 1) - n)
    assert np.all((edges[:-1] <= wavenumber * (1 + 1e-15)) & (wavenumber <= edges[1:] * (1 + 1e-15)))


def test_the_recurrence_is_the_cosine_sum_of_the_modes():
    # measured: within 8.7e-13 m/s (severe: sigma_u = 4.5 m/s) at points within 3 km and 15 minutes of drift;
    # the argument's rounding in a direct cos(k . x) is of the same order
    points, times = _points(500)
    np.testing.assert_allclose(TURBULENCE.sample(points, times), _cosine_sums(TURBULENCE, points, times),
                               rtol=0, atol=1e-11)


def _span_function(air: Air, max_offset: float) -> ca.Function:
    position, offset, t = ca.SX.sym("position", 3), ca.SX.sym("offset", 3), ca.SX.sym("t")
    params = ca.SX.sym("air", air.n_parameters)
    winds = air.wind_span(params, position, offset, t, max_offset)
    return ca.Function("span", [position, offset, t, params], list(winds))


@pytest.mark.parametrize("half_span", [0.9, 20.0])  # the Taylor span phase and binomial tip ratio; libm and pow
def test_the_span_difference_by_angle_addition_is_the_tips_difference(half_span):
    air = Air((TURBULENCE,))
    span, wind = _span_function(air, half_span), air.wind_function()
    params = air.parameter_vector()
    points, times = _points(200, seed=1)
    rng = np.random.default_rng(2)
    for point, t in zip(points, times, strict=True):
        offset = rng.normal(size=3)
        offset *= half_span / np.linalg.norm(offset)
        centre, left, right, difference = (np.asarray(v, dtype=float).ravel() for v in span(point, offset, t, params))
        at = {name: np.asarray(wind(point + side * offset, t, params), dtype=float).ravel()
              for name, side in (("c", 0), ("l", -1), ("r", 1))}
        np.testing.assert_array_equal(left, at["l"])
        np.testing.assert_array_equal(right, at["r"])
        np.testing.assert_array_equal(centre, at["c"])  # the same operations as wind()
        # measured: within 1.4e-12 m/s of the difference of the tips' winds
        np.testing.assert_allclose(difference, at["r"] - at["l"], rtol=0, atol=1e-11)


def test_an_air_without_such_components_takes_the_difference_of_its_tip_sums():
    air = Air((BellThermal(w_max=4.0, radius=50.0, x=30.0, y=-20.0), MeanWind(north=2.0, east=-1.0)))
    span = _span_function(air, 0.9)
    centre, left, right, difference = (np.asarray(v, dtype=float).ravel()
                                       for v in span([10.0, 5.0, 80.0], [0.3, -0.8, 0.2], 3.0, air.parameter_vector()))
    np.testing.assert_array_equal(difference, right - left)
    assert abs(difference[2]) > 1e-3  # the thermal's gradient does reach the tips


def test_the_closed_form_gradient_is_the_winds_derivative():
    air = Air((MeanWind(north=1.0, east=0.5), TURBULENCE))
    position, t, params = ca.SX.sym("position", 3), ca.SX.sym("t"), ca.SX.sym("air", air.n_parameters)
    wind, jacobian, rate = air.wind_and_gradient(params, position, t)
    expression = air.wind(params, position, t)
    check = ca.Function("check", [position, t, params],
                        [wind - expression, jacobian - ca.jacobian(expression, position),
                         rate - ca.jacobian(expression, t), jacobian])
    points, times = _points(200, seed=3)
    points[:4, 2] = [10 * 0.3048, 1000 * 0.3048, 1.0, 310.0]  # at and near the clip's rounded corners
    for point, when in zip(points, times, strict=True):
        wind_error, jacobian_error, rate_error, value = (np.asarray(v, dtype=float)
                                                         for v in check(point, when, air.parameter_vector()))
        np.testing.assert_array_equal(wind_error, 0.0)
        # measured: within 1.8e-15 1/s and m/s^2 of the wind's derivatives (gradients of up to 1.3 1/s)
        np.testing.assert_allclose(jacobian_error, 0.0, atol=1e-12)
        np.testing.assert_allclose(rate_error, 0.0, atol=1e-12)
        assert np.abs(value).max() > 1e-3


@pytest.mark.parametrize("fidelity", list(Fidelity))
def test_the_plants_fly_as_with_three_winds_and_a_differentiated_gradient(fidelity):
    fields = {"shared": TURBULENCE, "apart": _ThreePoints(intensity="severe", seed=7, drift_north=1.5, drift_east=-2.0,
                                                           reference_altitude=60.0)}
    rng = np.random.default_rng(4)
    commands = np.column_stack([rng.uniform(np.radians(-10), 0.0, 5), rng.uniform(-0.7, 0.7, 5)])
    flights = {}
    for name, turbulence in fields.items():
        air = Air((BellThermal(w_max=4.0, radius=50.0), turbulence))
        plant = make_plant(fidelity, air)
        state = initial_state(plant, air, -40.0, 10.0, 100.0, 9.0, heading=0.4)
        rows = [state]
        for command in commands:
            state = np.asarray(plant.step(state, command, air.parameter_vector()), dtype=float).ravel()
            rows.append(state)
        flights[name] = np.array(rows)
    # the same field, only its arithmetic shared: equal to rounding over 5 s of severe turbulence
    np.testing.assert_allclose(flights["shared"], flights["apart"], rtol=1e-10, atol=1e-10)
    calm = make_plant(fidelity, Air((BellThermal(w_max=4.0, radius=50.0),)))
    state = initial_state(calm, Air(), -40.0, 10.0, 100.0, 9.0, heading=0.4)
    for command in commands:
        state = np.asarray(calm.step(state, command, Air((BellThermal(w_max=4.0, radius=50.0),)).parameter_vector()),
                           dtype=float).ravel()
    assert np.max(np.abs(state - flights["shared"][-1])) > 0.1  # the gusts did move the glider

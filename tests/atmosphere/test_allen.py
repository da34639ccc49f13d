"""Allen (2006) thermal: altitude dependence, shape, smoothness, finiteness."""

import math

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import brentq

from soarbench.atmosphere import ALLEN_SHAPE_TABLE, Air, AllenThermal

Z_I = 1200.0
W_STAR = 2.5


def allen_r2(h, z_i=Z_I):
    """Allen's eq. 12, written independently of the module."""
    s = np.asarray(h, dtype=float) / z_i
    return np.maximum(10.0, 0.102 * np.cbrt(s) * (1 - 0.25 * s) * z_i)


def allen_w_peak(h, w_star=W_STAR, z_i=Z_I):
    """Allen's eqs. 11 and 15 with r1/r2 = 0.0011 r2 + 0.14."""
    s = h / z_i
    w_bar = w_star * s ** (1 / 3) * (1 - 1.1 * s)
    r2 = allen_r2(h, z_i)
    r1 = (0.0011 * r2 + 0.14) * r2
    return 3 * w_bar * (r2**3 - r2**2 * r1) / (r2**3 - r1**3)


def evaluator(thermal):
    air = Air((thermal,))
    function, params = air.wind_function(), air.parameter_vector()

    def w(north, east, h):
        return float(function([north, east, h], 0.0, params)[2])

    return w


def test_outer_radius_grows_then_shrinks_as_allen():
    thermal = AllenThermal(w_star=W_STAR, z_i=Z_I)
    h = np.linspace(20.0, 4 * Z_I, 2000)
    r2 = thermal.outer_radius(h)
    # smoothing of the 10 m floor changes r2 by at most 0.5 m
    np.testing.assert_allclose(r2, allen_r2(h), atol=0.5)
    peak = h[np.argmax(r2)]
    assert peak == pytest.approx(Z_I, rel=0.01)  # d r2/dh = 0 at h = z_i
    assert np.all(np.diff(r2[h < 0.98 * Z_I]) > 0)
    assert np.all(np.diff(r2[(h > 1.02 * Z_I) & (h < 3.5 * Z_I)]) < 0)
    assert thermal.outer_radius(Z_I)[0] == pytest.approx(0.0765 * Z_I, rel=1e-3)


def test_inner_radius_ratio_follows_allen():
    thermal = AllenThermal(w_star=W_STAR, z_i=Z_I)
    h = np.array([50.0, 200.0, 600.0, 1000.0])
    r2 = thermal.outer_radius(h)
    np.testing.assert_allclose(thermal.inner_radius(h) / r2, 0.0011 * r2 + 0.14, atol=1e-3)


@pytest.mark.parametrize("h", [50.0, 150.0, 400.0, 700.0, 1000.0])
def test_centre_updraft_is_allen_peak(h):
    w = evaluator(AllenThermal(w_star=W_STAR, z_i=Z_I))
    # at s > 0.5 the downdraft ramp subtracts a little even at the centre: < 0.1 % of w_peak
    assert w(0.0, 0.0, h) == pytest.approx(allen_w_peak(h), rel=2e-3)
    assert w(0.0, 0.0, h) > 0.0


@pytest.mark.parametrize("h", [60.0, 300.0, 800.0])
def test_peak_is_at_the_centre(h):
    thermal = AllenThermal(w_star=W_STAR, z_i=Z_I, x=40.0, y=-25.0)
    w = evaluator(thermal)
    r2 = float(thermal.outer_radius(h)[0])
    centre = w(40.0, -25.0, h)
    ring = [w(40.0 + r * math.cos(a), -25.0 + r * math.sin(a), h)
            for r in np.linspace(0.5, 3 * r2, 40) for a in (0.3, 2.0, 4.4)]
    # Allen's shape peaks at r = -k3 r2 (~1 m), higher than the centre by ~1e-6 of w_peak
    assert max(ring) <= centre * (1 + 1e-5)
    assert min(ring) < 0.2 * centre


def test_half_width_scales_with_outer_radius():
    # below s = 0.5 (no downdraft) and without sink, w/w_peak is a fixed function of r/r2
    thermal = AllenThermal(w_star=W_STAR, z_i=Z_I)
    w = evaluator(thermal)
    ratios = []
    for h in (80.0, 200.0, 350.0, 550.0):
        half = 0.5 * w(0.0, 0.0, h)
        r2 = float(thermal.outer_radius(h)[0])
        r_half = brentq(lambda r, h=h, half=half: w(r, 0.0, h) - half, 0.05 * r2, 2 * r2, xtol=1e-9)
        ratios.append(r_half / r2)
    assert np.ptp(ratios) < 1e-3
    # the 0.25 row's own half-width: 1/(1 + (k1 |rho + k3|)^k2) = 1/2 -> rho = 1/k1 - k3
    k1, _, k3, _ = ALLEN_SHAPE_TABLE[0.25]
    assert np.mean(ratios) == pytest.approx(1 / k1 - k3, rel=5e-3)


def test_downdraft_ring_in_upper_layer_only():
    thermal = AllenThermal(w_star=W_STAR, z_i=Z_I)
    w = evaluator(thermal)
    for h, expect_sink in ((0.3 * Z_I, False), (0.75 * Z_I, True)):
        r2 = float(thermal.outer_radius(h)[0])
        value = w(1.5 * r2, 0.0, h)
        assert (value < -0.05) == expect_sink, (h, value)


def test_environment_sink_matches_allen():
    h, area = 0.3 * Z_I, 4.0e5
    with_sink = evaluator(AllenThermal(w_star=W_STAR, z_i=Z_I, environment_sink=True, area_per_thermal=area))
    without = evaluator(AllenThermal(w_star=W_STAR, z_i=Z_I))
    r2 = float(allen_r2(h))
    s = h / Z_I
    w_bar = W_STAR * s ** (1 / 3) * (1 - 1.1 * s)
    thermal_area = math.pi * r2**2
    expected = -thermal_area * w_bar / (area - thermal_area)  # s < 0.5: no downdraft ramp
    # far from the core the stretch factor (1 - w_s) is ~1
    far = with_sink(6 * r2, 0.0, h) - without(6 * r2, 0.0, h)
    assert far == pytest.approx(expected, rel=0.01)
    assert expected < 0


def test_thermal_ends_above_its_top():
    w = evaluator(AllenThermal(w_star=W_STAR, z_i=Z_I, environment_sink=True, area_per_thermal=4.0e5))
    for h in (1.0 * Z_I, 1.3 * Z_I, 2.0 * Z_I):
        assert abs(w(0.0, 0.0, h)) < 1e-3
        assert abs(w(100.0, 0.0, h)) < 1e-3


@pytest.mark.parametrize("sink", [False, True])
def test_finite_with_finite_gradient_everywhere(sink):
    thermal = AllenThermal(w_star=W_STAR, z_i=Z_I, environment_sink=sink, area_per_thermal=4.0e5)
    air = Air((thermal,))
    position, t = ca.SX.sym("position", 3), ca.SX.sym("t")
    params = ca.SX.sym("air", air.n_parameters)
    up = air.wind(params, position, t)[2]
    function = ca.Function("f", [position, t, params], [up, ca.gradient(up, ca.vertcat(position, t))])
    grid = [[r, 0.0, h] for h in np.linspace(0.0, 2 * Z_I, 121) for r in (0.0, 0.01, 3.0, 50.0, 120.0, 800.0)]
    points = np.array(grid).T
    values, gradients = function.map(points.shape[1])(points, 0.0, air.parameter_vector())
    assert np.all(np.isfinite(np.asarray(values))) and np.all(np.isfinite(np.asarray(gradients)))


@pytest.mark.parametrize("radius_over_r2", [0.0, 0.8, 1.5])
def test_continuous_in_altitude(radius_over_r2):
    # a jump shows as a largest step that does not shrink with the grid spacing
    thermal = AllenThermal(w_star=W_STAR, z_i=Z_I, environment_sink=True, area_per_thermal=4.0e5)
    air = Air((thermal,))
    function = air.wind_function()

    def largest_step(spacing):
        h = np.arange(0.0, 2 * Z_I, spacing)
        r = radius_over_r2 * thermal.outer_radius(h)
        batch = function.map(h.size)
        w = np.asarray(batch(np.vstack([r, 0 * h, h]), 0.0, air.parameter_vector()))[2]
        return np.max(np.abs(np.diff(w)))

    coarse, fine = largest_step(1.0), largest_step(0.1)
    assert fine < 0.2 * coarse
    assert coarse < 0.5  # m/s per metre of altitude, steepest at the ground


def test_continuous_in_radius():
    thermal = AllenThermal(w_star=W_STAR, z_i=Z_I, environment_sink=True, area_per_thermal=4.0e5)
    air = Air((thermal,))
    function = air.wind_function()
    for h in (100.0, 0.7 * Z_I, 0.9 * Z_I):
        steps = []
        for spacing in (0.5, 0.05):
            r = np.arange(0.0, 400.0, spacing)
            w = np.asarray(function.map(r.size)(np.vstack([r, 0 * r, h + 0 * r]), 0.0,
                                                 air.parameter_vector()))[2]
            steps.append(np.max(np.abs(np.diff(w))))
        assert steps[1] < 0.2 * steps[0]

"""Round (bell) and Gedeon thermals: the closed-form values the paper's experiments rely on."""

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from soarbench.atmosphere import Air, BellThermal, GedeonThermal


def updraft(thermal, north, east, h=100.0, t=0.0):
    return Air((thermal,)).wind_at([north, east, h], t)


def test_bell_centre_is_w_max_and_winds_are_vertical():
    thermal = BellThermal(w_max=5.5, radius=37.0, x=12.0, y=-4.0)
    wind = updraft(thermal, 12.0, -4.0)
    assert wind[2] == pytest.approx(5.5, abs=1e-12)
    assert wind[0] == 0.0 and wind[1] == 0.0
    assert np.all(updraft(thermal, 30.0, 20.0)[:2] == 0.0)


@pytest.mark.parametrize("direction_deg", [0.0, 90.0, 135.0, 250.0])
def test_bell_at_one_radius_is_w_max_over_e(direction_deg):
    thermal = BellThermal(w_max=5.5, radius=37.0, x=12.0, y=-4.0)
    angle = math.radians(direction_deg)
    north, east = 12.0 + 37.0 * math.cos(angle), -4.0 + 37.0 * math.sin(angle)
    assert updraft(thermal, north, east)[2] == pytest.approx(5.5 / math.e, rel=1e-12)


def test_bell_does_not_depend_on_altitude():
    thermal = BellThermal()
    assert updraft(thermal, 20.0, 10.0, h=20.0)[2] == updraft(thermal, 20.0, 10.0, h=900.0)[2]


def test_drift_moves_the_centre_with_time():
    thermal = BellThermal(w_max=6.0, radius=40.0, x=-10.0, y=5.0, drift_north=2.0, drift_east=-1.5)
    t = 30.0
    centre = (-10.0 + 2.0 * t, 5.0 - 1.5 * t)
    assert updraft(thermal, *centre, t=t)[2] == pytest.approx(6.0, abs=1e-12)
    # the initial centre is now 75 m from the drifted one
    offset = math.hypot(2.0 * t, 1.5 * t)
    expected = 6.0 * math.exp(-((offset / 40.0) ** 2))
    assert updraft(thermal, -10.0, 5.0, t=t)[2] == pytest.approx(expected, rel=1e-12)
    assert updraft(thermal, centre[0] + 40.0, centre[1], t=t)[2] == pytest.approx(6.0 / math.e, rel=1e-12)


def test_gedeon_crosses_zero_at_one_radius():
    thermal = GedeonThermal(w_max=8.0, radius=50.0)
    assert updraft(thermal, 0.0, 0.0)[2] == pytest.approx(8.0, abs=1e-12)
    assert abs(updraft(thermal, 30.0, 40.0)[2]) < 1e-12  # r = 50 m
    assert updraft(thermal, 0.0, 49.0)[2] > 0.0
    assert updraft(thermal, 0.0, 51.0)[2] < 0.0


@pytest.mark.parametrize("radius", [50.0, 23.0])
def test_gedeon_minimum_at_sqrt2_radius(radius):
    thermal = GedeonThermal(w_max=7.0, radius=radius, x=3.0, y=-2.0)
    function = Air((thermal,)).wind_function()
    params = Air((thermal,)).parameter_vector()
    direction = np.array([0.6, 0.8])  # off-axis ray from the centre

    def w(r):
        north, east = np.array([3.0, -2.0]) + r * direction
        return float(function([north, east, 100.0], 0.0, params)[2])

    result = minimize_scalar(w, bounds=(0.5 * radius, 4 * radius), method="bounded",
                             options={"xatol": 1e-8 * radius})
    assert result.x == pytest.approx(math.sqrt(2) * radius, rel=1e-5)
    assert result.fun == pytest.approx(-7.0 * math.exp(-2), rel=1e-9)


def test_paper_start_is_the_gedeon_minimum():
    # the paper: (-50, -50) is "exactly the lowest" point of its Gedeon thermal [I: R = 50 m]
    thermal = GedeonThermal()
    lowest = updraft(thermal, -50.0, -50.0)[2]
    assert lowest == pytest.approx(-8.0 * math.exp(-2), rel=1e-12)
    for north, east in [(-60.0, -50.0), (-45.0, -50.0), (-50.0, -55.0)]:
        assert updraft(thermal, north, east)[2] > lowest

"""The airframe flies like the paper's glider, and both plants fly the same polar."""

import math

import pytest

from soarbench.env import PITCH_MAX
from soarbench.model.polar import glide_polar


@pytest.fixture(scope="module")
def polars():
    return {fid: glide_polar(fid) for fid in ("sixdof", "pointmass")}


def test_flight_envelope_matches_spec(polars):
    polar = polars["sixdof"]
    # SPEC 1: stall well below the 8 m/s start, cruise near 10 m/s, best L/D >= 15
    assert polar.stall_speed < 7.5
    assert polar.stall_speed > 5.0  # so the paper's 5 m/s limit is a real stall limit
    assert 9.0 < polar.best_glide_speed < 11.0
    assert polar.best_glide_ratio >= 15.0
    assert polar.min_sink_speed < polar.best_glide_speed
    assert 0.2 < polar.min_sink_rate < 0.6


@pytest.mark.parametrize("quantity", ["stall_speed", "min_sink_rate", "min_sink_speed",
                                      "best_glide_ratio", "best_glide_speed"])
def test_sixdof_trim_and_pointmass_agree_within_2_percent(polars, quantity):
    six, three = getattr(polars["sixdof"], quantity), getattr(polars["pointmass"], quantity)
    assert three == pytest.approx(six, rel=0.02)


def test_top_of_pitch_range_holds_min_sink_not_stall(polars):
    polar = polars["sixdof"]
    assert abs(PITCH_MAX - polar.min_sink_pitch) < math.radians(0.5)
    assert PITCH_MAX < polar.pitch.max()  # the steady branch goes on past PITCH_MAX: no stall there

"""Scores an early crash cannot game, and S only where it means something."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from soarbench.atmosphere import DrydenTurbulence
from soarbench.harness.records import Status
from soarbench.model.airframe import GRAVITY
from soarbench.model.polar import glide_polar
from soarbench.report import analysis as an
from tests.report.fixtures import flight, record, scenario

SCENE = scenario("t6-like", (DrydenTurbulence(seed=1),), x=0.0, y=0.0)
MIN_SINK_LOSS = GRAVITY * glide_polar("pointmass").min_sink_rate  # J/kg per s


def _flight(seconds: int, raw_gain: float, controller: str = "c", status: str = Status.OK):
    trajectory = flight((0.0, 0.0), "away", seconds=seconds, climb=0.0)
    end = "horizon" if status == Status.OK else "altitude_below_minimum"
    return record("t", SCENE, controller, trajectory, status=status, end_reason=end, energy_override=raw_gain)


def test_the_survival_floor_is_the_lowest_energy_a_surviving_flight_can_end_with():
    # h >= 20 m and V >= 5 m/s at the end of a surviving flight; start 100 m, 8 m/s [P]
    floor = GRAVITY * 20.0 + 0.5 * 5.0**2 - (GRAVITY * 100.0 + 0.5 * 8.0**2)
    assert an.survival_floor(SCENE.to_dict()) == pytest.approx(floor)
    assert floor == pytest.approx(-804.3, abs=0.1)


def test_an_early_end_with_a_higher_raw_gain_scores_below_the_full_horizon():
    # a flight that hits the floor at 50 s with -571 J/kg raw scores below one that flies the full
    # horizon to -736 J/kg
    early = _flight(50, -571.0, status=Status.TERMINATED)
    full = _flight(100, -736.0)
    assert an.raw_energy_gain(early) == -571.0  # the raw gain is kept as it was flown
    assert an.scored_energy_gain(early) < an.scored_energy_gain(full) == -736.0
    floor = an.survival_floor(SCENE.to_dict())
    assert an.scored_energy_gain(early) == pytest.approx(min(-571.0 - 50 * MIN_SINK_LOSS, floor))
    assert not an.survived(early) and an.survived(full)


def test_a_later_crash_scores_above_an_earlier_one_with_the_same_raw_gain():
    late, early = (_flight(s, -700.0, status=Status.TERMINATED) for s in (90, 40))
    assert an.scored_energy_gain(early) < an.scored_energy_gain(late) <= an.survival_floor(SCENE.to_dict())


@settings(max_examples=200, deadline=None)
@given(end=st.integers(1, 99), raw=st.floats(-1000.0, 5000.0), later=st.floats(0.0, 6000.0))
def test_no_terminated_flight_scores_above_a_survivor_with_the_same_history(end, raw, later):
    # The survivor flew the same energy history to `end`, then on to the horizon; whatever it did after,
    # it ends at or above the survival floor (h >= h_min, V >= V_min). `later` is how far above.
    terminated = _flight(end, raw, status=Status.TERMINATED)
    survivor = _flight(100, an.survival_floor(SCENE.to_dict()) + later)
    assert an.scored_energy_gain(terminated) <= an.scored_energy_gain(survivor)


def test_s_is_not_defined_on_a_span_below_10_m_of_height():
    # E_opt - E_ref = 50 J/kg, below MIN_SCORE_SPAN: the ratio would give S = 4.3
    records = [_flight(100, -786.0, "wings-level"), _flight(100, -736.0, "optimal-interface"),
               _flight(100, -571.0, "fixed-attitude-tuned")]
    scores = an.normalised_scores(records)
    assert 2 not in scores.scores
    assert any("S not defined" in line and "98.1 J/kg" in line for line in scores.missing)
    assert an.MIN_SCORE_SPAN == pytest.approx(GRAVITY * 10.0)


def test_s_is_defined_and_bounded_on_a_real_span():
    records = [_flight(100, -700.0, "wings-level"), _flight(100, 300.0, "optimal-interface"),
               _flight(100, 100.0, "c"), _flight(30, -500.0, "crash", status=Status.TERMINATED)]
    scores = an.normalised_scores(records).scores
    assert scores[2] == pytest.approx(0.8)
    # the crash is scored with its charged energy, below wings-level's full glide
    assert scores[3] < 0 and math.isfinite(scores[3])

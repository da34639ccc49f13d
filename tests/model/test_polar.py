"""The model's polar against its source (LADAC's EasyGlider wing), and both plants fly the same polar."""

import math

import pytest

from soarbench.model.airframe import MODEL_VERSION
from soarbench.model.plant import PITCH_MAX
from soarbench.model.polar import glide_polar, source_polar


@pytest.fixture(scope="module")
def polars():
    return {fid: glide_polar(fid) for fid in ("sixdof", "pointmass")}


@pytest.mark.parametrize("quantity", ["min_sink_rate", "best_glide_ratio"])
def test_polar_agrees_with_the_source_within_10_percent(polars, quantity):
    # the plants fly the trimmed airframe (elevator lift, the autopilot's trim), the source the bare wing
    assert getattr(polars["sixdof"], quantity) == pytest.approx(getattr(source_polar(), quantity), rel=0.10)


def test_flight_envelope_as_the_source_gives_it(polars):
    # Not the paper's envelope (cruise near 10 m/s): LADAC's foam wing glides best at ~7.4 m/s, just
    # above its stall, with L/D ~12 (docs/reproduction.md). The paper's 5 m/s limit stays below the stall.
    polar = polars["sixdof"]
    assert 5.0 < polar.stall_speed < 8.0  # the paper's start at 8 m/s flies
    assert polar.min_sink_speed <= polar.best_glide_speed
    assert 10.0 < polar.best_glide_ratio < 15.0
    assert 0.4 < polar.min_sink_rate < 0.8


@pytest.mark.parametrize("quantity", ["stall_speed", "min_sink_rate", "min_sink_speed",
                                      "best_glide_ratio", "best_glide_speed"])
def test_sixdof_trim_and_pointmass_agree_within_2_percent(polars, quantity):
    six, three = getattr(polars["sixdof"], quantity), getattr(polars["pointmass"], quantity)
    assert three == pytest.approx(six, rel=0.02)


def test_top_of_pitch_range_is_past_the_stall_not_at_minimum_sink(polars):
    polar = polars["sixdof"]
    assert polar.min_sink_pitch < PITCH_MAX
    # the steady glides end (the stall) well inside the box: its top third commands a stall
    assert polar.pitch.max() < PITCH_MAX - math.radians(5.0)


@pytest.mark.slow
def test_soarbench_airframe_prints_the_polar_beside_its_source():
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    command = shutil.which("soarbench", path=str(Path(sys.executable).parent)) or "soarbench"
    out = subprocess.run([command, "airframe"], capture_output=True, text=True, check=True,
                         env={"COLUMNS": "200", "PATH": str(Path(sys.executable).parent)}).stdout
    source = source_polar()
    assert "source (LADAC)" in out and f"model v{MODEL_VERSION}" in out
    assert f"{source.min_sink_rate:.3f}" in out and f"{source.best_glide_ratio:.3f}" in out

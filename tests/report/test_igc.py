"""IGC export: a write-then-read round trip through aerofiles' own reader."""

from __future__ import annotations

import dataclasses
import datetime as dt
import math

import numpy as np
import pytest
from aerofiles.igc import Reader  # a hard dependency (pyproject.toml): never skipped

from soarbench.report import export_igc
from soarbench.report.igc import geodetic_to_local, local_to_geodetic
from tests.report import fixtures as fx  # noqa: E402

# 0.001 minute of arc: 1.852 m of latitude; of longitude 1.852 cos(lat) m
IGC_RESOLUTION_M = 1.852


def _record(trajectory):
    scene = fx.scenario("igc", (fx.BellThermal(),))
    return fx.record("paper-t2", scene, "td3", trajectory, captured=1.0)


def _read(path):
    with open(path, encoding="ascii") as handle:
        return Reader().read(handle)


def test_round_trip_positions_altitudes_fix_count_and_header(tmp_path):
    trajectory = fx.flight((-780.0, -50.0), "circle", climb=1.3)
    path = tmp_path / "flight.igc"
    fixes = export_igc(_record(trajectory), path, date=dt.date(2024, 5, 17))
    parsed = _read(path)
    records = parsed["fix_records"]
    assert not records[0], records[0]  # no record the reader failed on
    assert fixes == len(records[1]) == len(trajectory["t"]) == 101
    lat = np.array([fix["lat"] for fix in records[1]])
    lon = np.array([fix["lon"] for fix in records[1]])
    x, y = geodetic_to_local(lat, lon)
    assert np.max(np.abs(x - trajectory["x"])) <= IGC_RESOLUTION_M
    assert np.max(np.abs(y - trajectory["y"])) <= IGC_RESOLUTION_M * math.cos(math.radians(46.0))
    for key in ("pressure_alt", "gps_alt"):
        assert np.max(np.abs(np.array([fix[key] for fix in records[1]]) - trajectory["h"])) <= 1.0
    times = [fix["datetime"] for fix in records[1]]
    assert times[0] == dt.datetime(2024, 5, 17, 12, 0, 0, tzinfo=times[0].tzinfo)
    assert all((b - a).total_seconds() == 1.0 for a, b in zip(times, times[1:], strict=False))
    header = parsed["header"][1]
    assert header["glider_model"] == "soarbench simulation"
    assert header["pilot"] == "SIMULATED" and header["competition_class"] == "SIMULATED"
    assert header["utc_date"] == dt.date(2024, 5, 17)
    text = path.read_text(encoding="ascii")
    assert "SIMULATED FLIGHT" in text
    assert max(len(line) for line in text.splitlines()) <= 76  # IGC line limit


def test_default_date_is_fixed_and_output_is_reproducible(tmp_path):
    record = _record(fx.flight((-50.0, -50.0), "circle"))
    export_igc(record, tmp_path / "a.igc")
    export_igc(record, tmp_path / "b.igc")
    assert (tmp_path / "a.igc").read_bytes() == (tmp_path / "b.igc").read_bytes()
    assert _read(tmp_path / "a.igc")["header"][1]["utc_date"] == dt.date(2023, 10, 1)


def test_positions_just_south_and_west_of_a_whole_degree(tmp_path):
    # x = -0.4 m lies 0.0002' south of 46 N: a naive rounding writes the invalid minute "60.000"
    trajectory = fx.flight((-50.0, -50.0), "circle")
    trajectory["x"] = [-0.4 + 0.01 * i for i in range(len(trajectory["x"]))]
    trajectory["y"] = [-0.3] * len(trajectory["y"])
    path = tmp_path / "edge.igc"
    export_igc(_record(trajectory), path, reference_lat=46.0, reference_lon=8.0)
    parsed = _read(path)
    assert not parsed["fix_records"][0]
    lat = np.array([fix["lat"] for fix in parsed["fix_records"][1]])
    assert np.max(np.abs(lat - 46.0)) < 2e-5


def test_custom_reference_and_flat_earth_inverse(tmp_path):
    lat, lon = local_to_geodetic(np.array([1000.0]), np.array([-2000.0]), -33.9, 18.4)
    x, y = geodetic_to_local(lat, lon, -33.9, 18.4)
    assert x[0] == pytest.approx(1000.0, abs=1e-9) and y[0] == pytest.approx(-2000.0, abs=1e-9)
    assert lat[0] > -33.9 and lon[0] < 18.4  # north and west of the reference
    path = tmp_path / "south.igc"
    export_igc(_record(fx.flight((-50.0, -50.0), "away")), path, reference_lat=-33.9, reference_lon=18.4)
    fixes = _read(path)["fix_records"][1]
    assert fixes[0]["lat"] < 0 and fixes[0]["lon"] > 0


def test_refuses_records_without_a_trajectory(tmp_path):
    record = dataclasses.replace(_record(fx.flight((-50.0, -50.0), "away")), trajectory={})
    with pytest.raises(ValueError, match="no trajectory"):
        export_igc(record, tmp_path / "x.igc")
    with pytest.raises(ValueError, match="reference_lat"):
        export_igc(_record(fx.flight((-50.0, -50.0), "away")), tmp_path / "x.igc", reference_lat=95.0)

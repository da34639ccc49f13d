"""Export of a results store (soarbench.harness.export): CSV and Parquet, episodes and trajectories.

The records are the store tests' hand-built ones (tests.harness.test_store.make_record): no simulator.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

import pytest

from soarbench.harness.export import export_store
from soarbench.harness.store import ResultStore
from tests.harness.test_store import make_record, report_order

BASE_COLUMNS = [
    "suite", "scenario_name", "controller", "controller_version", "seed", "fidelity", "scenario_digest",
    "privileged", "status", "end_reason", "message", "soarbench_version", "git_commit",
]
TRAJECTORY_KEY_COLUMNS = [
    "suite", "scenario_name", "controller", "controller_version", "seed", "fidelity", "scenario_digest",
]


def test_csv_export_is_deterministic_and_has_the_expected_columns(tmp_path: Path) -> None:
    records = [make_record(i) for i in range(9)]
    with ResultStore(tmp_path / "a.sqlite") as store:
        store.write(records)
        assert export_store(store, tmp_path / "one.csv", "csv") == 9
        assert export_store(store, tmp_path / "two.csv") == 9  # format from the suffix
        export_store(store, tmp_path / "stamped.csv", "csv", created_at=True)
    time.sleep(0.01)
    with ResultStore(tmp_path / "b.sqlite") as other:  # the same run, written later in another order
        other.write(reversed(records[:4]))
        other.write(reversed(records[4:]))
        export_store(other, tmp_path / "three.csv", "csv")
    one = (tmp_path / "one.csv").read_bytes()
    assert one == (tmp_path / "two.csv").read_bytes() == (tmp_path / "three.csv").read_bytes()

    with open(tmp_path / "one.csv", newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    metric_columns = ["metric.centring_error", "metric.energy_gain", "metric.mean_climb",
                      "metric.time_in_thermal"]
    assert list(rows[0]) == [*BASE_COLUMNS, *metric_columns, "scenario"]
    ordered = report_order(records)
    assert [(row["scenario_name"], row["controller"], int(row["seed"])) for row in rows] == [
        (r.scenario_name, r.controller, r.seed) for r in ordered]
    for row, record in zip(rows, ordered, strict=True):
        for name in ("energy_gain", "mean_climb", "time_in_thermal"):
            assert float(row[f"metric.{name}"]) == record.metrics[name]  # exact: floats are written with repr
        assert row["metric.centring_error"] == (repr(record.metrics["centring_error"])
                                                if "centring_error" in record.metrics else "")
        assert row["end_reason"] == (record.end_reason or "")
        assert row["privileged"] == "false"
    with open(tmp_path / "stamped.csv", newline="", encoding="utf-8") as handle:
        header = next(csv.reader(handle))
    assert header == [*BASE_COLUMNS, "created_at", *metric_columns, "scenario"]


def test_trajectory_csv_export_is_a_long_table(tmp_path: Path) -> None:
    records = [make_record(i, n_samples=5 + i) for i in range(3)]
    with ResultStore(tmp_path / "r.sqlite") as store:
        store.write(records)
        assert export_store(store, tmp_path / "traj.csv", "csv", trajectories=True) == 5 + 6 + 7
    with open(tmp_path / "traj.csv", newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0]) == [*TRAJECTORY_KEY_COLUMNS, "t", "airspeed", "altitude", "bank", "energy"]
    first = report_order(records)[0]
    mine = [row for row in rows if int(row["seed"]) == first.seed]
    assert [float(row["altitude"]) for row in mine] == first.trajectory["altitude"]
    assert [float(row["t"]) for row in mine] == first.trajectory["t"]


def test_parquet_export_reads_back(tmp_path: Path) -> None:
    import pyarrow.parquet as pq  # a hard dependency (pyproject.toml): never skipped

    records = [make_record(i) for i in range(7)]
    with ResultStore(tmp_path / "r.sqlite") as store:
        store.write(records)
        assert export_store(store, tmp_path / "episodes.parquet", "parquet") == 7
        export_store(store, tmp_path / "traj.parquet", trajectories=True)
    table = pq.read_table(tmp_path / "episodes.parquet")
    assert table.column_names[: len(BASE_COLUMNS)] == BASE_COLUMNS
    assert str(table.schema.field("seed").type) == "int64"
    assert str(table.schema.field("privileged").type) == "bool"
    ordered = report_order(records)
    assert table.column("seed").to_pylist() == [r.seed for r in ordered]
    assert table.column("metric.energy_gain").to_pylist() == [r.metrics["energy_gain"] for r in ordered]
    assert table.column("metric.centring_error").to_pylist() == [r.metrics.get("centring_error")
                                                                 for r in ordered]
    long = pq.read_table(tmp_path / "traj.parquet")
    assert long.num_rows == sum(len(r.trajectory["t"]) for r in records)
    assert long.column("energy").to_pylist()[:60] == ordered[0].trajectory["energy"]


def test_export_refuses_bad_targets(tmp_path: Path) -> None:
    with ResultStore(tmp_path / "r.sqlite") as store:
        store.write([make_record(0)])
        before = store.path.read_bytes()
        with pytest.raises(ValueError, match="results store itself"):
            export_store(store, store.path, "csv")
        with pytest.raises(ValueError, match="unknown format"):
            export_store(store, tmp_path / "out.xlsx")
        with pytest.raises(ValueError, match="is a directory"):
            export_store(store, tmp_path, "csv")
        assert store.path.read_bytes() == before and len(store) == 1

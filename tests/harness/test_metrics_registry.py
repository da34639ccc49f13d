"""Metrics as registered specs: the registry, plug-ins, a metric that raises, and --recompute.

Recomputing a freshly flown store changes nothing, bit for bit; records without a trajectory (a solver
failure, steady circling) are left as they are; an old or wrong metric is put right without a re-flight.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

from soarbench.atmosphere import Air, BellThermal
from soarbench.harness import metrics as metrics_module
from soarbench.harness import store as store_module
from soarbench.harness.metrics import (
    BUILTIN_METRICS,
    ENTRY_POINT_GROUP,
    FLIGHT_METRICS,
    METRICS_VERSION_KEY,
    MetricPluginWarning,
    MetricSpec,
    compute_metrics,
    recompute_record,
    registered_metrics,
)
from soarbench.harness.records import Status
from soarbench.harness.runner import EpisodeTask, run_episode
from soarbench.harness.store import ResultStore
from soarbench.scenarios import Scenario, StartState
from tests.plugin_site import install_plugin

HELPERS = "tests.harness.faulty_controllers"
SCENARIO = Scenario("near", air=Air((BellThermal(radius=50.0),)), start=StartState(x=0.0, y=-40.0), horizon=12.0)


def _fly(controller: str = f"{HELPERS}:Circling", seed: int = 0):
    return run_episode(EpisodeTask("metrics", SCENARIO, controller, seed=seed, fidelity="pointmass",
                                   time_budget_s=1.0))


def _bits(metrics: dict[str, float]) -> dict[str, bytes]:
    return {name: np.float64(value).tobytes() for name, value in metrics.items()}


def _boom(episode):
    raise ZeroDivisionError("no lift here")


BOOM = MetricSpec("boom_m", "m", _boom, 1, "always raises")


def test_compute_metrics_iterates_the_registry():
    names = set(compute_metrics(SCENARIO.air, _fly().trajectory, [0.001]))
    assert names == {spec.name for spec in BUILTIN_METRICS} | {"decision_time_ms", "decision_time_max_ms"}
    assert set(registered_metrics()) >= {spec.name for spec in BUILTIN_METRICS}
    for spec in BUILTIN_METRICS:
        assert spec.unit and spec.description and spec.version >= 1 and spec.columns
        assert spec.name not in FLIGHT_METRICS
    assert store_module._METRICS_VERSION == METRICS_VERSION_KEY


def test_a_metric_that_raises_is_nan_for_that_metric_only(monkeypatch):
    specs = {**{spec.name: spec for spec in BUILTIN_METRICS}, BOOM.name: BOOM}
    monkeypatch.setattr(metrics_module, "registered_metrics", lambda: specs)
    record = _fly()
    assert record.status == Status.OK
    assert math.isnan(record.metrics["boom_m"]) and math.isfinite(record.metrics["energy_gain_J_per_kg"])
    assert "boom_m: ZeroDivisionError: no lift here" in record.message and "\n" not in record.message
    with pytest.warns(MetricPluginWarning, match="boom_m: ZeroDivisionError"):
        assert math.isnan(compute_metrics(SCENARIO.air, record.trajectory, [])["boom_m"])


def _install(site, entry_points: dict[str, str], module_code: str) -> None:
    """What ``pip install`` of a metrics package leaves on the import path."""
    install_plugin(site, "my_broken_metrics", ENTRY_POINT_GROUP, entry_points, "my_broken_metrics", module_code)


def test_a_plugin_that_cannot_be_used_is_one_warning_line_and_the_rest_still_computes(tmp_path, monkeypatch):
    site = tmp_path / "site"
    code = ("from soarbench.harness.metrics import MetricSpec, energy_gain\n"
            "GOOD = MetricSpec('good_J_per_kg', 'J/kg', energy_gain, 2)\n"
            "CLASH = MetricSpec('duration_s', 's', energy_gain)\n")
    _install(site, {"good_J_per_kg": "my_broken_metrics:GOOD", "missing": "no_such_module_anywhere:X",
                    "not_a_spec": "math:pi", "renamed": "my_broken_metrics:GOOD",
                    "duration_s": "my_broken_metrics:CLASH"}, code)
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setattr(metrics_module, "_PLUGINS", {})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        specs = registered_metrics()
        registered_metrics()  # once per process
    lines = [str(w.message) for w in caught if w.category is MetricPluginWarning]
    assert len(lines) == 4 and all("\n" not in line for line in lines), lines
    text = " | ".join(lines)
    assert "'missing' (no_such_module_anywhere:X) cannot be loaded (ModuleNotFoundError" in text
    assert "'not_a_spec' (math:pi) must name a soarbench.harness.metrics.MetricSpec" in text
    assert "the spec's name is 'good_J_per_kg'; it must be the entry point's name" in text
    assert "'duration_s' is a built-in or flight-time metric and cannot be replaced" in text
    assert specs["duration_s"] is BUILTIN_METRICS[3] and specs["good_J_per_kg"].version == 2
    sys.modules.pop("my_broken_metrics", None)


def _reference_like(record, **changes):
    return dataclasses.replace(record, controller="ref", metrics_version={}, **changes)


def test_recompute_of_a_fresh_store_changes_nothing_and_leaves_records_without_a_trajectory(tmp_path):
    flown = [_fly(), _fly("wings-level"), _fly(f"{HELPERS}:Raises")]  # ok, ok, controller_error after 2 steps
    assert flown[2].status == Status.CONTROLLER_ERROR
    base = flown[0]
    failure = _reference_like(base, seed=1, status=Status.SOLVER_FAILURE, trajectory={}, message="IPOPT: no",
                              metrics={"solve_time_s": 3.0, "ipopt_iterations": 50.0})
    circling = _reference_like(base, seed=2, trajectory={}, metrics={"energy_gain_J_per_kg": 1234.5,
                                                                     "mean_climb_rate_m_s": 1.5})
    # a 3-DOF reference: its own control columns, its control effort computed from them when it was stored
    columns = {k: v for k, v in base.trajectory.items() if k not in ("pitch_cmd", "roll_cmd")}
    airframe = _reference_like(base, seed=3, trajectory={**columns, "alpha": base.trajectory["pitch_cmd"]},
                               metrics={**base.metrics, "control_effort_rad": 0.125})
    path = tmp_path / "r.sqlite"
    with ResultStore(path) as store:
        store.write([*flown, failure, circling, airframe])
        before = {r.key: r for r in store.records()}
    done = subprocess.run([sys.executable, "-m", "soarbench.cli", "results", str(path), "--recompute"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    # only the airframe-like record changed: it gains its metric versions (its numbers stay)
    assert "1 records changed, 3 unchanged, 2 without a trajectory left as they are" in done.stderr, done.stderr
    with ResultStore(path, readonly=True) as store:
        after = {r.key: r for r in store.records()}
    assert after.keys() == before.keys()
    for key, record in after.items():
        assert _bits(record.metrics) == _bits(before[key].metrics), key
        assert (record.status, record.message) == (before[key].status, before[key].message)
    assert after[airframe.key].metrics["control_effort_rad"] == 0.125  # no pitch_cmd stored: kept
    assert "control_effort_rad" not in after[airframe.key].metrics_version
    assert after[airframe.key].metrics_version["energy_gain_J_per_kg"] == 1
    assert after[failure.key].metrics_version == {} and after[circling.key].metrics_version == {}
    assert after[flown[0].key].metrics_version == flown[0].metrics_version != {}


def test_recompute_puts_right_a_record_flown_before_versions(tmp_path):
    record = _fly()
    old = dataclasses.replace(record, metrics={**record.metrics, "captured": 0.5}, metrics_version={})
    new, failures = recompute_record(old)
    assert failures == [] and _bits(new.metrics) == _bits(record.metrics)
    assert new.metrics_version == record.metrics_version
    assert recompute_record(dataclasses.replace(record, trajectory={})) is None
    path = tmp_path / "old.sqlite"
    with ResultStore(path) as store:
        store.write([old])
    done = subprocess.run([sys.executable, "-m", "soarbench.cli", "results", str(path), "--recompute", "--json"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "1 records changed" in done.stderr and len(done.stdout.splitlines()) == 1  # stdout stays JSON lines
    with ResultStore(path, readonly=True) as store:
        (stored,) = store.records()
    assert _bits(stored.metrics) == _bits(record.metrics) and stored.metrics_version == record.metrics_version


def test_the_store_keeps_metric_versions_beside_the_metrics(tmp_path):
    record = _fly()
    with ResultStore(tmp_path / "v.sqlite") as store:
        store.write([record])
        (back,) = store.records()
        assert back.metrics_version == record.metrics_version and back.metrics.keys() == record.metrics.keys()
        bad = dataclasses.replace(record, seed=9, metrics={**record.metrics, METRICS_VERSION_KEY: 1.0})
        with pytest.raises(ValueError, match="'metrics_version' is not a metric name"):
            store.write([bad])
        with pytest.raises(ValueError, match="metrics_version must map metric names to integer versions"):
            store.write([dataclasses.replace(record, seed=9, metrics_version={"captured": "one"})])
        assert store.update_metrics([dataclasses.replace(record, metrics={"captured": 0.0})]) == 1
        assert store.update_metrics([dataclasses.replace(record, seed=99)]) == 0  # not stored: nothing written
        (back,) = store.records()
        assert back.metrics == {"captured": 0.0} and back.trajectory == {}
        stored = store.trajectory(record.key)
        assert stored.keys() == record.trajectory.keys()
        assert all(np.array(stored[k]).tobytes() == np.array(record.trajectory[k]).tobytes() for k in stored)

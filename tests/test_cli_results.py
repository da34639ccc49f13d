"""``soarbench results``: a table that fits 100 columns without cutting a controller's
name, ``--wide`` for every column, and ``--json`` with the message, the controller version and every metric."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess

import pytest

from soarbench.harness.records import Status
from soarbench.harness.store import ResultStore
from tests.report import fixtures as fx
from tests.test_readme import installed_soarbench

LONG = "my_thermal_centring_controller_v2"  # longer than the 14-column table left for a name
PLUGIN = "tests.report.fixtures:ToyTauPolicy"


def _results(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    environ = {k: v for k, v in os.environ.items() if k != "COLUMNS"}
    result = subprocess.run([installed_soarbench(), "results", *args], capture_output=True, text=True,
                            timeout=600, env={**environ, **(env or {})})
    assert result.returncode == 0, result.stderr
    return result


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A user's store: two suites, references on one, a privileged controller, a long name, a user metric."""
    records = []
    for suite, x in (("my-suite", -50.0), ("my-other-suite-with-a-long-name", 50.0)):
        scene = fx.scenario(f"{suite}-start", (fx.BellThermal(w_max=8.0, radius=50.0),), x, -50.0)
        outcomes = {LONG: ("circle", 1.1), "ardusoar": ("circle", 0.9), PLUGIN: ("away", -0.5),
                    "fixed-attitude-tuned": ("circle", 1.4)}
        for r in fx._standard(suite, scene, outcomes):
            privileged = r.privileged or r.controller == "fixed-attitude-tuned"
            metrics = {**r.metrics, "time_in_lift_s": 42.0 if r.controller == LONG else math.nan}
            records.append(dataclasses.replace(r, privileged=privileged, metrics=metrics, controller_version="7"))
    start = (-50.0, -50.0)
    records.append(fx.record("my-suite", fx.scenario("my-suite-start", (fx.BellThermal(w_max=8.0, radius=50.0),),
                                                     -50.0, -50.0),
                             "crashy", fx.flight(start, "away", seconds=5), status=Status.CONTROLLER_ERROR,
                             message="RuntimeError: my controller's own bug"))
    path = tmp_path_factory.mktemp("results") / "results.sqlite"
    with ResultStore(path) as out:
        out.write(records)
    return path


@pytest.mark.parametrize("env", [{"COLUMNS": "100"}, {}], ids=["COLUMNS=100", "piped"])
def test_results_fit_100_columns_and_never_cut_a_name(store, env):
    lines = _results(str(store), env=env).stdout.splitlines()
    too_long = [line for line in lines if len(line) > 100]
    assert not too_long, "\n".join(too_long)
    text = "\n".join(lines)
    for name in (LONG, PLUGIN, "ardusoar", "fixed-attitude-tuned †", "optimal-interface †"):
        assert name in text, text
    assert "…" not in text  # nothing is cut: a long suite name wraps in its column
    header = next(line for line in lines if "controller" in line and "regret" in line)
    assert header.split()[:4] == ["controller", "suite", "fidelity", "runs"]
    row = next(line for line in lines if line.strip().startswith(LONG) and "my-suite " in line)
    assert "(1 seed)" in row  # S with its interval: one seed, so none


def test_results_wide_prints_every_column(store):
    lines = _results(str(store), "--wide").stdout.splitlines()
    header = next(line for line in lines if "controller errors" in line)
    for column in ("mean raw ΔE at end (J/kg)", "captured", "survived", "decision time mean / max (ms)",
                   "solver failures"):
        assert column in header
    assert max(len(line) for line in lines) > 160  # one line per row, as before


def test_results_json_carries_message_version_and_every_metric(store):
    rows = [json.loads(line) for line in _results(str(store), "--json").stdout.splitlines()]
    mine = next(r for r in rows if r["controller"] == LONG and r["suite"] == "my-suite")
    assert mine["controller_version"] == "7" and mine["message"] is None
    assert mine["metrics"]["time_in_lift_s"] == 42.0
    with ResultStore(store, readonly=True) as opened:
        stored = next(r for r in opened.records() if r.controller == LONG and r.suite == "my-suite")
    assert set(mine["metrics"]) == set(stored.metrics)  # every stored metric, none left out
    other = next(r for r in rows if r["controller"] == "ardusoar")
    assert other["metrics"]["time_in_lift_s"] is None  # NaN -> null: the line is valid JSON
    crash = next(r for r in rows if r["controller"] == "crashy")
    assert crash["message"] == "RuntimeError: my controller's own bug" and crash["status"] == "controller_error"

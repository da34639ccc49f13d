"""soarbench as a library: soarbench.run, load_results, evaluate, optimal_references.

The README's "Python API" example runs as a user runs it: a
script in a fresh folder, through the installed package. The rest asserts that the library and the command
agree (same store, same numbers, same printed summary), that bad input is one line naming the parameter
before anything is created, and what each column of the results frame means.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest

import soarbench
from soarbench.api import KEY_COLUMNS, SCORE_COLUMNS, InputError
from soarbench.atmosphere import BellThermal
from soarbench.controllers import ControllerLoadError
from soarbench.harness.records import Status
from soarbench.harness.store import ResultStore
from soarbench.report import analysis
from soarbench.suites import SuiteError
from tests.report import fixtures
from tests.test_readme import code_blocks, section

SOARBENCH = Path(sys.executable).with_name("soarbench")

# The README's "Python API" example, exactly as written there
(EXAMPLE,) = code_blocks(section("Python API"), "python")

SUITE = """
[suite]
name = "api"
description = "two short flights"

[suite.defaults]
horizon = 4
seeds = [0, 1]

[[suite.defaults.air]]
kind = "bell_thermal"
w_max = 4.0
radius = 50.0

[[scenario]]
name = "near"
x = -30.0

[[scenario]]
name = "far"
x = -80.0
"""


@pytest.fixture
def suite_file(tmp_path: Path) -> str:
    path = tmp_path / "api.toml"
    path.write_text(textwrap.dedent(SUITE))
    return str(path)


def cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(SOARBENCH), *args], capture_output=True, text=True, cwd=cwd, timeout=600)


def printed(done: subprocess.CompletedProcess) -> list[str]:
    """stdout less the progress bar's last frame ("episodes ━━━ 2/2 0:00:00")."""
    return [line for line in done.stdout.splitlines() if not line.startswith("episodes ")]


@pytest.mark.slow
def test_the_readme_example_runs(tmp_path):
    (tmp_path / "example.py").write_text(EXAMPLE)
    done = subprocess.run([sys.executable, "example.py"], capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert done.returncode == 0, done.stderr
    scenarios = len(soarbench.api.load_suites("paper-t5")[0].entries)
    lines = done.stdout.splitlines()
    assert lines[0] == f"{2 * scenarios} episodes flown -> {Path('results') / 'results.sqlite'}"
    assert "'fixed-attitude':" in lines[1] and "'wings-level':" in lines[1]
    circled = len(soarbench.api.load_suites("paper-t2")[0].entries)
    assert len(lines) == 2 + 1 + circled  # the evaluate table: a header and a row per scenario
    frame = soarbench.load_results(tmp_path / "results")
    assert len(frame) == 2 * scenarios and set(frame["controller"]) == {"wings-level", "fixed-attitude"}


@pytest.mark.slow
def test_run_and_the_command_store_the_same_numbers_and_print_what_run_returns(tmp_path, suite_file):
    result = soarbench.run(suite_file, "wings-level", results=tmp_path / "lib", fidelity="pointmass")
    # deterministic air: each scenario flies once whatever its seeds say, and the note says so
    assert (result.planned, result.flown, result.skipped, result.errors) == (2, 2, 0, 0)
    assert result.notes and "without seeded air" in result.notes[-1] and "api/near" in result.notes[-1]
    assert result.controllers == {"wings-level": "wings-level"} and result.suites == (("api", 2),)
    done = cli("run", "--suite", suite_file, "--controller", "wings-level", "--results", str(tmp_path / "cmd"),
               "--fidelity", "pointmass", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert f"note: {result.notes[-1]}" in done.stderr.splitlines()
    assert printed(done) == [line.replace(str(result.store), str(tmp_path / "cmd" / "results.sqlite"))
                                        for line in result.lines()]
    lib, cmd = soarbench.load_results(tmp_path / "lib"), soarbench.load_results(tmp_path / "cmd")
    numbers = ["scenario", "seed", "energy_gain_J_per_kg", "energy_gain_scored_J_per_kg", "duration_s"]
    pd.testing.assert_frame_equal(lib[numbers], cmd[numbers])
    # a rerun flies nothing and says where each row came from, in the library and the command alike
    again = soarbench.run(suite_file, ["wings-level"], results=tmp_path / "lib", fidelity="pointmass")
    assert (again.flown, again.skipped) == (0, 2)
    assert again.reused == (("wings-level", result.versions["wings-level"], 2),)
    rerun = cli("run", "--suite", suite_file, "--controller", "wings-level", "--results", str(tmp_path / "lib"),
                "--fidelity", "pointmass", cwd=tmp_path)
    assert printed(rerun) == again.lines()


def test_run_reports_progress_and_notes_as_they_come(tmp_path, suite_file):
    calls, notes = [], []
    soarbench.run(suite_file, "wings-level", results=tmp_path / "r", fidelity="pointmass",
                  progress=lambda done, total: calls.append((done, total)), on_note=notes.append)
    assert calls == [(0, 2), (1, 2), (2, 2)]
    assert notes and "without seeded air" in notes[0]


@pytest.mark.parametrize("options, parameter", [
    ({"jobs": 0}, "jobs must be in [1, 1024], got 0"),
    ({"jobs": 1.5}, "jobs must be an integer"),
    ({"fidelity": "x"}, "fidelity must be sixdof or pointmass, got 'x'"),
    ({"time_budget": 0}, "time_budget must be a number of seconds in (0, 3600], got 0"),
    ({"memory_limit": -1}, "memory_limit must be a number of GiB"),
    ({"executor": "mpi"}, "executor must be local, ray or ray://host:port, got 'mpi'"),
    ({"controllers": []}, "controllers must name at least one controller"),
    ({"suites": []}, "suites must name at least one suite"),
    ({"results": ""}, "results must name a results store"),
])
def test_run_refuses_bad_input_in_one_line_naming_the_parameter(tmp_path, suite_file, options, parameter):
    arguments = {"suites": suite_file, "controllers": "wings-level", "results": tmp_path / "r",
                 "fidelity": "pointmass", **options}
    with pytest.raises(InputError) as refused:
        soarbench.run(**arguments)
    assert str(refused.value).startswith(parameter) and "\n" not in str(refused.value)
    assert not (tmp_path / "r").exists()  # refused before any store is created


def test_run_refuses_an_unknown_controller_and_suite_before_creating_a_store(tmp_path, suite_file):
    with pytest.raises(ControllerLoadError, match="nobody"):
        soarbench.run(suite_file, "nobody", results=tmp_path / "r")
    with pytest.raises(SuiteError, match="no-such-suite"):
        soarbench.run("no-such-suite", "wings-level", results=tmp_path / "r")
    assert not (tmp_path / "r").exists()


def test_load_results_has_every_metric_and_the_scores_of_soarbench_results(tmp_path):
    scene = fixtures.scenario("bell", (BellThermal(w_max=8.0, radius=50.0),))
    records = fixtures._standard("t", scene, {"circler": ("circle", 1.5)})
    # a flight ended at 50 s by the altitude limit: its scored gain is charged for the 50 s it did not fly
    crashed = fixtures.record("t", scene, "crasher", fixtures.flight((-50.0, -50.0), "circle", seconds=50, climb=0.5),
                              status=Status.TERMINATED, end_reason="altitude")
    with ResultStore(tmp_path / "r") as store:
        store.write([*records, crashed])
        stored = store.records()
    frame = soarbench.load_results(tmp_path / "r")
    assert list(frame.columns[:len(KEY_COLUMNS)]) == list(KEY_COLUMNS)
    assert set(SCORE_COLUMNS) <= set(frame.columns)
    assert set(fixtures.record("t", scene, "x", fixtures.flight((0, 0), "away")).metrics) <= set(frame.columns)
    assert len(frame) == len(stored) == 4
    scores, regret = analysis.normalised_scores(stored).scores, analysis.regrets(stored)
    for index, record in enumerate(stored):
        row = frame.iloc[index]
        assert (row["controller"], row["seed"], row["status"]) == (record.controller, record.seed, record.status)
        assert row["energy_gain_raw_J_per_kg"] == pytest.approx(analysis.raw_energy_gain(record))
        assert row["energy_gain_scored_J_per_kg"] == pytest.approx(analysis.scored_energy_gain(record))
        assert row["survived"] == analysis.survived(record)
        assert row["S"] == pytest.approx(scores[index]) and row["regret_J_per_kg"] == pytest.approx(regret[index])
    by_name = frame.set_index("controller")
    assert by_name.loc["wings-level", "S"] == pytest.approx(0.0)
    assert by_name.loc["optimal-interface", "S"] == pytest.approx(1.0)
    assert 0.0 < by_name.loc["circler", "S"] < 1.0
    crash = by_name.loc["crasher"]
    assert not crash["survived"] and crash["end_reason"] == "altitude"
    assert crash["energy_gain_scored_J_per_kg"] < crash["energy_gain_raw_J_per_kg"] == crash["energy_gain_J_per_kg"]


def test_load_results_refuses_a_missing_store_in_one_line(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        soarbench.load_results(tmp_path / "nothing")
    assert not (tmp_path / "nothing").exists()


def test_evaluate_flies_the_numbers_run_stores(tmp_path, suite_file):
    soarbench.run(suite_file, "wings-level", results=tmp_path / "r", fidelity="pointmass")
    stored = soarbench.load_results(tmp_path / "r")
    by_spec = soarbench.evaluate("wings-level", suite_file, fidelity="pointmass")
    numbers = ["suite", "scenario", "seed", "controller", "status", "energy_gain_J_per_kg", "duration_s"]
    flown_order = by_spec[numbers].sort_values(["scenario", "seed"]).reset_index(drop=True)  # the store's order
    pd.testing.assert_frame_equal(flown_order, stored[numbers])
    assert not (tmp_path / "results").exists()  # nothing stored


class Glide:
    """A controller object as a training script holds one: the same object flies every episode."""

    name, version = "glide", "1"

    def __init__(self) -> None:
        self.resets = 0

    def reset(self, scenario, seed):
        self.resets += 1

    def act(self, observation):
        return (0.0, 0.0)


def test_evaluate_flies_a_controller_object_over_the_given_seeds(suite_file):
    glider = Glide()
    frame = soarbench.evaluate(glider, suite_file, fidelity="pointmass", seeds=[3, 4])
    # deterministic air: one flight per scenario, the first seed given
    assert list(zip(frame["scenario"], frame["seed"], strict=True)) == [("near", 3), ("far", 3)]
    assert glider.resets == 2 and set(frame["controller"]) == {"glide"} and set(frame["status"]) == {"ok"}
    assert all(math.isnan(s) for s in frame["S"])  # no references flown: S is not defined


@pytest.mark.parametrize("options, message", [
    ({"fidelity": "x"}, "fidelity must be sixdof or pointmass"),
    ({"seeds": [-1]}, "seeds must be non-negative integers"),
    ({"time_budget": float("nan")}, "time_budget must be a number of seconds"),
])
def test_evaluate_refuses_bad_input(suite_file, options, message):
    with pytest.raises(InputError, match=message.replace("(", r"\(")):
        soarbench.evaluate(Glide(), suite_file, **options)


def test_evaluate_refuses_what_is_not_a_controller(suite_file):
    with pytest.raises(ControllerLoadError, match="reset\\(\\) and act\\(\\)"):
        soarbench.evaluate(object(), suite_file)
    with pytest.raises(ControllerLoadError, match="nobody"):
        soarbench.evaluate("nobody", suite_file)


def test_optimal_references_takes_the_shipped_ones_and_lists_the_rest(tmp_path, suite_file):
    summary = soarbench.optimal_references(suite_file, results=tmp_path / "r", references=("optimal-interface",))
    # the test suite's flights ship no reference: listed, nothing solved (solve_missing=False)
    assert summary.solved == 0 and summary.shipped == 0 and len(summary.not_shipped) == 2
    with pytest.raises(InputError, match="max_seeds"):
        soarbench.optimal_references(suite_file, results=tmp_path / "r", max_seeds=0)


def test_the_api_names_are_exported():
    for name in ("run", "load_results", "evaluate", "optimal_references", "RunResult", "InputError"):
        assert name in soarbench.__all__ and name in dir(soarbench)
        assert getattr(soarbench, name) is getattr(soarbench.api, name)

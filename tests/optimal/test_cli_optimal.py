"""`soarbench optimal` and the scores `soarbench results` adds: bad input, S and regret, beaten references."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from soarbench.atmosphere import Air, BellThermal
from soarbench.harness.records import EpisodeRecord, Status
from soarbench.harness.store import ResultStore
from soarbench.report.analysis import survival_floor
from soarbench.scenarios import Scenario, StartState


def soarbench(*args):
    return subprocess.run([sys.executable, "-m", "soarbench.cli", *args], capture_output=True, text=True,
                          timeout=600, check=False)


@pytest.mark.parametrize("args, field", [
    (["--suite", "no-such-suite"], "no-such-suite"),
    (["--suite", "paper-t2", "--reference", "optimal-magic"], "--reference"),
    (["--suite", "paper-t2", "-j", "0"], "--jobs"),
    (["--suite", "paper-t2", "--starts", "-1"], "--starts"),
    (["--suite", "paper-t2", "--search-budget", "-1"], "--search-budget"),
    (["--suite", "paper-t2", "--starts", "0", "--search-budget", "0"], "--starts 0"),
    (["--suite", "paper-t2", "--executor", "slurm"], "--executor"),
    (["--suite", "paper-t2", "--max-seeds", "0"], "--max-seeds"),
])
def test_bad_optimal_options_get_one_line_and_exit_2(tmp_path, args, field):
    result = soarbench("optimal", "--results", str(tmp_path / "r"), *args)
    assert result.returncode == 2
    assert field in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert "Traceback" not in result.stderr


def record(controller: str, energy: float, privileged: bool = False, status: str = Status.OK) -> EpisodeRecord:
    scenario = Scenario("s", air=Air((BellThermal(),)), start=StartState(x=-50.0, y=-50.0))
    return EpisodeRecord(
        suite="paper-t2", scenario_name="s", scenario_digest=scenario.digest(), scenario=scenario.to_dict(),
        controller=controller, controller_version="1", privileged=privileged, seed=0, fidelity="sixdof",
        status=status, end_reason="horizon" if status == Status.OK else "altitude_below_minimum", message=None,
        metrics={"energy_gain_J_per_kg": energy},
        trajectory={})


def test_results_add_score_and_regret_and_flag_a_beaten_reference(tmp_path):
    with ResultStore(tmp_path / "r.sqlite") as store:
        store.write([record("wings-level", -100.0), record("optimal-interface", 900.0, True),
                     record("good", 400.0), record("too-good", 1000.0),
                     record("optimal-airframe", 1200.0, True), record("optimal-mpc", 950.0, True),
                     record("crashed-early", 950.0, status=Status.TERMINATED)])
    result = soarbench("results", str(tmp_path / "r.sqlite"), "--json")
    assert result.returncode == 0, result.stderr
    rows = {row["controller"]: row for row in map(json.loads, result.stdout.splitlines())}
    assert rows["good"]["score_S"] == pytest.approx(0.5) and rows["good"]["regret_J_per_kg"] == pytest.approx(500.0)
    assert rows["wings-level"]["score_S"] == pytest.approx(0.0)
    assert rows["too-good"]["score_S"] == pytest.approx(1.1)
    assert "too-good" in result.stderr and "reference is wrong" in result.stderr
    # a looser reference above the interface one is expected; a privileged controller above it is not
    assert "optimal-mpc" in result.stderr and "optimal-airframe" not in result.stderr
    # an episode ended early by a limit did not fly the horizon: it cannot beat the reference; it is
    # scored with the charged energy, at most the survival floor (issue 13; no duration stored here,
    # so the whole horizon is charged)
    floor = survival_floor(record("x", 0.0).scenario)
    assert rows["crashed-early"]["score_S"] == pytest.approx((floor + 100.0) / 1000.0)
    assert "crashed-early" not in result.stderr
    table = soarbench("results", str(tmp_path / "r.sqlite"))
    assert "REFERENCE BEATEN" in table.stdout and "too-good" in table.stdout
    assert "optimal-interface †" in table.stdout and "† privileged" in table.stdout


def test_nodes_run_in_parallel_by_default_only_where_one_solve_runs_at_a_time():
    from soarbench.optimal.commands import parallel_nodes_by_default

    assert parallel_nodes_by_default(1, "local", cores=2)
    assert not parallel_nodes_by_default(2, "local", cores=2)  # two solves already take both cores
    assert not parallel_nodes_by_default(1, "local", cores=1)
    assert not parallel_nodes_by_default(1, "ray", cores=16)  # a Ray worker's cores are not known here


@pytest.mark.parametrize("reference", ["optimal-interface", "optimal-airframe"])
def test_the_openmp_choice_reaches_every_solve(tmp_path, monkeypatch, reference):
    import soarbench.optimal.airframe as airframe
    import soarbench.optimal.records as records
    from soarbench.optimal.references import run_references

    asked = []

    def solve(flight, starts, warm_name="", warm_commands=(), openmp=False, **_):  # either solver's call
        asked.append(openmp)
        raise KeyboardInterrupt  # stop before any NLP is built; nothing is stored

    monkeypatch.setattr(records, "solve_interface", solve)  # where a task's records call it
    monkeypatch.setattr(airframe, "airframe_optimal", solve)
    scenario = Scenario("s", air=Air((BellThermal(),)), start=StartState(x=-50.0, y=-50.0), horizon=10.0)
    for openmp in (True, False):
        with ResultStore(tmp_path / f"{openmp}.sqlite") as store, pytest.raises(KeyboardInterrupt):
            run_references([("s", scenario, [0])], store, [reference], shipped=None, openmp=openmp)
    assert asked == [True, False]


@pytest.mark.parametrize("reference", ["optimal-interface", "optimal-airframe"])
def test_through_turbulence_the_nodes_stay_serial(monkeypatch, reference):
    import soarbench.optimal.airframe as airframe
    import soarbench.optimal.solve as solve
    from soarbench.atmosphere import DrydenTurbulence
    from soarbench.optimal.records import airframe_records
    from soarbench.optimal.references import AIRFRAME, INTERFACE, ReferenceTask

    asked = []

    def solver(flight, starts, openmp=False, **_):  # interface_optimal's and airframe_optimal's call
        asked.append((flight.name, openmp))
        raise KeyboardInterrupt  # stop before any NLP is built

    monkeypatch.setattr(solve, "interface_optimal", solver)
    monkeypatch.setattr(solve, "mean_air_optimum", lambda flight, openmp=False: None)
    monkeypatch.setattr(airframe, "airframe_optimal", solver)
    calm = Scenario("calm", air=Air((BellThermal(),)), start=StartState(x=-50.0, y=-50.0), horizon=10.0)
    gusty = Scenario("gusty", air=Air((BellThermal(), DrydenTurbulence(intensity="light"))),
                     start=StartState(x=-50.0, y=-50.0), horizon=10.0)
    for flight in (calm, gusty.with_seed(0)):
        with pytest.raises(KeyboardInterrupt):
            if reference == INTERFACE:
                solve.solve_interface(flight, 1, openmp=True, search_budget=0)  # the NLP's choice only
            else:
                task = ReferenceTask(flight, AIRFRAME, 0, (("s", 0, flight.name),), openmp=True)
                airframe_records(task, flight)
    assert asked == [("calm", True), ("gusty", False)]

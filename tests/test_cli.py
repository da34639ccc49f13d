"""The command line: listing, results, bad input (the README's examples: tests/test_readme.py)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"


def soarbench(*args, cwd=None, check=True, env=None):
    result = subprocess.run([sys.executable, "-m", "soarbench.cli", *args], capture_output=True, text=True,
                            cwd=cwd, timeout=600, env=None if env is None else {**os.environ, **env})
    if check:
        assert result.returncode == 0, result.stderr
    return result


@pytest.mark.slow
def test_list_suites_and_controllers():
    suites = soarbench("list", "suites").stdout.split()
    assert {"paper", "paper-t2", "paper-t6", "general"} <= set(suites)
    controllers = soarbench("list", "controllers").stdout
    assert "fixed-attitude" in controllers and "wings-level" in controllers


@pytest.mark.slow
def test_export_csv(tmp_path):
    soarbench("run", "--suite", "paper-t5", "--controller", "wings-level", "--results", str(tmp_path / "r"),
              "--fidelity", "pointmass")
    soarbench("export", str(tmp_path / "r"), "--out", str(tmp_path / "r.csv"))
    header = (tmp_path / "r.csv").read_text().splitlines()[0]
    assert "metric.energy_gain_J_per_kg" in header


@pytest.mark.parametrize("args, field", [
    (["run", "--suite", "no-such-suite", "--controller", "wings-level"], "no-such-suite"),
    (["run", "--suite", "paper-t2", "--controller", "nobody"], "controller 'nobody'"),
    (["run", "--suite", "paper-t2", "--controller", "wings-level", "-j", "0"], "--jobs"),
    (["run", "--suite", "paper-t2", "--controller", "wings-level", "--fidelity", "x"], "--fidelity"),
    (["run", "--suite", "paper-t2", "--controller", "wings-level", "--executor", "mpi"], "--executor"),
    (["results", "/nonexistent/results"], "does not exist"),
    (["list", "things"], "suites"),
    (["demo", "--roll-deg", "nan"], "--roll-deg"),
    (["run", "--suite", "paper-t2", "--controller", "wings-level", "-j", "two"], "Invalid value for '-j'"),
    (["run", "--controller", "wings-level"], "--suite"),
    (["run", "--suite", "paper-t2", "--controller", "wings-level", "--colour", "red"], "--colour"),
])
def test_bad_input_one_line_exit_2(args, field, tmp_path):
    result = soarbench(*args, check=False, cwd=tmp_path)
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and field in lines[0], result.stderr
    assert "Traceback" not in result.stderr


@pytest.mark.slow
def test_bad_suite_file_and_unwritable_results_keep_existing_results(tmp_path):
    results = tmp_path / "r"
    soarbench("run", "--suite", "paper-t5", "--controller", "wings-level", "--results", str(results),
              "--fidelity", "pointmass")
    before = soarbench("results", str(results), "--json").stdout
    bad = tmp_path / "bad.toml"
    bad.write_text('[suite]\nname = "bad"\n[[scenario]]\nname = "x"\n[[scenario.air]]\nkind = "bell_thermal"\nradius = -5.0\n')  # noqa: E501
    result = soarbench("run", "--suite", str(bad), "--controller", "wings-level", "--results", str(results),
                       check=False)
    assert result.returncode == 2 and "radius" in result.stderr and len(result.stderr.strip().splitlines()) == 1
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    result = soarbench("run", "--suite", "paper-t5", "--controller", "wings-level",
                       "--results", str(blocker / "sub" / "r.sqlite"), check=False)
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    assert soarbench("results", str(results), "--json").stdout == before


def test_controller_whose_constructor_raises_is_one_line_exit_2_and_no_store(tmp_path):
    """One stderr line naming the spec and the error, no traceback, exit 2, and no store is created."""
    results = tmp_path / "results"
    result = soarbench("run", "--suite", "paper-t2", "--controller",
                       "wings-level,tests.harness.faulty_controllers:BrokenConstructor",
                       "--results", str(results), "--fidelity", "pointmass", check=False, cwd=REPO)
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert "tests.harness.faulty_controllers:BrokenConstructor" in lines[0]
    assert "RuntimeError: no weights at /nowhere/policy.zip" in lines[0]
    assert not results.exists()


@pytest.mark.slow
def test_rerun_says_what_it_reused_from_the_store(tmp_path):
    """A rerun says how many episodes it reused, of which controller version and fidelity."""
    args = ("run", "--suite", "paper-t5", "--controller", "wings-level", "--results", str(tmp_path / "r"),
            "--fidelity", "pointmass")
    first = soarbench(*args).stdout
    assert "2 episodes flown, 0 reused" in first
    second = soarbench(*args).stdout
    assert "0 episodes flown, 2 reused from the store (same scenario digest, controller version, seed," \
           " fidelity)" in second
    assert "reused: 2 of wings-level version 1 (pointmass)" in second


@pytest.mark.slow
def test_results_never_pool_fidelities(tmp_path):
    """6-DOF and point-mass episodes of one controller are separate rows, in the table and in --json."""
    results = str(tmp_path / "r")
    for fidelity in ("pointmass", "sixdof"):
        soarbench("run", "--suite", "paper-t5", "--controller", "wings-level", "--results", results,
                  "--fidelity", fidelity)
    lines = soarbench("results", results).stdout.splitlines()
    header = next(line for line in lines if "controller" in line and "fidelity" in line)
    rows = [line for line in lines if "paper-t5" in line and "wings-level" in line and "S not computed" not in line]
    assert len(rows) == 2, "\n".join(lines)
    assert header.index("fidelity") > header.index("controller")
    assert sum("sixdof" in row for row in rows) == 1 and sum("pointmass" in row for row in rows) == 1
    by_json = [json.loads(line) for line in soarbench("results", results, "--json").stdout.splitlines()]
    assert sorted(r["fidelity"] for r in by_json) == ["pointmass"] * 2 + ["sixdof"] * 2


@pytest.mark.slow
def test_results_mark_a_controller_flown_off_its_trained_fidelity(tmp_path):
    """Flown off its declared fidelity: allowed, and marked in the table (‡) and in --json."""
    results = str(tmp_path / "r")
    soarbench("run", "--suite", "paper-t5", "--controller",
              "wings-level,tests.harness.faulty_controllers:SixdofOnly", "--results", results,
              "--fidelity", "pointmass", cwd=REPO)
    table = soarbench("results", results).stdout
    assert "sixdof-only ‡" in table  # stored under the name it declares
    assert "‡ flown on a fidelity it was not trained" in table
    rows = [json.loads(line) for line in soarbench("results", results, "--json").stdout.splitlines()]
    marks = {r["controller"]: r["off_training_fidelity"] for r in rows}
    assert marks == {"wings-level": None, "sixdof-only": True}


@pytest.mark.slow
def test_retrained_weights_are_a_new_version_never_reused(tmp_path):
    """Without an explicit version a learned controller is keyed by its weights' hash: retrained, it flies anew."""
    (tmp_path / "weights").mkdir()
    weights = tmp_path / "weights" / "policy.bin"
    # the controller reads weights outside its module's folder: the host may read them only when told so
    env = {"SOARBENCH_TEST_WEIGHTS": str(weights), "SOARBENCH_HOST_READABLE": str(weights.parent)}
    args = ("run", "--suite", "paper-t5", "--controller", "tests.harness.faulty_controllers:LearnedFromFile",
            "--results", str(tmp_path / "r"), "--fidelity", "pointmass")
    from soarbench.controllers import file_version
    from soarbench.harness.store import ResultStore

    weights.write_bytes(b"first training run")
    first = file_version(weights)
    assert "2 episodes flown, 0 reused" in soarbench(*args, cwd=REPO, env=env).stdout
    weights.write_bytes(b"retrained")
    second = file_version(weights)
    assert "2 episodes flown, 0 reused" in soarbench(*args, cwd=REPO, env=env).stdout
    again = soarbench(*args, cwd=REPO, env=env).stdout
    assert "0 episodes flown, 2 reused" in again and f"version {second}" in again
    with ResultStore(tmp_path / "r", readonly=True) as store:
        assert sorted(r.controller_version for r in store.records()) == sorted([first, first, second, second])


@pytest.mark.slow
def test_version_python_dash_m_and_list_json(tmp_path):
    """--version prints the package version, python -m soarbench works, and list has --json."""
    import soarbench as package
    from tests.test_readme import installed_soarbench

    version = subprocess.run([installed_soarbench(), "--version"], capture_output=True, text=True, timeout=120)
    assert version.returncode == 0 and version.stdout.strip() == f"soarbench {package.__version__}"
    module = subprocess.run([sys.executable, "-m", "soarbench", "list", "suites", "--json"], capture_output=True,
                            text=True, cwd=tmp_path, timeout=120)
    assert module.returncode == 0, module.stderr
    assert {"paper", "paper-t2", "general"} <= set(json.loads(module.stdout))
    controllers = json.loads(soarbench("list", "controllers", "--json").stdout)
    assert controllers["wings-level"] == "soarbench.baselines.fixed_attitude:WingsLevel"


def test_a_failed_run_creates_no_store(tmp_path):
    for args in (["--suite", "no-such-suite", "--controller", "wings-level"],
                 ["--suite", "paper-t2", "--controller", "nobody"]):
        result = soarbench("run", *args, "--results", str(tmp_path / "r"), check=False)
        assert result.returncode == 2
        assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_results_json_carries_the_scored_gain_survival_and_the_flight_facts(tmp_path):
    import math

    from soarbench.harness.records import Status
    from soarbench.harness.store import ResultStore
    from soarbench.report.analysis import survival_floor
    from tests.report.fixtures import flight, record, scenario

    scene = scenario("s", ())
    crash = record("t", scene, "c", flight((0.0, 0.0), "away", seconds=40, climb=-1.0),
                   status=Status.TERMINATED, end_reason="altitude_below_minimum")
    with ResultStore(tmp_path / "r.sqlite") as store:
        store.write([crash])
    result = soarbench("results", str(tmp_path / "r.sqlite"), "--json", check=False)
    assert result.returncode == 0, result.stderr
    row = json.loads(result.stdout.splitlines()[0])
    assert row["survived"] is False and row["captured"] == 0.0 and row["altitude_gain_m"] == -40.0
    assert row["energy_gain_scored_J_per_kg"] <= survival_floor(scene.to_dict())
    assert row["energy_gain_J_per_kg"] > row["energy_gain_scored_J_per_kg"]  # the raw gain, uncharged
    assert math.isfinite(row["decision_time_ms"])


def test_dash_h_is_help():
    result = soarbench("-h", check=False)
    assert result.returncode == 0 and "Usage" in result.stdout

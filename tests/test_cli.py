"""The command line: the README's own controller example, listing, results, bad input."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def soarbench(*args, cwd=None, check=True):
    result = subprocess.run([sys.executable, "-m", "soarbench.cli", *args], capture_output=True, text=True,
                            cwd=cwd, timeout=600)
    if check:
        assert result.returncode == 0, result.stderr
    return result


def _readme_controller() -> str:
    section = README.read_text().split("## Write your own controller", 1)[1]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)[0]


def test_readme_controller_example_runs_through_the_cli(tmp_path):
    code = _readme_controller()
    assert len(code.strip().splitlines()) <= 30
    (tmp_path / "my_controller.py").write_text(code)
    run = soarbench("run", "--suite", "paper-t2", "--controller", "my_controller:TauFollower",
                    "--results", str(tmp_path / "results"), "--fidelity", "pointmass", cwd=tmp_path)
    assert "4 episodes flown" in run.stdout
    lines = soarbench("results", str(tmp_path / "results"), "--json", cwd=tmp_path).stdout.splitlines()
    rows = [json.loads(line) for line in lines]
    assert len(rows) == 4 and {r["controller"] for r in rows} == {"my_controller:TauFollower"}
    assert all(r["status"] in ("ok", "terminated") for r in rows)
    assert all(isinstance(r["energy_gain_J_per_kg"], float) for r in rows)
    table = soarbench("results", str(tmp_path / "results"), cwd=tmp_path).stdout
    assert "paper-t2" in table and "my_controller:TauFollower" in table


def test_list_suites_and_controllers():
    suites = soarbench("list", "suites").stdout.split()
    assert {"paper", "paper-t2", "paper-t6", "general"} <= set(suites)
    controllers = soarbench("list", "controllers").stdout
    assert "fixed-attitude" in controllers and "wings-level" in controllers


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

"""The README's examples, exactly as written, through the installed ``soarbench`` command.

Each test copies a code block out of README.md and runs it from an empty working directory with the
entry point that ``pip install`` puts next to the interpreter, as a reader would; not through
``python -m soarbench.cli`` from the repository, which would hide import-path problems.
"""

import json
import shlex
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from tests.plugin_site import install_plugin

README = Path(__file__).resolve().parents[1] / "README.md"


def installed_soarbench() -> str:
    """The installed console script (next to this interpreter, else on PATH)."""
    candidate = Path(sys.executable).with_name("soarbench")
    found = str(candidate) if candidate.is_file() else shutil.which("soarbench")
    assert found, "the soarbench command is not installed (pip install -e .)"
    return found


def soarbench(*args: str, cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    result = subprocess.run([installed_soarbench(), *args], capture_output=True, text=True, cwd=cwd, timeout=600)
    if check:
        assert result.returncode == 0, result.stderr
    return result


def section(title: str) -> str:
    """The README text from the heading ``## title`` to the next ``## `` heading."""
    text = README.read_text(encoding="utf-8")
    assert f"\n## {title}\n" in text, f"README.md has no section {title!r}"
    return text.split(f"\n## {title}\n", 1)[1].split("\n## ", 1)[0]


def code_blocks(text: str, language: str = "") -> list[str]:
    """The fenced blocks of ``text`` whose info string is ``language`` ("" for a bare fence)."""
    blocks, current, info = [], None, ""
    for line in text.splitlines(keepends=True):
        if line.startswith("```"):
            if current is None:
                current, info = [], line[3:].strip()
            else:
                if info == language:
                    blocks.append("".join(current))
                current = None
        elif current is not None:
            current.append(line)
    return blocks


def stored(results: Path, cwd: Path) -> list[dict]:
    return [json.loads(line) for line in soarbench("results", str(results), "--json", cwd=cwd).stdout.splitlines()]


@pytest.mark.slow
def test_readme_suite_file_flies_every_scenario(tmp_path):
    """The README's suite file flies every scenario: one outside every sub-suite under the suite's own name."""
    (example,) = code_blocks(section("Write a suite"), "toml")
    (tmp_path / "my-suite.toml").write_text(example)
    data = tomllib.loads(example)
    seeds = {s["name"]: len(s.get("seeds", range(s.get("n_seeds", 1)))) for s in data["scenario"]}
    assert seeds == {"wide-weak": 1, "turbulent-drift": 5}
    controllers = ("wings-level", "fixed-attitude")
    run = soarbench("run", "--suite", "my-suite.toml", "--controller", ",".join(controllers),
                    "--results", "results", "--fidelity", "pointmass", cwd=tmp_path)
    expected = sum(seeds.values()) * len(controllers)
    assert f"{expected} episodes flown" in run.stdout
    rows = stored(tmp_path / "results", tmp_path)
    assert len(rows) == expected
    # a sub-suite's scenarios under the sub-suite's name, the others under the suite's own name
    assert {(r["suite"], r["scenario"]) for r in rows} == {("my-suite-calm", "wide-weak"),
                                                          ("my-suite", "turbulent-drift")}
    assert "my-suite-calm" in run.stdout and "my-suite (1 scenario)" in run.stdout
    table = soarbench("results", "results", cwd=tmp_path).stdout
    assert "my-suite-calm" in table and "my-suite " in table


@pytest.mark.slow
def test_readme_controller_runs_as_written_through_the_installed_command(tmp_path):
    """The README's controller, saved where the user runs, imports and flies through the installed command."""
    text = section("Write your own controller")
    (code,) = code_blocks(text, "python")
    assert len(code.strip().splitlines()) <= 30
    (tmp_path / "my_controller.py").write_text(code)  # "save it as my_controller.py next to where you run"
    (commands,) = code_blocks(text, "")
    lines = [line for line in commands.splitlines() if line.strip()]
    assert [line.split()[:2] for line in lines] == [["soarbench", "run"], ["soarbench", "results"]]
    outputs = [soarbench(*shlex.split(line)[1:], cwd=tmp_path).stdout for line in lines]
    assert "4 episodes flown" in outputs[0]
    assert "paper-t2" in outputs[1] and "tau-follower" in outputs[1]  # stored under the name it declares
    rows = stored(tmp_path / "results", tmp_path)
    assert len(rows) == 4 and {r["controller"] for r in rows} == {"tau-follower"}
    assert {r["fidelity"] for r in rows} == {"sixdof"}
    assert all(r["status"] in ("ok", "terminated") for r in rows)
    assert all(isinstance(r["energy_gain_J_per_kg"], float) for r in rows)


METRIC_SUITE = """[suite]
name = "metric-check"

[[scenario]]
name = "thermal-ahead"
x = -60.0
y = 0.0
horizon = 30

[[scenario.air]]
kind = "bell_thermal"
w_max = 3.0
radius = 60.0
"""


@pytest.mark.slow
def test_readme_add_a_metric_recomputes_a_store_flown_before_it(tmp_path):
    """The README's "Add a metric" example, as written: a store flown without it gets it by --recompute.

    ``pip install -e .`` of the reader's package is stood in for by what it leaves on the import path
    (the module and a ``*.dist-info`` folder holding ``entry_points.txt``), on ``PYTHONPATH`` of the
    installed command, as tests/atmosphere/test_air_plugins.py does for "Add a thermal".
    """
    import math
    import os

    import numpy as np

    from soarbench.harness.metrics import ENTRY_POINT_GROUP
    from soarbench.harness.store import ResultStore

    text = section("Add a metric")
    (code,) = code_blocks(text, "python")
    (table,) = code_blocks(text, "toml")
    (command,) = [line for line in code_blocks(text, "")[0].splitlines() if line.strip()]
    assert len(code.strip().splitlines()) <= 20
    entry_points = tomllib.loads(table)["project"]["entry-points"][ENTRY_POINT_GROUP]
    site = tmp_path / "site"
    install_plugin(site, "my_metrics", ENTRY_POINT_GROUP, entry_points, "my_metrics", code)
    work = tmp_path / "work"
    work.mkdir()
    (work / "metric-check.toml").write_text(METRIC_SUITE)
    # flown before the metric is installed
    soarbench("run", "--suite", "metric-check.toml", "--controller", "wings-level", "--results", "results/",
              "--fidelity", "pointmass", cwd=work)
    with ResultStore(work / "results", readonly=True) as store:
        (before,) = store.records()
    (name,) = entry_points
    assert name not in before.metrics and name not in before.metrics_version

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(site), os.environ.get("PYTHONPATH")]))}
    args = shlex.split(command)
    assert args[:2] == ["soarbench", "results"] and "--recompute" in args
    done = subprocess.run([installed_soarbench(), *args[1:]], capture_output=True, text=True, cwd=work, env=env,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    assert "1 records changed" in done.stderr and "warning" not in done.stderr, done.stderr
    with ResultStore(work / "results", readonly=True) as store:
        (after,) = store.records(with_trajectories=True)
    t, w = np.array(after.trajectory["t"]), np.array(after.trajectory["w"])
    assert after.metrics[name] == float(np.sum(np.diff(t)[w[1:] > 0.0])) > 0.0  # it starts inside the thermal
    assert after.metrics_version == {**before.metrics_version, name: 1}
    # every other metric as flown, bit for bit
    assert {k: v for k, v in after.metrics.items() if k != name}.keys() == before.metrics.keys()
    for key, value in before.metrics.items():
        assert np.float64(after.metrics[key]).tobytes() == np.float64(value).tobytes() or (
            math.isnan(value) and math.isnan(after.metrics[key])), key

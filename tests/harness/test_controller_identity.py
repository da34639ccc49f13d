"""What a plugged-in controller's records are keyed by: its declared name and a version that changes with it.

Through the installed command, with a controller file in the working directory as the README says.
"""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from soarbench.harness.store import ResultStore

SUITE = """
[suite]
name = "identity"
description = "two short flights"

[suite.defaults]
horizon = 4
{seeds}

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

GLIDER = """
class Glide:
    {declarations}

    def reset(self, scenario, seed):
        pass

    def act(self, observation):
        return ({pitch}, 0.0)
"""


def soarbench(*args, cwd, check=True):
    result = subprocess.run([sys.executable, "-m", "soarbench.cli", *args], capture_output=True, text=True,
                            cwd=cwd, timeout=600)
    if check:
        assert result.returncode == 0, result.stderr
    return result


def write(folder: Path, module: str, declarations: str, pitch: str = "0.02") -> None:
    (folder / f"{module}.py").write_text(GLIDER.format(declarations=declarations, pitch=pitch))


def suite(folder: Path, seeds: str = "seeds = [0]") -> str:
    path = folder / "identity.toml"
    path.write_text(textwrap.dedent(SUITE.format(seeds=seeds)))
    return str(path)


def stored(folder: Path) -> list:
    with ResultStore(folder / "r") as store:
        return store.records()


def run(folder: Path, controller: str, *extra: str, check=True, suite_file: str | None = None):
    return soarbench("run", "--suite", suite_file or suite(folder), "--controller", controller, "--results",
                     str(folder / "r"), "--fidelity", "pointmass", *extra, cwd=folder, check=check)


@pytest.mark.slow
def test_a_declared_name_is_the_stored_id(tmp_path):
    write(tmp_path, "mine", 'name = "my-glider"\n    version = "1"')
    run(tmp_path, "mine:Glide")
    assert {r.controller for r in stored(tmp_path)} == {"my-glider"}
    again = run(tmp_path, "mine:Glide")
    assert "reused: 2 of my-glider version 1" in again.stdout


@pytest.mark.slow
def test_a_controller_without_version_is_versioned_by_its_source_and_never_reused_after_an_edit(tmp_path):
    write(tmp_path, "noversion", 'name = "no-version"')
    first = run(tmp_path, "noversion:Glide")
    assert "declares no version" in first.stderr and "noversion.py" in first.stderr
    versions = {r.controller_version for r in stored(tmp_path)}
    assert len(versions) == 1 and next(iter(versions)).startswith("source-")
    write(tmp_path, "noversion", 'name = "no-version"', pitch="0.05")  # the code changed, no version bumped
    second = run(tmp_path, "noversion:Glide")
    assert "reused: " not in second.stdout
    records = stored(tmp_path)
    assert len({r.controller_version for r in records}) == 2 and len(records) == 4


@pytest.mark.parametrize("declarations, field", [
    ('name = "wings-level"\n    version = "1"', "registered controller"),
    ('name = ""\n    version = "1"', "name must be"),
])
def test_a_name_that_is_not_one_is_refused_in_one_line(tmp_path, declarations, field):
    write(tmp_path, "bad", declarations)
    result = run(tmp_path, "bad:Glide", check=False)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2 and len(lines) == 1 and field in lines[0], result.stderr
    assert not (tmp_path / "r").exists()


def test_two_controllers_claiming_one_name_with_different_versions_are_refused(tmp_path):
    write(tmp_path, "one", 'name = "twin"\n    version = "1"')
    write(tmp_path, "two", 'name = "twin"\n    version = "2"')
    result = run(tmp_path, "one:Glide,two:Glide", check=False)
    assert result.returncode == 2 and "both declare the name 'twin'" in result.stderr


def test_one_controller_named_two_ways_flies_once(tmp_path):
    write(tmp_path, "same", 'name = "same"\n    version = "1"')
    (tmp_path / "factory.py").write_text("from same import Glide\n\ndef make():\n    return Glide()\n")
    run(tmp_path, "same:Glide,factory:make")
    records = stored(tmp_path)
    assert [r.controller for r in records] == ["same", "same"]


@pytest.mark.slow
def test_a_deterministic_scenario_flies_once_whatever_its_seeds_say(tmp_path):
    write(tmp_path, "mine", 'name = "my-glider"\n    version = "1"')
    result = run(tmp_path, "mine:Glide", suite_file=suite(tmp_path, seeds="n_seeds = 3"))
    assert "fly once per controller" in result.stderr and "identity/near" in result.stderr
    assert sorted((r.scenario_name, r.seed) for r in stored(tmp_path)) == [("far", 0), ("near", 0)]


@pytest.mark.slow
def test_commands_in_degrees_are_flown_clipped_and_said(tmp_path):
    write(tmp_path, "degrees", 'name = "degrees"\n    version = "1"', pitch="5.0")
    result = run(tmp_path, "degrees:Glide")
    assert "degrees instead of radians?" in result.stdout, result.stdout
    assert all("clipped by more than 1 rad" in (r.message or "") for r in stored(tmp_path))


@pytest.mark.slow
def test_a_run_prints_each_controllers_first_error(tmp_path):
    (tmp_path / "broken.py").write_text(textwrap.dedent("""
        class Broken:
            name, version = "broken", "1"

            def reset(self, scenario, seed):
                pass

            def act(self, observation):
                raise RuntimeError("the vario is unplugged")
    """))
    result = run(tmp_path, "broken:Glide".replace("Glide", "Broken"))
    assert "broken, first message: controller_error: RuntimeError: the vario is unplugged" in result.stdout


@pytest.mark.slow
def test_export_igc_takes_a_controller_id_with_slashes(tmp_path):
    write(tmp_path, "slashed", 'name = "team/glider"\n    version = "1"')
    run(tmp_path, "slashed:Glide")
    out = tmp_path / "flight.igc"
    soarbench("export-igc", str(tmp_path / "r"), "--episode", "identity/near/team/glider/0", "--out", str(out),
              cwd=tmp_path)
    assert out.read_text().count("\nB") >= 4  # one B fix per second of the 4 s flight


def test_executor_ray_without_ray_is_one_line_exit_2(tmp_path):
    code = ("import sys; sys.modules['ray'] = None; sys.argv = ['soarbench'] + sys.argv[1:];"
            " from soarbench.cli import main; main()")
    result = subprocess.run([sys.executable, "-c", code, "run", "--suite", "paper-t2", "--controller",
                             "wings-level", "--executor", "ray", "--results", str(tmp_path / "r")],
                            capture_output=True, text=True, cwd=tmp_path, timeout=600)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2 and len(lines) == 1 and "'ray' package" in lines[0], result.stderr
    assert not (tmp_path / "r").exists()


def test_license_is_an_spdx_string():
    import tomllib

    project = tomllib.loads((Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT"
    json.dumps(project)  # plain data only


def test_building_a_classic_controller_imports_neither_scipy_nor_torch():
    # every controller host imports what its controller needs and no more: scipy (0.35 s here) and torch
    # (1.4 s) would be paid at the start of every hosted run of a controller that never calls them
    import subprocess
    import sys

    code = ("import sys; from soarbench.controllers import make_controller; make_controller('pilot-centring');"
            " print(sorted({m.split('.')[0] for m in sys.modules} & {'scipy', 'torch'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_a_controller_host_builds_td3_without_the_simulator():
    """The TD3 policy maps actions through soarbench.command_box and the host checks trained_fidelities
    against soarbench.controllers' names: building td3 in a fresh interpreter marked as a host imports
    neither CasADi (the plant, the air) nor gymnasium, and those names are the plant's."""
    import subprocess
    import sys

    from soarbench.controllers import FIDELITY_NAMES
    from soarbench.model.plant import FIDELITIES

    assert FIDELITY_NAMES == FIDELITIES
    code = ("import sys; sys.modules['__main__'].SOARBENCH_CONTROLLER_HOST = True;"
            " from soarbench.controllers import make_controller, trained_fidelities;"
            " trained_fidelities(make_controller('td3'));"
            " print(sorted({m.split('.')[0] for m in sys.modules} & {'casadi', 'gymnasium'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"

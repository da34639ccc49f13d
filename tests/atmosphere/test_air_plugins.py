"""Air components as plug-ins (entry-point group ``soarbench.air``): the README's thermal, flown and measured.

The README's "Add a thermal" example is used exactly as written: its module, its entry-point table
and its suite file. ``pip install -e .`` of the reader's package is stood in for by what it leaves on
the import path: the module and a ``*.dist-info`` folder holding ``entry_points.txt`` (how
``importlib.metadata`` finds every installed distribution), on ``PYTHONPATH`` for the installed
``soarbench`` command and on ``sys.path`` in this process.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import math
import os
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from soarbench.atmosphere import (
    BUILTIN_COMPONENTS,
    ENTRY_POINT_GROUP,
    BellThermal,
    Thermal,
    component_class,
    component_kinds,
    registry,
    thermals_of,
)
from soarbench.harness.metrics import compute_metrics
from soarbench.harness.runner import TIMING_METRICS
from soarbench.harness.store import ResultStore
from soarbench.scenarios import Scenario
from soarbench.suites import SuiteError, parse_suite
from tests.plugin_site import install_plugin
from tests.test_readme import code_blocks, installed_soarbench, section

MODULE = "my_thermals"


def _example() -> dict[str, str]:
    """The README's module, entry-point table, suite file and commands."""
    text = section("Add a thermal")
    (code,) = code_blocks(text, "python")
    tables = {next(iter(tomllib.loads(block))): block for block in code_blocks(text, "toml")}
    (commands,) = code_blocks(text, "")
    return {"code": code, "entry_points": tables["project"], "suite": tables["suite"], "commands": commands}


def _soarbench(*args: str, cwd: Path, site: Path) -> subprocess.CompletedProcess:
    """The installed command, as a reader runs it, with ``site`` (the stand-in install) importable."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(site), os.environ.get("PYTHONPATH")]))}
    result = subprocess.run([installed_soarbench(), *args], capture_output=True, text=True, cwd=cwd, env=env,
                            timeout=600)
    assert result.returncode == 0, result.stderr
    return result


def _install(site: Path, distribution: str, entry_points: dict[str, str], module_code: str | None = None) -> None:
    """What ``pip install`` leaves in ``site``: the module (if any) and the distribution's metadata."""
    install_plugin(site, distribution, ENTRY_POINT_GROUP, entry_points, MODULE, module_code)


@pytest.fixture
def plugin_site(tmp_path, monkeypatch):
    """A folder first on ``sys.path`` for this test; the plug-in module and loaded classes are forgotten after."""
    site = tmp_path / "site"
    site.mkdir()
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setattr(registry, "_LOADED", {})
    yield site
    sys.modules.pop(MODULE, None)


def test_the_builtin_components_are_registered_as_entry_points():
    """soarbench's pyproject.toml registers each built-in component, by its kind, as a plug-in would."""
    entries = {ep.name: ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}
    assert set(BUILTIN_COMPONENTS) <= set(entries)
    for kind, cls in BUILTIN_COMPONENTS.items():
        assert entries[kind].load() is cls and cls.kind == kind
    assert component_kinds() == sorted(entries)


@pytest.mark.slow
def test_the_readme_thermal_flies_through_the_cli_and_its_metrics_are_computed(tmp_path, plugin_site):
    example = _example()
    assert len(example["code"].strip().splitlines()) <= 32
    entry_points = tomllib.loads(example["entry_points"])["project"]["entry-points"][ENTRY_POINT_GROUP]
    _install(plugin_site, "my_thermals", entry_points, example["code"])
    work = tmp_path / "work"
    work.mkdir()
    (work / "my-thermal.toml").write_text(example["suite"])

    lines = [line for line in example["commands"].splitlines() if line.strip()]
    assert [line.split()[:2] for line in lines] == [["soarbench", "run"], ["soarbench", "results"]]
    outputs = [_soarbench(*shlex.split(line)[1:], cwd=work, site=plugin_site).stdout for line in lines]
    assert "1 episodes flown" in outputs[0] and "0 failed" in outputs[0]
    assert "my-thermal" in outputs[1]

    # in this process: the class the entry point names, a Thermal that the metrics see
    (kind,) = entry_points
    cls = component_class(kind)
    assert cls.__module__ == MODULE and issubclass(cls, Thermal) and cls.kind == kind
    with ResultStore(work / "results", readonly=True) as store:
        (record,) = store.records(with_trajectories=True)
    assert record.status == "ok" and record.end_reason == "horizon"
    scenario = Scenario.from_dict(record.scenario)
    assert scenario.digest() == record.scenario_digest
    (thermal,) = thermals_of(scenario.air)
    assert type(thermal) is cls
    # the flown updraft is the plug-in's law: w = w_max / (1 + (r/R)^2) at the start (-80, 0) m
    start = scenario.start
    expected_w = thermal.w_max / (1 + (start.x**2 + start.y**2) / thermal.radius**2)
    assert record.trajectory["w"][0] == pytest.approx(expected_w, rel=1e-6)
    np.testing.assert_allclose(scenario.air.wind_at((start.x, start.y, start.h)), [0.0, 0.0, expected_w],
                               rtol=1e-12, atol=0.0)

    metrics = record.metrics
    assert metrics["duration_s"] == pytest.approx(scenario.horizon, abs=1e-9)
    assert all(math.isfinite(metrics[name]) for name in ("energy_gain_J_per_kg", "altitude_gain_m"))
    assert metrics["captured"] in (0.0, 1.0)  # NaN where the air has no Thermal
    recomputed = compute_metrics(scenario.air, record.trajectory, decision_times_s=[])
    for name, value in recomputed.items():
        if name not in TIMING_METRICS:
            assert value == metrics[name] or (math.isnan(value) and math.isnan(metrics[name])), name

    # an optimal reference of the plug-in thermal (the steady-circling climb: milliseconds) and a report figure
    _soarbench("optimal", "--suite", "my-thermal.toml", "--reference", "steady-circling", "--results", "results",
               cwd=work, site=plugin_site)
    with ResultStore(work / "results", readonly=True) as store:
        (circling,) = store.records(controller="steady-circling")
    assert circling.status == "ok" and math.isfinite(circling.metrics["mean_climb_rate_m_s"])
    assert circling.metrics["updraft_m_s"] <= thermal.w_max
    _soarbench("report", "results", "--out", "report", cwd=work, site=plugin_site)
    figures = sorted(p.name for p in (work / "report" / "figures").iterdir())
    assert any(name.endswith(".svg") or name.endswith(".png") for name in figures), figures


def _suite_with(kind: str) -> str:
    return (f'[suite]\nname = "s"\n\n[[scenario]]\nname = "one"\n\n[[scenario.air]]\nkind = "{kind}"\n'
            "w_max = 3.0\nradius = 60.0\n")


def test_a_broken_plugin_is_one_line_and_only_where_it_is_used(plugin_site):
    code = _example()["code"]
    _install(plugin_site, "broken_thermals", {
        "missing_module": "no_such_module_anywhere:Cone",
        "not_a_component": "math:pi",
        "wrong_kind": f"{MODULE}:LorentzThermal",
        "bell_thermal": f"{MODULE}:LorentzThermal",  # a plug-in cannot replace a built-in
    }, code)
    # listing the kinds imports nothing
    assert {"missing_module", "not_a_component", "wrong_kind"} <= set(component_kinds())
    assert MODULE not in sys.modules
    for kind, expected in [
        ("missing_module", "cannot be loaded: ModuleNotFoundError: No module named 'no_such_module_anywhere'"),
        ("not_a_component", "must name a dataclass subclassing soarbench.atmosphere.AirComponent"),
        ("wrong_kind", "the class's kind is 'lorentz_thermal'; it must be the entry point's name 'wrong_kind'"),
    ]:
        with pytest.raises(SuiteError) as caught:
            parse_suite(_suite_with(kind), source="plugins.toml")
        message = str(caught.value)
        assert "\n" not in message
        assert message.startswith(f"plugins.toml: scenario 'one' air[0].kind: air component plug-in '{kind}'")
        assert expected in message
    assert component_class("bell_thermal") is BellThermal
    (scenario,) = parse_suite(_suite_with("bell_thermal")).scenarios
    assert type(scenario.air.components[0]) is BellThermal
    with pytest.raises(SuiteError, match="air\\[0\\].kind must be one of .*missing_module.*, got 'nothing'"):
        parse_suite(_suite_with("nothing"))


def test_a_plugin_scenario_round_trips_through_to_dict(plugin_site):
    code = _example()["code"]
    _install(plugin_site, "my_thermals", {"lorentz_thermal": f"{MODULE}:LorentzThermal"}, code)
    (scenario,) = parse_suite(_suite_with("lorentz_thermal")).scenarios
    again = Scenario.from_dict(scenario.to_dict())
    assert again == scenario and again.digest() == scenario.digest()
    mirrored = dataclasses.replace(scenario.air.components[0], y=5.0).mirrored()
    assert mirrored.y == -5.0

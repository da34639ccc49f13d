"""Every shipped TD3 seed flies by name (``td3@N``, ``td3@all``), so findings can be stated over the population."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from soarbench.baselines.td3.controllers import DEFAULT_ACTOR
from soarbench.baselines.td3.policy import ActorPolicy
from soarbench.harness.store import ResultStore

SUITE = """
[suite]
name = "population"

[[scenario]]
name = "short-start"
horizon = 5

[[scenario.air]]
kind = "bell_thermal"
w_max = 8.0
radius = 50.0
"""


def soarbench(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "soarbench.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=600)


@pytest.mark.slow
def test_td3_at_all_flies_each_shipped_seed_under_its_own_name_and_weights(tmp_path):
    (tmp_path / "suite.toml").write_text(SUITE)
    run = soarbench("run", "--suite", "suite.toml", "--controller", "td3@all,td3-symmetry@3", "--results", "r",
                    "--fidelity", "pointmass", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    with ResultStore(tmp_path / "r") as store:
        versions = {r.controller: r.controller_version for r in store.records()}
    seeds = {f"td3@{s}": ActorPolicy.load(DEFAULT_ACTOR.with_name(f"seed_{s}.json")).sha256[:12] for s in range(5)}
    assert {name: versions[name] for name in seeds} == seeds
    assert "td3-symmetry@3" in versions and len(set(seeds.values())) == 5


@pytest.mark.slow
def test_a_seed_that_was_not_trained_is_one_line(tmp_path):
    run = soarbench("run", "--suite", "paper-t2", "--controller", "optimised-td3@7", "--results", "r", cwd=tmp_path)
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert run.returncode == 2 and len(lines) == 1, run.stderr
    assert "has training seeds 0, 1, 2, 3, 4" in lines[0] and not (tmp_path / "r").exists()


def test_every_seed_has_its_own_correction_module_fitted_around_its_actor():
    from soarbench.baselines.td3.optimised import OptimisedTD3

    versions = {OptimisedTD3.for_seed(seed).version for seed in range(5)}
    assert len(versions) == 5
    for seed in range(5):
        controller = OptimisedTD3.for_seed(seed)
        fitted = controller.correction.strong.network.manifest["training"]["frozen_actor_sha256"]
        assert fitted == controller.actor.sha256


@pytest.mark.slow
def test_list_controllers_names_every_seed(tmp_path):
    listing = json.loads(soarbench("list", "controllers", "--json", cwd=tmp_path).stdout)
    assert {f"td3@{s}" for s in range(5)} <= set(listing) and "td3-symmetry@1" in listing
    assert {f"optimised-td3@{s}" for s in range(5)} <= set(listing)


def test_all_combines_with_the_seeds_of_a_population():
    # what --controller all,td3@all flies: every everyday controller where "all" stands, then each seed (in
    # process: flying them is the test above, and building 19 controllers twice each took 40-100 s here)
    from soarbench.api import _controller_specs
    from soarbench.controllers import everyday_controllers

    notes: list[str] = []
    specs = _controller_specs("all,td3@all", notes.append)
    assert specs == everyday_controllers() + [f"td3@{s}" for s in range(5)]
    assert _controller_specs("td3@all,all", notes.append) == [f"td3@{s}" for s in range(5)] + everyday_controllers()
    assert notes == []  # every extra is installed here: nothing left out

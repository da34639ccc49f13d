"""Every registered controller flies a paper-t2 episode through the harness (the expensive MPC has its
own, shorter test in tests/optimal)."""

from __future__ import annotations

import math

import pytest

from soarbench.controllers import available_controllers, everyday_controllers
from soarbench.harness.records import Status
from soarbench.harness.runner import EpisodeTask, run_episode
from soarbench.suites import load_suite

EXPECTED = {"wings-level", "fixed-attitude", "fixed-attitude-tuned", "fixed-attitude-trained", "pilot-centring",
            "ardusoar", "td3", "optimised-td3", "td3-symmetry", "td3-correction", "sac", "ppo", "td3-general",
            "sac-general"}


def test_the_baselines_are_registered():
    assert EXPECTED <= set(everyday_controllers())
    assert set(everyday_controllers()) | {"optimal-mpc"} == set(available_controllers())


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_each_controller_flies_a_paper_t2_episode(name):
    scenario = load_suite("paper-t2").scenarios[3]  # start (-50, -50), the training start
    record = run_episode(EpisodeTask("paper-t2", scenario, name, 0, "sixdof"))
    assert record.status in (Status.OK, Status.TERMINATED), record.message
    assert record.controller == name and record.controller_version
    assert math.isfinite(record.metrics["energy_gain_J_per_kg"])
    assert len(record.trajectory["t"]) == round(record.metrics["duration_s"]) + 1  # one row per 1 s step

"""The fixed-attitude tuner: it finds the best constant pair, and the harness scores it as tuned."""

from __future__ import annotations

import math

import numpy as np

from baselines.fixed_attitude import (
    FixedAttitude,
    FixedAttitudeTrained,
    FixedAttitudeTuned,
    fly_fixed_attitudes,
    training_attitude,
    tune_fixed_attitude,
)
from soarbench.controllers import is_privileged
from soarbench.env import training_scenario
from soarbench.harness.runner import EpisodeTask, run_episode
from soarbench.model.plant import PITCH_MAX, PITCH_MIN, ROLL_LIMIT
from soarbench.scenarios import load_suite


def t2_scenario():
    return load_suite("paper-t2").scenarios[0]


def test_batched_flight_equals_the_harness_episode():
    scenario = t2_scenario()
    gains = fly_fixed_attitudes(scenario, np.array([[0.0, math.radians(30.0)], [-0.1, -0.3]]))
    for (pitch, roll), gain in zip([(0.0, math.radians(30.0)), (-0.1, -0.3)], gains, strict=True):
        record = run_episode(EpisodeTask("paper-t2", scenario, "fixed-attitude", 0, "sixdof"),
                             controller=FixedAttitude(pitch, roll))
        assert abs(record.metrics["energy_gain_J_per_kg"] - gain) < 1e-6


def test_tuned_pair_beats_every_grid_corner_and_stays_in_the_box():
    scenario = t2_scenario()
    tuned = tune_fixed_attitude(scenario)
    assert PITCH_MIN - 1e-12 <= tuned.pitch <= PITCH_MAX + 1e-12
    assert abs(tuned.roll) <= ROLL_LIMIT + 1e-12
    corners = np.array([(p, r) for p in (PITCH_MIN, PITCH_MAX) for r in (-ROLL_LIMIT, 0.0, ROLL_LIMIT)]
                       + [(0.0, math.radians(30.0))])
    assert tuned.energy_gain >= fly_fixed_attitudes(scenario, corners).max()
    # the reported gain is the flight's own
    again = fly_fixed_attitudes(scenario, np.array([[tuned.pitch, tuned.roll]]))[0]
    assert again == tuned.energy_gain


def test_tuned_controller_is_privileged_and_flies_its_pair():
    scenario = t2_scenario()
    controller = FixedAttitudeTuned()
    assert is_privileged(controller)
    record = run_episode(EpisodeTask("paper-t2", scenario, "fixed-attitude-tuned", 0, "sixdof"), controller=controller)
    tuned = tune_fixed_attitude(scenario)
    assert abs(record.metrics["energy_gain_J_per_kg"] - tuned.energy_gain) < 1e-6


def test_trained_pair_is_the_training_scenario_optimum():
    controller = FixedAttitudeTrained()
    assert not is_privileged(controller)
    assert (controller.pitch, controller.roll) == (training_attitude().pitch, training_attitude().roll)
    assert training_attitude() == tune_fixed_attitude(training_scenario())

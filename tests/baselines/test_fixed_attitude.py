"""The fixed-attitude tuner: it finds the best constant pair, and the harness scores it as tuned.

A mirror pair (the scenario and its image under y -> -y) is tuned once; the plant is mirror-symmetric to
the bit, so the image's pair is the separately tuned one exactly.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from soarbench.baselines import fixed_attitude
from soarbench.baselines.fixed_attitude import (
    FixedAttitude,
    FixedAttitudeTrained,
    FixedAttitudeTuned,
    TunedAttitude,
    attitude_grid,
    fly_fixed_attitudes,
    mirror_form,
    training_attitude,
    tune_fixed_attitude,
    tuned_attitude,
)
from soarbench.controllers import is_privileged
from soarbench.env import ThermalSoaringVectorEnv, action_to_command, command_to_action, training_scenario
from soarbench.harness.runner import EpisodeTask, run_episode
from soarbench.model.plant import PITCH_MAX, PITCH_MIN, ROLL_LIMIT
from soarbench.suites import load_suite


def t2_scenario():
    return load_suite("paper-t2").scenarios[0]


def paper(name):
    return next(s for s in load_suite("paper").scenarios if s.name == name)


@pytest.fixture(autouse=True)
def fresh_tunings():
    """Each test tunes afresh: nothing kept from another test's tunings."""
    fixed_attitude._TUNED.clear()
    yield
    fixed_attitude._TUNED.clear()


def vector_env_returns(scenario, commands, seed=0):
    """The vector environment's first-episode return of each constant command (rad), and the commands it flew."""
    n = len(commands)
    env = ThermalSoaringVectorEnv(num_envs=n, scenario=scenario)
    env.reset(seed=[seed] * n)
    actions = np.asarray(command_to_action(np.asarray(commands).T), dtype=float).T
    gains, finished = np.zeros(n), np.zeros(n, dtype=bool)
    while not finished.all():
        _, rewards, terminated, truncated, _ = env.step(actions)
        gains += np.where(finished, 0.0, rewards)
        finished |= terminated | truncated
    return gains, np.asarray(action_to_command(actions.T)).T


@pytest.mark.parametrize("name", ["t2-start-ne", "t6-dryden-moderate"])
def test_batch_returns_are_the_vector_envs_to_the_bit(name):
    # the corners of the box and the middle: dives past 30 m/s, stalls and long flights end at different
    # steps, so gliders leave the batch while the others fly on
    scenario = paper(name).with_seed(3)
    commands = np.array([(p, r) for p in (PITCH_MIN, 0.0, 0.05, PITCH_MAX) for r in (-ROLL_LIMIT, 0.0, 0.3)])
    expected, flown = vector_env_returns(scenario, commands, seed=3)
    assert np.array_equal(fly_fixed_attitudes(scenario, flown, seed=3), expected)


def test_grid_is_symmetric_in_roll_to_the_bit():
    grid = attitude_grid().reshape(11, 13, 2)
    assert np.array_equal(grid[:, :, 1], -grid[:, ::-1, 1])
    assert np.all(grid[:, 6, 1] == 0.0) and not np.any(np.signbit(grid[:, 6, 1]))
    assert np.all(grid[:, 0, 1] == -ROLL_LIMIT) and np.all(grid[:, -1, 1] == ROLL_LIMIT)
    assert grid[0, 0, 0] == PITCH_MIN and grid[-1, 0, 0] == PITCH_MAX


def test_mirror_form_pairs_only_mirror_images():
    ne, nw, se, sw = (paper(f"t2-start-{c}") for c in ("ne", "nw", "se", "sw"))
    forms = {s.name: mirror_form(s) for s in (ne, nw, se, sw)}
    # ne and nw are one pair, se and sw another: one member of each is the other's image
    assert forms["t2-start-ne"][0].digest() == forms["t2-start-nw"][0].digest()
    assert forms["t2-start-ne"][1] != forms["t2-start-nw"][1]
    assert forms["t2-start-se"][0].digest() == forms["t2-start-sw"][0].digest()
    assert forms["t2-start-se"][1] != forms["t2-start-sw"][1]
    # ne and se (reflected north-south, the heading not) are not a pair
    assert forms["t2-start-ne"][0].digest() != forms["t2-start-se"][0].digest()
    # the same flight under other names is the same scenario; an unseeded scenario's seed changes nothing
    assert mirror_form(paper("t3-x0-m50"))[0].digest() == mirror_form(paper("t4-wmax-8"), seed=7)[0].digest() \
        == forms["t2-start-sw"][0].digest()
    # another thermal strength, another start: not the pair
    assert mirror_form(paper("t4-wmax-7"))[0].digest() != forms["t2-start-sw"][0].digest()
    assert mirror_form(paper("t3-x0-m40"))[0].digest() != forms["t2-start-sw"][0].digest()
    # turbulence: each seed is its own field, and its mirror image is no other seed's
    t6 = paper("t6-dryden-moderate")
    digests = {mirror_form(t6, seed)[0].digest() for seed in range(5)}
    assert len(digests) == 5
    canonical, mirrored = mirror_form(t6, 2)
    image, image_mirrored = mirror_form(t6.with_seed(2).mirrored(), 2)
    assert image.digest() == canonical.digest() and image_mirrored != mirrored
    # a start on the x axis heading north in a centred thermal is its own image
    symmetric = dataclasses.replace(sw, start=dataclasses.replace(sw.start, y=0.0))
    assert mirror_form(symmetric) == (symmetric, False)


@pytest.mark.slow
def test_a_mirror_pair_is_tuned_once_and_both_equal_their_own_tunings(monkeypatch):
    ne, nw = paper("t2-start-ne"), paper("t2-start-nw")
    own = {s.name: tune_fixed_attitude(s) for s in (ne, nw)}
    assert own["t2-start-ne"] == own["t2-start-nw"].mirrored()  # the tuner itself is symmetric here
    tunings = []
    real = fixed_attitude.tune_fixed_attitude
    monkeypatch.setattr(fixed_attitude, "tune_fixed_attitude", lambda *a: tunings.append(a) or real(*a))
    assert tuned_attitude(nw) == own["t2-start-nw"]
    assert tuned_attitude(ne) == own["t2-start-ne"]
    assert len(tunings) == 1
    # the same flight under another name, and a non-mirror scenario
    assert tuned_attitude(dataclasses.replace(ne, name="renamed", tags=())) == own["t2-start-ne"]
    assert len(tunings) == 1
    tuned_attitude(paper("t2-start-se"))
    assert len(tunings) == 2


@pytest.mark.slow
def test_an_image_whose_check_flight_differs_is_tuned_by_itself(monkeypatch):
    ne, nw = paper("t2-start-ne"), paper("t2-start-nw")
    # a wrong mirror (the roll kept): its check flight in the image does not gain the tuned energy
    monkeypatch.setattr(TunedAttitude, "mirrored", lambda self: self)
    tunings = []
    real = fixed_attitude.tune_fixed_attitude
    monkeypatch.setattr(fixed_attitude, "tune_fixed_attitude", lambda *a: tunings.append(a) or real(*a))
    assert tuned_attitude(ne) == real(ne)
    assert tuned_attitude(nw) == real(nw)
    assert len(tunings) == 2  # each member tuned by itself (the unpatched calls above are not counted)


def test_batched_flight_equals_the_harness_episode():
    scenario = t2_scenario()
    gains = fly_fixed_attitudes(scenario, np.array([[0.0, math.radians(30.0)], [-0.1, -0.3]]))
    for (pitch, roll), gain in zip([(0.0, math.radians(30.0)), (-0.1, -0.3)], gains, strict=True):
        record = run_episode(EpisodeTask("paper-t2", scenario, "fixed-attitude", 0, "sixdof"),
                             controller=FixedAttitude(pitch, roll))
        # the harness's metric is E_end - E_0, the return a sum of steps: equal but for rounding
        assert abs(record.metrics["energy_gain_J_per_kg"] - gain) < 1e-9 * max(1.0, abs(gain))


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


@pytest.mark.slow
def test_tuned_controller_is_privileged_and_flies_its_pair():
    scenario = t2_scenario()
    controller = FixedAttitudeTuned()
    assert is_privileged(controller)
    record = run_episode(EpisodeTask("paper-t2", scenario, "fixed-attitude-tuned", 0, "sixdof"), controller=controller)
    tuned = tune_fixed_attitude(scenario)
    assert abs(record.metrics["energy_gain_J_per_kg"] - tuned.energy_gain) < 1e-6


@pytest.mark.slow
def test_trained_pair_is_the_training_scenario_optimum():
    controller = FixedAttitudeTrained()
    assert not is_privileged(controller)
    assert (controller.pitch, controller.roll) == (training_attitude().pitch, training_attitude().roll)
    assert training_attitude() == tune_fixed_attitude(training_scenario())

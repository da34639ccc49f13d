"""A stall is recoverable: held nose-up the 6-DOF mushes, it does not dive; released, it flies."""

import math

import numpy as np
import pytest

from soarbench.atmosphere import Air
from soarbench.model.airframe import DEFAULT_AIRFRAME as AIRFRAME
from soarbench.model.plant import PITCH_MAX, initial_state, make_plant

STILL = np.zeros(0)


def _wing_alpha(plant, state) -> float:
    return plant.read(state, STILL)["alpha"] + AIRFRAME.wing_incidence


@pytest.fixture(scope="module")
def held_nose_up():
    """60 s at the top of the pitch range in still air, from the paper's start (8 m/s)."""
    plant = make_plant("sixdof", Air())
    state = initial_state(plant, Air(), 0.0, 0.0, 500.0, 8.0)
    states = [state]
    for _ in range(int(round(60 / plant.dt))):
        states.append(np.asarray(plant.substep(states[-1], [PITCH_MAX, 0.0], STILL)).ravel())
    return plant, np.array(states)


def test_held_at_full_nose_up_command_it_does_not_dive(held_nose_up):
    plant, states = held_nose_up
    sink = (states[0, plant.index("h")] - states[-1, plant.index("h")]) / 60.0
    airspeed = [plant.read(s, STILL)["airspeed"] for s in states[::5]]
    # a mush in the stall at full up elevator (wing alpha up to 25 deg), measured 2.75 m/s; a dive
    # (model v1's: 14 m/s, sinking 12.8 m/s) gains airspeed, a mush stays near the stall speed
    assert sink < 3.0
    assert 5.0 < min(airspeed) and max(airspeed) < 10.0  # measured 5.72 ... 8.05 m/s


def test_held_at_full_nose_up_command_the_wing_does_stall(held_nose_up):
    plant, states = held_nose_up
    wing_alpha = np.array([_wing_alpha(plant, s) for s in states[::5]])
    assert wing_alpha.max() > AIRFRAME.alpha_cl_max  # a real stall, not a wall at minimum sink
    assert wing_alpha.max() < math.radians(30.0)


def test_returning_the_pitch_command_to_zero_restores_attached_flow_within_2_seconds():
    plant = make_plant("sixdof", Air())
    state = initial_state(plant, Air(), 0.0, 0.0, 500.0, 8.0)
    steps = 0
    while _wing_alpha(plant, state) < AIRFRAME.alpha_cl_max:  # fly into the stall ...
        state = np.asarray(plant.substep(state, [PITCH_MAX, 0.0], STILL)).ravel()
        steps += 1
        assert steps * plant.dt < 20.0
    for _ in range(int(round(1.0 / plant.dt))):  # ... and hold it for a second more
        state = np.asarray(plant.substep(state, [PITCH_MAX, 0.0], STILL)).ravel()
    assert _wing_alpha(plant, state) > AIRFRAME.alpha_cl_max
    recovery = None
    for k in range(int(round(5.0 / plant.dt))):
        state = np.asarray(plant.substep(state, [0.0, 0.0], STILL)).ravel()
        if _wing_alpha(plant, state) < AIRFRAME.alpha_linear_end:
            recovery = (k + 1) * plant.dt
            break
    assert recovery is not None and recovery < 2.0  # measured 1.12 s
    assert plant.read(state, STILL)["airspeed"] > 7.0


def test_the_point_mass_mushes_at_the_elevator_limit_instead_of_looping():
    # model v1's point mass held any pitch: past the stall its flight path ran through -180 deg
    from soarbench.model.airframe import elevator_alpha_range

    plant = make_plant("pointmass", Air())
    state = initial_state(plant, Air(), 0.0, 0.0, 500.0, 8.0)
    _, alpha_high = elevator_alpha_range(AIRFRAME)
    assert AIRFRAME.alpha_cl_max < alpha_high + AIRFRAME.wing_incidence < AIRFRAME.alpha_cl_min
    for _ in range(60):
        state = np.asarray(plant.step(state, [PITCH_MAX, 0.0], STILL)).ravel()
        reading = plant.read(state, STILL)
        assert abs(state[plant.index("flight_path")]) < math.radians(45.0)
        assert reading["alpha"] < alpha_high + 1e-9
        assert 5.0 < reading["airspeed"] < 30.0
    assert reading["alpha"] == pytest.approx(alpha_high, abs=math.radians(0.5))  # settled at full up elevator

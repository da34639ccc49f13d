"""PID attitude autopilot: step responses settle within 1.5 s with < 20 % overshoot."""

import math

import numpy as np
import pytest

from soarbench.atmosphere import Air
from soarbench.model.plant import make_plant
from soarbench.model.polar import _steady_6dof


def _response(state: np.ndarray, command: list[float], seconds: float) -> np.ndarray:
    plant = make_plant("sixdof", Air())
    trajectory = [state]
    for _ in range(int(round(seconds / plant.dt))):
        trajectory.append(np.asarray(plant.substep(trajectory[-1], command, np.zeros(0))).ravel())
    return np.array(trajectory)


def _overshoot_and_settling(signal: np.ndarray, start: float, target: float, dt: float) -> tuple[float, float]:
    error = (signal - target) / (target - start)
    outside = np.flatnonzero(np.abs(error) > 0.05)
    settling = (outside[-1] + 1) * dt if outside.size else 0.0
    return max(0.0, float(error.max())), settling


def _trim(pitch: float) -> np.ndarray:
    state, ok = _steady_6dof(make_plant("sixdof", Air()), pitch, np.array([9.0, 0.3, 0.0]))
    assert ok
    return state


@pytest.mark.parametrize("start_deg, target_deg", [(-6.0, -1.0), (-1.0, -6.0)])
def test_pitch_step(start_deg, target_deg):
    plant = make_plant("sixdof", Air())
    start, target = math.radians(start_deg), math.radians(target_deg)
    trajectory = _response(_trim(start), [target, 0.0], 3.0)
    overshoot, settling = _overshoot_and_settling(trajectory[:, plant.index("pitch")], start, target, plant.dt)
    assert overshoot < 0.20
    assert settling <= 1.5


@pytest.mark.parametrize("start_deg, target_deg", [(0.0, 30.0), (0.0, -45.0)])
def test_roll_step(start_deg, target_deg):
    plant = make_plant("sixdof", Air())
    pitch = math.radians(-1.0)
    trajectory = _response(_trim(pitch), [pitch, math.radians(target_deg)], 3.0)
    overshoot, settling = _overshoot_and_settling(
        trajectory[:, plant.index("roll")], math.radians(start_deg), math.radians(target_deg), plant.dt)
    assert overshoot < 0.20
    assert settling <= 1.5
    # turn coordination: sideslip stays small through the roll-in
    sideslip = np.arcsin(trajectory[:, plant.index("v_body")] / np.linalg.norm(trajectory[:, 3:6], axis=1))
    assert np.abs(sideslip).max() < math.radians(8.0)


def test_roll_reversal_settles():
    plant = make_plant("sixdof", Air())
    pitch = math.radians(-1.0)
    banked = _response(_trim(pitch), [pitch, math.radians(30.0)], 3.0)[-1]
    trajectory = _response(banked, [pitch, math.radians(-30.0)], 3.0)
    overshoot, settling = _overshoot_and_settling(
        trajectory[:, plant.index("roll")], math.radians(30.0), math.radians(-30.0), plant.dt)
    assert overshoot < 0.20
    assert settling <= 1.5

"""The commanded attitude's box and the paper's action mapping, without the simulator.

A controller host imports this (the TD3 and SB3 policies map their actions here) and so never loads
CasADi, the plant or gymnasium for it. :mod:`soarbench.model.plant`, :mod:`soarbench.flight` and
:mod:`soarbench.env` re-export these names.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

# The command box, the controller contract of every plant (soarbench.model.plant)
# [C: the paper's ranges were lost].
# Pitch: symmetric about level, +-10 deg. The EasyGlider's steady wings-level glides end at
# theta = +1.6 deg (minimum sink at +1.5 deg; `soarbench airframe`); above it the wing stalls and the
# 6-DOF mushes in a stall-recovery cycle (held at +10 deg in still air: mean sink 2.75 m/s, airspeed
# 5.7-8.1 m/s; tests/model/test_stall.py), so the top of the range is a real, recoverable stall
# rather than a wall at minimum sink (SPEC 1; model v1's [-10, 0] deg made the optimum ride 0 deg).
# -10 deg reaches ~16 m/s. Bank up to 45 deg (SPEC: 45..60 deg).
PITCH_MIN = math.radians(-10.0)
PITCH_MAX = math.radians(10.0)
ROLL_LIMIT = math.radians(45.0)

TORQUE_SCALE = 100.0  # k in tau = k (w_L - w_R) [P]


def action_to_command(action: np.ndarray) -> np.ndarray:
    """Map actions in [-1, 1]^2 (rows: pitch, roll) linearly onto (theta_cmd, phi_cmd) in rad."""
    action = np.asarray(action, dtype=float)
    pitch = PITCH_MIN + (action[0] + 1.0) * 0.5 * (PITCH_MAX - PITCH_MIN)
    roll = action[1] * ROLL_LIMIT
    return np.stack([pitch, roll])


def command_to_action(command: np.ndarray) -> np.ndarray:
    """Inverse of :func:`action_to_command`."""
    command = np.asarray(command, dtype=float)
    pitch = 2.0 * (command[0] - PITCH_MIN) / (PITCH_MAX - PITCH_MIN) - 1.0
    return np.stack([pitch, command[1] / ROLL_LIMIT])


def checked_action(action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """The action as float64 clipped to [-1, 1]; a wrong shape or a NaN/inf raises ``ValueError``."""
    array = np.asarray(action, dtype=float)
    if array.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"action must be finite, got {array.tolist()}")
    return np.clip(array, -1.0, 1.0)

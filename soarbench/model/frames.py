"""Frames and kinematics shared by both plants.

World frame: x north, y east, h up (m). Body frame: x forward, y right wing, z down. Euler angles
(roll phi, pitch theta, yaw psi) in the aerospace 3-2-1 order; psi = 0 points along +x [I].
Internally rotations use NED (north, east, down); the public state stores h = -down.
"""

from __future__ import annotations

from typing import Any

import casadi as ca


def body_to_ned(roll: Any, pitch: Any, yaw: Any) -> Any:
    """Rotation matrix R with v_ned = R v_body (3-2-1 Euler angles, rad)."""
    cr, sr = ca.cos(roll), ca.sin(roll)
    cp, sp = ca.cos(pitch), ca.sin(pitch)
    cy, sy = ca.cos(yaw), ca.sin(yaw)
    return ca.vertcat(
        ca.horzcat(cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy),
        ca.horzcat(cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy),
        ca.horzcat(-sp, sr * cp, cr * cp),
    )


def neu_to_ned(vector: Any) -> Any:
    """(north, east, up) -> (north, east, down)."""
    return ca.vertcat(vector[0], vector[1], -vector[2])


def wing_tip_offset(rotation: Any, span: float) -> Any:
    """The right wing tip's offset from the centre (north, east, up; m): body y = +b/2; ``rotation`` maps
    body to NED."""
    half_span_ned = rotation @ ca.vertcat(0, span / 2, 0)
    return ca.vertcat(half_span_ned[0], half_span_ned[1], -half_span_ned[2])


def wing_tip_positions(position_neu: Any, rotation: Any, span: float) -> tuple[Any, Any]:
    """World positions (x, y, h) of the left and right wing tips.

    The tips lie at body y = -b/2 (left) and +b/2 (right); ``rotation`` maps body to NED.
    """
    offset_neu = wing_tip_offset(rotation, span)
    return position_neu - offset_neu, position_neu + offset_neu


def specific_energy(altitude: Any, airspeed: Any, gravity: float) -> Any:
    """Total energy per unit mass, g h + V^2/2 (J/kg), V the airspeed: the paper's reward basis [P]."""
    return gravity * altitude + 0.5 * airspeed**2

"""6-DOF rigid-body glider with a PID attitude autopilot [P: 6-DOF + PID tracking of theta, phi].

Equations of motion: Beard & McLain, *Small Unmanned Aircraft* (2012), eq. 3.14-3.17 (flat Earth,
body-axis velocities, 3-2-1 Euler angles), with the aerodynamic model of their ch. 4 driven by the
*air-relative* velocity: wind and turbulence enter through v_air = v_body - R^T W. The span-wise
difference of the wind (a thermal's gradient across the wings) enters as an equivalent roll rate,
p_air = p - (W_z,right - W_z,left)/b (body z, down), so a stronger updraft under one wing rolls the
glider away from it, as real gliders do [C].

The autopilot (our design; the paper's gains are lost [C]):
  * pitch:  elevator from a PID on theta_cmd - theta with pitch-rate damping,
  * roll:   aileron from a PID on phi_cmd - phi with roll-rate damping,
  * yaw:    rudder as a yaw damper / turn coordinator on r - g sin(phi) cos(theta)/V and on beta.
Surfaces saturate smoothly (delta_max tanh(delta/delta_max)); the integrators use back-calculation
anti-windup with tracking time ``antiwindup_time``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

from soarbench.atmosphere.base import Air
from soarbench.model.airframe import (
    AIR_DENSITY,
    GRAVITY,
    Airframe,
    drag_coefficient_at_lift,
    lift_coefficient,
    pitching_moment_coefficient,
)
from soarbench.model.frames import body_to_ned, neu_to_ned, specific_energy, wing_tip_offset

STATE_NAMES = (
    "x", "y", "h", "u_body", "v_body", "w_body", "roll", "pitch", "yaw", "p", "q", "r",
    "pitch_integral", "roll_integral", "t",
)
STATE_UNITS = (
    "m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad", "rad/s", "rad/s", "rad/s",
    "rad", "rad", "s",
)


@dataclass(frozen=True)
class AttitudeAutopilot:
    """PID gains of the attitude autopilot (surface rad per rad of error, per rad/s of rate) [C].

    Tuned on the EasyGlider by a grid search over step responses (tests/model/test_autopilot.py
    holds the requirements: settle within 1.5 s to 5 %, overshoot < 20 %).
    """

    pitch_kp: float = 3.0
    pitch_ki: float = 3.0
    pitch_kd: float = 0.1
    roll_kp: float = 2.5
    roll_ki: float = 3.0
    roll_kd: float = 0.2
    yaw_rate_k: float = 1.0
    sideslip_k: float = 0.5
    antiwindup_time: float = 0.2  # s


def _saturate(value: Any, limit: float) -> Any:
    """Smooth saturation: slope 1 at zero, tends to +-limit."""
    return limit * ca.tanh(value / limit)


def air_relative(airframe: Airframe, air: Air, state: Any, air_params: Any) -> dict[str, Any]:
    """Airspeed, angles and the winds that the aerodynamics and the sensors see."""
    position = state[0:3]
    velocity_body = state[3:6]
    roll, pitch, yaw = state[6], state[7], state[8]
    t = state[14]
    rotation = body_to_ned(roll, pitch, yaw)
    # the centre, both tips and the span difference in one call (turbulence shares its trigonometry)
    wind_centre, wind_left, wind_right, wind_difference = air.wind_span(
        air_params, position, wing_tip_offset(rotation, airframe.span), t, airframe.span / 2)
    v_air = velocity_body - rotation.T @ neu_to_ned(wind_centre)
    airspeed = ca.sqrt(ca.sumsqr(v_air))
    alpha = ca.atan2(v_air[2], v_air[0])
    beta = ca.asin(v_air[1] / airspeed)
    wind_z_difference = (rotation.T @ neu_to_ned(wind_difference))[2]
    return {
        "rotation": rotation, "v_air": v_air, "airspeed": airspeed, "alpha": alpha, "beta": beta,
        "wind_centre": wind_centre, "wind_left": wind_left, "wind_right": wind_right,
        "wind_z_difference": wind_z_difference,
    }


def surface_deflections(airframe: Airframe, autopilot: AttitudeAutopilot, state: Any, command: Any,
                        airspeed: Any, beta: Any) -> dict[str, Any]:
    """Autopilot law: elevator, aileron, rudder (saturated) and the integrators' rates."""
    roll, pitch = state[6], state[7]
    p, q, r = state[9], state[10], state[11]
    pitch_integral, roll_integral = state[12], state[13]
    pitch_cmd, roll_cmd = command[0], command[1]
    pitch_error = pitch_cmd - pitch
    roll_error = roll_cmd - roll
    # nose-up demand; Cm_de < 0 so the elevator is its negative
    nose_up = autopilot.pitch_kp * pitch_error + pitch_integral - autopilot.pitch_kd * q
    nose_up_sat = _saturate(nose_up, airframe.elevator_max)
    roll_right = autopilot.roll_kp * roll_error + roll_integral - autopilot.roll_kd * p
    roll_right_sat = _saturate(roll_right, airframe.aileron_max)
    coordinated_yaw_rate = GRAVITY * ca.sin(roll) * ca.cos(pitch) / airspeed
    # yaw right demand; Cn_dr < 0 so the rudder is its negative
    yaw_right = -autopilot.yaw_rate_k * (r - coordinated_yaw_rate) + autopilot.sideslip_k * beta
    yaw_right_sat = _saturate(yaw_right, airframe.rudder_max)
    return {
        "elevator": -nose_up_sat,
        "aileron": roll_right_sat,
        "rudder": -yaw_right_sat,
        "pitch_integral_rate": autopilot.pitch_ki * pitch_error
        + (nose_up_sat - nose_up) / autopilot.antiwindup_time,
        "roll_integral_rate": autopilot.roll_ki * roll_error
        + (roll_right_sat - roll_right) / autopilot.antiwindup_time,
    }


def dynamics(airframe: Airframe, autopilot: AttitudeAutopilot, air: Air,
             state: Any, command: Any, air_params: Any) -> tuple[Any, dict[str, Any]]:
    """State derivative of the closed-loop 6-DOF glider, and the intermediate quantities."""
    rel = air_relative(airframe, air, state, air_params)
    airspeed, alpha, beta = rel["airspeed"], rel["alpha"], rel["beta"]
    surfaces = surface_deflections(airframe, autopilot, state, command, airspeed, beta)
    de, da, dr = surfaces["elevator"], surfaces["aileron"], surfaces["rudder"]
    u, v, w = state[3], state[4], state[5]
    roll, pitch = state[6], state[7]
    p, q, r = state[9], state[10], state[11]
    p_air = p - rel["wind_z_difference"] / airframe.span

    a = airframe
    dynamic_pressure_area = 0.5 * AIR_DENSITY * airspeed**2 * a.wing_area
    half_span_rate = a.span / (2 * airspeed)
    half_chord_rate = a.chord / (2 * airspeed)
    cl = lift_coefficient(a, alpha) + a.CL_q * half_chord_rate * q + a.CL_de * de
    cd = drag_coefficient_at_lift(a, alpha, cl)  # no lift is free: pitch-rate and elevator lift pay drag too
    lift = dynamic_pressure_area * cl
    drag = dynamic_pressure_area * cd
    side = dynamic_pressure_area * (
        a.CY_beta * beta + a.CY_p * half_span_rate * p_air + a.CY_r * half_span_rate * r
        + a.CY_da * da + a.CY_dr * dr
    )
    ca_, sa = ca.cos(alpha), ca.sin(alpha)
    force_body = ca.vertcat(-drag * ca_ + lift * sa, side, -drag * sa - lift * ca_)
    rolling = dynamic_pressure_area * a.span * (
        a.Cl_beta * beta + a.Cl_p * half_span_rate * p_air + a.Cl_r * half_span_rate * r
        + a.Cl_da * da + a.Cl_dr * dr
    )
    pitching = dynamic_pressure_area * a.chord * (
        pitching_moment_coefficient(a, alpha) + a.Cm_q * half_chord_rate * q + a.Cm_de * de
    )
    yawing = dynamic_pressure_area * a.span * (
        a.Cn_beta * beta + a.Cn_p * half_span_rate * p_air + a.Cn_r * half_span_rate * r
        + a.Cn_da * da + a.Cn_dr * dr
    )

    rotation = rel["rotation"]
    gravity_body = rotation.T @ ca.vertcat(0, 0, GRAVITY)
    omega = ca.vertcat(p, q, r)
    velocity_body = ca.vertcat(u, v, w)
    velocity_dot = -ca.cross(omega, velocity_body) + force_body / a.mass + gravity_body
    inertia = ca.DM([[a.Jx, 0, -a.Jxz], [0, a.Jy, 0], [-a.Jxz, 0, a.Jz]])
    moments = ca.vertcat(rolling, pitching, yawing)
    omega_dot = ca.solve(inertia, moments - ca.cross(omega, inertia @ omega))
    velocity_ned = rotation @ velocity_body
    tan_pitch = ca.tan(pitch)
    euler_dot = ca.vertcat(
        p + (q * ca.sin(roll) + r * ca.cos(roll)) * tan_pitch,
        q * ca.cos(roll) - r * ca.sin(roll),
        (q * ca.sin(roll) + r * ca.cos(roll)) / ca.cos(pitch),
    )
    state_dot = ca.vertcat(
        velocity_ned[0], velocity_ned[1], -velocity_ned[2],
        velocity_dot, euler_dot, omega_dot,
        surfaces["pitch_integral_rate"], surfaces["roll_integral_rate"], 1,
    )
    extras = dict(rel)
    extras.update(surfaces)
    extras["force_body"] = force_body
    extras["v_air_neu"] = neu_to_ned(rotation @ rel["v_air"])  # the flip is its own inverse
    # aerodynamic power per unit mass (W/kg): F_aero . v_air / m = -D V / m (lift does no work on v_air)
    extras["aero_power"] = ca.dot(force_body, rel["v_air"]) / a.mass
    return state_dot, extras


def energy(state: Any, rel: dict[str, Any]) -> Any:
    """Specific energy g h + V_air^2/2 (J/kg)."""
    return specific_energy(state[2], rel["airspeed"], GRAVITY)

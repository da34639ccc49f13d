"""3-DOF point-mass glider behind the same (theta_cmd, phi_cmd) interface [C].

The same airframe and the same lift/drag functions as the 6-DOF plant (lift of the trimmed airframe,
:func:`~soarbench.model.airframe.trimmed_lift_coefficient`, and its drag at that lift,
:func:`~soarbench.model.airframe.trimmed_drag_coefficient`: the 6-DOF's
:func:`~soarbench.model.airframe.drag_coefficient_at_lift` at q = 0 and the trim elevator, so both
fidelities fly the same drag at a given angle of attack and lift); the rotational dynamics and
the autopilot are replaced by first-order responses of roll and pitch to their commands, with time
constants fitted to the 6-DOF closed loop (``PointMassResponse``).

Translational dynamics in the air-relative frame (airspeed V, flight-path angle gamma, heading chi;
north-east-up world), valid in a wind W(x, y, h, t) that varies in space and time:

    dV_air/dt = (L + D)/m + g - dW/dt,      dW/dt = dW/dt|_x + (dW/dx) (V_air + W)

projected on e_V, e_gamma, e_chi. Lift L acts in the plane banked by mu from the vertical; we take the
wind-axis bank mu equal to the roll angle phi (exact for beta = 0 and alpha = 0, a small error at a
few degrees of alpha) [C]. The angle of attack follows from the commanded pitch through the
kinematic identity for beta = 0 (e.g. Stevens & Lewis, *Aircraft Control and Simulation*, eq. 2.4-6):

    sin(theta) = cos(alpha) sin(gamma) + sin(alpha) cos(gamma) cos(mu).

The elevator bounds alpha: past the alpha that full up (or down) elevator trims, the 6-DOF's
autopilot saturates and the glider no longer follows its pitch command, it mushes. The point mass
therefore clamps the kinematic alpha, smoothly (C1, within 0.01 deg of a hard clamp 1 deg inside),
to :func:`~soarbench.model.airframe.elevator_alpha_range` [C]. Held at the top of the pitch range
in still air, the point mass settles in the full-up-elevator stall (sink 3.6 m/s, alpha 15.5 deg)
where the 6-DOF cycles through stall and recovery (mean sink 2.75 m/s): a fidelity difference that
only shows past the stall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca

from soarbench.atmosphere.base import Air
from soarbench.model.airframe import (
    AIR_DENSITY,
    GRAVITY,
    Airframe,
    elevator_alpha_range,
    trimmed_drag_coefficient,
    trimmed_lift_coefficient,
)
from soarbench.model.frames import body_to_ned, wing_tip_positions

STATE_NAMES = ("x", "y", "h", "airspeed", "flight_path", "heading", "roll", "pitch", "t")
STATE_UNITS = ("m", "m", "m", "m/s", "rad", "rad", "rad", "rad", "s")

# Where the point mass stops being a model of the glider [C]. Its heading rate divides by cos(gamma),
# singular in a vertical dive or climb. Model v1 held the commanded pitch whatever the air did, so in a
# stall gamma ran through -90 deg to -180 deg; v2 bounds alpha by the elevator (module docstring), and
# this limit remains as a guard. Episodes end past this |gamma| (rad).
MAX_FLIGHT_PATH = math.radians(80.0)

# Sharpness of the smooth alpha clamp, 1/rad: softplus(k z)/k deviates from max(z, 0) by
# log(2)/k = 0.2 deg at the limit and by < 0.01 deg 1 deg away from it.
ALPHA_CLAMP_SHARPNESS = 200.0


@dataclass(frozen=True)
class PointMassResponse:
    """First-order attitude response: d(angle)/dt = (command - angle) / tau (s) [C].

    Defaults: least-squares fits of a first-order lag to the 6-DOF closed loop's responses to a
    5 deg pitch step and a 30 deg roll step (``tests/model/test_pointmass.py`` re-fits and checks).
    """

    roll_time_constant: float = 0.25
    pitch_time_constant: float = 0.085


def angle_of_attack(pitch: Any, flight_path: Any, bank: Any) -> Any:
    """alpha from theta = pitch, gamma and mu for beta = 0 (module docstring)."""
    a = ca.sin(flight_path)
    b = ca.cos(flight_path) * ca.cos(bank)
    amplitude = ca.sqrt(a**2 + b**2)
    # clamp the asin argument: a pitch unreachable at this bank means the wing is at its extreme
    ratio = ca.fmin(ca.fmax(ca.sin(pitch) / amplitude, -0.999), 0.999)
    return ca.asin(ratio) - ca.atan2(a, b)


def _softplus(z: Any, sharpness: float) -> Any:
    """log(1 + exp(k z))/k in its overflow-free form (C-infinity)."""
    return ca.fmax(z, 0) + ca.log1p(ca.exp(-sharpness * ca.fabs(z))) / sharpness


def elevator_limited_alpha(alpha: Any, low: float, high: float,
                           sharpness: float = ALPHA_CLAMP_SHARPNESS) -> Any:
    """``alpha`` clamped smoothly into [low, high] (rad): the elevator's authority (module docstring)."""
    upper = high - _softplus(high - alpha, sharpness)
    return low + _softplus(upper - low, sharpness)


def air_relative_dynamics(airframe: Airframe, air: Air, air_params: Any, position: Any, airspeed: Any,
                          flight_path: Any, heading: Any, t: Any, alpha: Any, bank: Any,
                          wind: tuple[Any, Any, Any] | None = None) -> tuple[Any, dict[str, Any]]:
    """Translational point-mass dynamics for a given angle of attack and bank (module docstring).

    Args:
        position: (x north, y east, h up) in m; airspeed V in m/s; flight_path gamma, heading chi,
            angle of attack alpha and wind-axis bank mu in rad; t in s. ``position`` and ``t`` must be
            symbolic (CasADi SX/MX symbols) where the wind is differentiated.
        wind: (W at the centre (3), dW/dposition (3 x 3), dW/dt (3)) given instead of taken from
            ``air`` (an optimiser that calls one realisation's wind; ``air`` is then not used).

    Returns:
        (d/dt of [x, y, h, V, gamma, chi], extras): the rates in m/s, m/s^2 and rad/s; extras hold
        the wind at the centre, the air-relative velocity (north, east, up), lift and drag (N) and
        the aerodynamic power per unit mass (W/kg).
    """
    cg, sg = ca.cos(flight_path), ca.sin(flight_path)
    cx, sx = ca.cos(heading), ca.sin(heading)
    e_speed = ca.vertcat(cg * cx, cg * sx, sg)
    e_climb = ca.vertcat(-sg * cx, -sg * sx, cg)
    e_right = ca.vertcat(-sx, cx, 0)
    v_air = airspeed * e_speed

    if wind is None:
        wind_centre = air.wind(air_params, position, t)
        wind_jacobian, wind_time_rate = ca.jacobian(wind_centre, position), ca.jacobian(wind_centre, t)
    else:
        wind_centre, wind_jacobian, wind_time_rate = wind
    dynamic_pressure_area = 0.5 * AIR_DENSITY * airspeed**2 * airframe.wing_area
    lift = dynamic_pressure_area * trimmed_lift_coefficient(airframe, alpha)
    drag = dynamic_pressure_area * trimmed_drag_coefficient(airframe, alpha)
    aero_force = lift * (ca.cos(bank) * e_climb + ca.sin(bank) * e_right) - drag * e_speed

    inertial_velocity = v_air + wind_centre
    wind_rate = wind_time_rate + wind_jacobian @ inertial_velocity
    accel_air = aero_force / airframe.mass + ca.vertcat(0, 0, -GRAVITY) - wind_rate

    rates = ca.vertcat(
        inertial_velocity,
        ca.dot(accel_air, e_speed),
        ca.dot(accel_air, e_climb) / airspeed,
        ca.dot(accel_air, e_right) / (airspeed * cg),
    )
    extras = {
        "wind_centre": wind_centre, "v_air_neu": v_air, "lift": lift, "drag": drag,
        "aero_power": ca.dot(aero_force, v_air) / airframe.mass,
    }
    return rates, extras


def dynamics(airframe: Airframe, response: PointMassResponse, air: Air,
             state: Any, command: Any, air_params: Any) -> tuple[Any, dict[str, Any]]:
    """State derivative of the point mass, and the intermediate quantities."""
    position = state[0:3]
    airspeed, flight_path, heading = state[3], state[4], state[5]
    roll, pitch, t = state[6], state[7], state[8]

    # yaw = heading, beta = 0 for the wing-tip positions; pitch as flown
    rotation = body_to_ned(roll, pitch, heading)
    left_tip, right_tip = wing_tip_positions(position, rotation, airframe.span)
    wind_left = air.wind(air_params, left_tip, t)
    wind_right = air.wind(air_params, right_tip, t)

    low, high = elevator_alpha_range(airframe)
    alpha = elevator_limited_alpha(angle_of_attack(pitch, flight_path, roll), low, high)
    rates, translational = air_relative_dynamics(airframe, air, air_params, position, airspeed,
                                                 flight_path, heading, t, alpha, roll,
                                                 wind=air.wind_and_gradient(air_params, position, t))
    state_dot = ca.vertcat(
        rates,
        (command[1] - roll) / response.roll_time_constant,
        (command[0] - pitch) / response.pitch_time_constant,
        1,
    )
    extras = {
        "airspeed": airspeed, "alpha": alpha, "beta": ca.SX(0) if isinstance(state, ca.SX) else 0,
        "wind_centre": translational["wind_centre"], "wind_left": wind_left, "wind_right": wind_right,
        "v_air_neu": translational["v_air_neu"], "rotation": rotation,
        "aero_power": translational["aero_power"],
    }
    return state_dot, extras

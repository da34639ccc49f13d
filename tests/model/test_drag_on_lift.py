"""No lift is free: both plants charge drag on the total lift coefficient (angle of attack, pitch rate, elevator).

The 6-DOF's lift and drag coefficients are read back from its own ``derivative`` Function (the force that
accelerates the body, less gravity), at states built to hold a chosen angle of attack, pitch rate and
elevator. Within the wing's linear lift range (wing alpha -9 ... +9 deg) the drag at a total CL is LADAC's
attached polar CD0 + CD_parasite + k CL^2 at that CL, however the lift is made; past it the drag exceeds that
polar by the wing's separation drag at its own angle (``separation_drag``), and LADAC's wing points say by how much.
"""

import math

import casadi as ca
import numpy as np
import pytest

from soarbench.atmosphere import Air
from soarbench.model.airframe import (
    AIR_DENSITY,
    DEFAULT_AIRFRAME,
    GRAVITY,
    LADAC_WING_POINTS,
    attached_polar_drag,
    drag_coefficient,
    lift_coefficient,
    separation_drag,
    trim_elevator,
)
from soarbench.model.plant import make_plant
from soarbench.model.pointmass import air_relative_dynamics

A = DEFAULT_AIRFRAME
STILL = np.zeros(0)
_alpha = ca.SX.sym("alpha")
_wing = ca.Function("wing", [_alpha], [lift_coefficient(A, _alpha), drag_coefficient(A, _alpha),
                                       separation_drag(A, _alpha), trim_elevator(A, _alpha)])


def wing(alpha: float) -> tuple[float, float, float, float]:
    """(CL_w, CD at the wing's own lift, separation drag, trim elevator) at body ``alpha``."""
    return tuple(float(v) for v in _wing(alpha))


def body_alpha(wing_deg: float) -> float:
    return math.radians(wing_deg) - A.wing_incidence


@pytest.fixture(scope="module")
def sixdof():
    plant = make_plant("sixdof", Air())
    autopilot = plant.settings

    def coefficients(alpha: float, q: float, elevator: float, airspeed: float = 8.0) -> tuple[float, float]:
        """(CL, CD) of the 6-DOF at ``alpha`` (body, rad), pitch rate ``q`` (rad/s), ``elevator`` (rad).

        Level attitude, pitch command = pitch: the autopilot's elevator is -e_max tanh((I - k_d q)/e_max), so
        the pitch integrator I is set to give ``elevator``; roll, yaw, sideslip and their surfaces are zero.
        """
        nose_up = -A.elevator_max * math.atanh(elevator / A.elevator_max)
        state = np.zeros(plant.n_state)
        state[plant.index("h")] = 100.0
        state[plant.index("u_body")] = airspeed * math.cos(alpha)
        state[plant.index("w_body")] = airspeed * math.sin(alpha)
        state[plant.index("q")] = q
        state[plant.index("pitch_integral")] = nose_up + autopilot.pitch_kd * q
        dot = np.asarray(plant.derivative(state, [0.0, 0.0], STILL)).ravel()
        velocity = state[[plant.index(n) for n in ("u_body", "v_body", "w_body")]]
        velocity_dot = dot[[plant.index(n) for n in ("u_body", "v_body", "w_body")]]
        force = A.mass * (velocity_dot + np.cross([0.0, q, 0.0], velocity) - [0.0, 0.0, GRAVITY])
        pressure_area = 0.5 * AIR_DENSITY * airspeed**2 * A.wing_area
        lift = (force[0] * math.sin(alpha) - force[2] * math.cos(alpha)) / pressure_area
        drag = -(force[0] * math.cos(alpha) + force[2] * math.sin(alpha)) / pressure_area
        return lift, drag

    return coefficients


def pitch_rate_lift(q: float, airspeed: float = 8.0) -> float:
    return A.CL_q * A.chord / (2 * airspeed) * q


@pytest.mark.parametrize("wing_deg", [-8.0, -3.0, 0.0, 4.0, 7.0, 8.5])
@pytest.mark.parametrize("q, elevator", [(0.0, 0.0), (0.8, 0.0), (-0.6, 0.0), (0.0, 0.15), (0.0, -0.2),
                                         (0.5, -0.1)])
def test_sixdof_drag_at_total_lift_is_the_attached_polars_however_the_lift_is_made(sixdof, wing_deg, q, elevator):
    alpha = body_alpha(wing_deg)
    lift, drag = sixdof(alpha, q, elevator)
    # the state holds what it was built for: the lift of the wing, the pitch rate and the elevator
    assert lift == pytest.approx(wing(alpha)[0] + pitch_rate_lift(q) + A.CL_de * elevator, abs=1e-10)
    assert drag == pytest.approx(float(attached_polar_drag(A, lift)), abs=1e-10)


@pytest.mark.parametrize("wing_deg, cl, cd", [p for p in LADAC_WING_POINTS if -9.0 <= p[0] <= 9.0])
def test_sixdof_matches_ladacs_wing_points_with_the_lift_made_by_pitch_rate_and_elevator(sixdof, wing_deg, cl, cd):
    # one degree of wing alpha nearer zero lift, the missing lift from the pitch rate and the elevator: the
    # drag is the point's
    step = 1.0 if wing_deg >= 0 else -1.0
    alpha, q = body_alpha(wing_deg - step), 0.7 * step
    elevator = (cl - wing(alpha)[0] - pitch_rate_lift(q)) / A.CL_de
    lift, drag = sixdof(alpha, q, elevator)
    assert lift == pytest.approx(cl, abs=1e-9)
    # the points are LADAC's construction rounded to 3 decimals
    assert drag - A.CD_parasite == pytest.approx(cd, abs=6e-4)


@pytest.mark.parametrize("wing_deg", [9.5, 10.0, 11.0, 12.0, 14.0, 20.0])
def test_past_the_linear_range_the_drag_at_total_lift_adds_the_separation_drag_at_the_wings_angle(sixdof, wing_deg):
    alpha = body_alpha(wing_deg)
    separation = wing(alpha)[2]
    assert separation > 0.005
    for q, elevator in ((0.0, 0.0), (0.8, 0.1), (-0.6, -0.2)):
        lift, drag = sixdof(alpha, q, elevator)
        assert drag == pytest.approx(float(attached_polar_drag(A, lift)) + separation, abs=1e-10)


def test_the_separation_drag_is_zero_on_the_linear_range_and_what_ladacs_points_say_past_it():
    for wing_deg in np.linspace(-9.0, 9.0, 37):
        assert wing(body_alpha(wing_deg))[2] == pytest.approx(0.0, abs=1e-12)
    for wing_deg, cl, cd in LADAC_WING_POINTS:
        if wing_deg in (10.0, 12.0, 14.0):  # the stated figures: 0.021, 0.135, 0.232
            stated = cd + A.CD_parasite - float(attached_polar_drag(A, cl))
            assert wing(body_alpha(wing_deg))[2] == pytest.approx(stated, abs=1e-3)


@pytest.mark.parametrize("wing_deg", [2.0, 6.0, 9.0, 10.0, 13.0])
def test_lift_from_pitch_rate_and_elevator_costs_drag_at_fixed_alpha(sixdof, wing_deg):
    alpha = body_alpha(wing_deg)
    drags = [sixdof(alpha, q, 0.0)[1] for q in (0.0, 0.3, 0.6, 0.9, 1.2)]
    assert np.all(np.diff(drags) > 0)
    lift_wing = wing(alpha)[0]
    extra = pitch_rate_lift(1.2)
    assert drags[-1] - drags[0] == pytest.approx(A.induced_drag_factor * ((lift_wing + extra)**2 - lift_wing**2),
                                                 rel=1e-8)
    by_elevator = [sixdof(alpha, 0.0, de)[1] for de in (0.0, 0.1, 0.2)]
    assert np.all(np.diff(by_elevator) > 0)


@pytest.mark.parametrize("wing_deg", [-6.0, 0.0, 5.0, 9.0, 11.0, 15.0])
def test_both_fidelities_fly_the_same_drag_at_the_same_alpha_and_lift(sixdof, wing_deg):
    # the point mass: q = 0 and the trim elevator; the 6-DOF in the same condition
    alpha = body_alpha(wing_deg)
    airspeed = 8.0
    position, t = ca.SX.sym("position", 3), ca.SX.sym("t")
    _, extras = air_relative_dynamics(A, Air(), STILL, position, airspeed, 0.0, 0.0, t, alpha, 0.0)
    lift_drag = ca.Function("lift_drag", [position, t], [extras["lift"], extras["drag"]])
    pressure_area = 0.5 * AIR_DENSITY * airspeed**2 * A.wing_area
    lift, drag = (float(v) / pressure_area for v in lift_drag([0.0, 0.0, 100.0], 0.0))
    six_lift, six_drag = sixdof(alpha, 0.0, wing(alpha)[3], airspeed)
    assert lift == pytest.approx(six_lift, abs=1e-10)
    assert drag == pytest.approx(six_drag, abs=1e-10)
    if abs(wing_deg) <= 9.0:
        assert drag == pytest.approx(float(attached_polar_drag(A, lift)), abs=1e-10)

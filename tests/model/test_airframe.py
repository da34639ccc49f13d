"""The airframe against its sources: TU Braunschweig's LADAC EasyGlider simple-wing polar, openKITE's derivatives.

The source points (``LADAC_WING_POINTS``) are LADAC's EasyGlider main wing
(params_aero_simple_wing_EasyGliderMainWing.m) at the wing's own angle of attack: its stated knots
(CL_max = 1.0 at 14 deg, the dip 0.8 at 20 deg, the second peak 1.0 at 40 deg, CD 0.30 at the 14 deg
kink) and, between them, an independent evaluation of LADAC's spline construction.
"""

import math

import casadi as ca
import numpy as np
import pytest

from soarbench.model.airframe import (
    DEFAULT_AIRFRAME,
    LADAC_WING_POINTS,
    MODEL_VERSION,
    downwash_pitch_break,
    drag_coefficient,
    lift_coefficient,
    lift_curve_slope,
    moment_at_body_axis,
    pitching_moment_coefficient,
    trim_elevator,
    wing_linear_lift,
)

A = DEFAULT_AIRFRAME
_alpha = ca.SX.sym("alpha")
_curves = ca.Function("curves", [_alpha], [lift_coefficient(A, _alpha), drag_coefficient(A, _alpha),
                                           pitching_moment_coefficient(A, _alpha)])
_slopes = ca.Function("slopes", [_alpha], [ca.jacobian(ca.vertcat(*_curves(_alpha)), _alpha)])


def curves(alpha_body: float) -> tuple[float, float, float]:
    return tuple(float(v) for v in _curves(alpha_body))


def test_the_model_version_is_3():
    assert MODEL_VERSION == "3"


def test_derived_coefficients_follow_the_source_geometry():
    assert A.wing_area == pytest.approx(0.33578, rel=1e-4)
    assert A.aspect_ratio == pytest.approx(9.81, abs=0.01)
    assert A.CL_alpha == pytest.approx(lift_curve_slope(9.81, 0.85), rel=1e-3)
    assert A.CL_alpha == pytest.approx(5.068, abs=0.002)
    assert A.induced_drag_factor == pytest.approx(0.0382, abs=0.0002)
    assert A.CD_parasite == pytest.approx(0.0106, abs=0.0002)
    # the horizontal tail: 0.48 x 0.095 m, arm 0.65 m, AR 5.05, eta = 0.9 [C]
    tail_volume = 0.48 * 0.095 * 0.65 / (A.wing_area * A.chord)
    tail_slope = lift_curve_slope(0.48 / 0.095, 0.85)
    assert downwash_pitch_break(A, tail_volume, tail_slope, 0.9) == pytest.approx(A.pitch_break, rel=2e-3)


@pytest.mark.parametrize("wing_deg, cl, cd", LADAC_WING_POINTS)
def test_lift_and_drag_match_the_source_points_from_minus_20_to_40_deg(wing_deg, cl, cd):
    model_cl, model_cd, _ = curves(math.radians(wing_deg) - A.wing_incidence)
    assert model_cl == pytest.approx(cl, abs=0.01)
    assert model_cd - A.CD_parasite == pytest.approx(cd, abs=0.01)


def test_the_stall_keeps_lift_instead_of_collapsing():
    # v1 fell to CL 0.09 two degrees past its stall; LADAC's wing keeps 0.8-1.0 from 14 to 40 deg
    post_stall = [curves(math.radians(d) - A.wing_incidence)[0] for d in range(14, 41)]
    assert min(post_stall) >= 0.79 and max(post_stall) <= 1.01
    lift_to_drag = [c[0] / c[1] for c in (curves(math.radians(d) - A.wing_incidence) for d in range(14, 41))]
    assert min(lift_to_drag) > 1.0  # a stalled wing, not a falling plate


def test_curves_are_c1_for_the_optimiser():
    # value and slope continuous across every knot (LADAC's knots and +-90 deg where the curve folds)
    for wing_deg in (-90, -40, -20, -14, -9, 0, 9, 14, 20, 40, 90):
        at = math.radians(wing_deg) - A.wing_incidence
        below, above = np.asarray(_curves(at - 1e-7)).ravel(), np.asarray(_curves(at + 1e-7)).ravel()
        assert np.allclose(below, above, atol=1e-5)
        slope_below = np.asarray(_slopes(at - 1e-7)).ravel()
        slope_above = np.asarray(_slopes(at + 1e-7)).ravel()
        assert np.allclose(slope_below, slope_above, atol=1e-4 * (1 + np.abs(slope_below).max()))


def test_pitching_moment_is_linear_while_attached_and_breaks_nose_down_past_the_stall():
    # the source gives no Cm table: Cm is the openKITE line plus the wing-tail downwash break
    for alpha_deg in (-8, -3, 0, 3, 5):
        alpha = math.radians(alpha_deg)
        assert curves(alpha)[2] == pytest.approx(A.Cm0 + A.Cm_alpha * alpha, abs=1e-12)
    for alpha_deg in (12, 15, 20, 30, 37):
        alpha = math.radians(alpha_deg)
        lost = curves(alpha)[0] - float(wing_linear_lift(A, alpha))
        assert lost < 0
        assert curves(alpha)[2] == pytest.approx(A.Cm0 + A.Cm_alpha * alpha + A.pitch_break * lost, abs=1e-12)
        assert curves(alpha)[2] < A.Cm0 + A.Cm_alpha * alpha  # nose-down break
    # a negative stall breaks nose up (it recovers too)
    alpha = math.radians(-20) - A.wing_incidence
    assert curves(alpha)[2] > A.Cm0 + A.Cm_alpha * alpha


def test_the_pitching_moment_is_openkites_at_openkites_lift():
    # openKITE (data/eg4_xflr.yaml, kite.cpp) applies Cm0 = 0.002 and CL0 = 0.605 at the same angle, its aoa = 0:
    # here the moment line sits where this wing's attached lift is 0.605, not at the body axis (CL 0.365)
    source_cm0, source_cl0, source_cl_alpha = 0.002, 0.605, 5.33366
    at_source_lift = (source_cl0 - A.CL0) / A.CL_alpha - A.wing_incidence
    assert math.degrees(at_source_lift) == pytest.approx(2.71, abs=0.01)
    assert float(wing_linear_lift(A, at_source_lift)) == pytest.approx(source_cl0, abs=1e-12)
    assert curves(at_source_lift)[2] == pytest.approx(source_cm0, abs=1e-12)
    assert A.Cm0 == moment_at_body_axis(source_cm0, source_cl0, A.Cm_alpha, A.CL0, A.CL_alpha, A.wing_incidence)
    # the neutral elevator trims at the source's trim lift: CL0 + CLa * (-Cm0/Cma) = 0.616
    neutral = -A.Cm0 / A.Cm_alpha
    assert float(trim_elevator(A, neutral)) == pytest.approx(0.0, abs=1e-12)
    source_trim_lift = source_cl0 - source_cl_alpha * source_cm0 / A.Cm_alpha
    assert curves(neutral)[0] == pytest.approx(source_trim_lift, abs=1e-3)
    assert curves(0.0)[0] == pytest.approx(0.365, abs=1e-3)  # the body axis is elsewhere on the lift curve


def test_full_up_elevator_trims_just_past_the_stall_not_in_a_deep_one():
    # v1's linear Cm trimmed full up elevator at 19 deg, on a collapsed lift curve
    alphas = np.radians(np.linspace(0.0, 30.0, 3001))
    alpha = ca.SX.sym("alpha")  # one Function over the whole sweep: 3001 scalar calls took ~16 s
    elevators = np.asarray(ca.Function("trim", [alpha], [trim_elevator(A, alpha)]).map(alphas.size)(alphas)).ravel()
    trim_alpha = alphas[np.argmin(np.abs(elevators + A.elevator_max))]
    wing_alpha = trim_alpha + A.wing_incidence
    assert A.alpha_cl_max < wing_alpha < A.alpha_cl_min

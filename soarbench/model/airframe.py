"""The glider airframe: one coefficient set, shared by the 6-DOF plant and the 3-DOF point mass.

The coefficient form is the stability-derivative model of Beard & McLain, *Small Unmanned Aircraft:
Theory and Practice* (Princeton, 2012), ch. 4, with the lift and drag of the wing taken over the
whole angle-of-attack range from TU Braunschweig's LADAC "simple wing" polar of the EasyGlider
(below), so that a stall is a stall of this wing and not a collapse of a blending function:

* **Lift** ``CL = CL_w(alpha) + CL_q (c/2V) q + CL_de de`` (6-DOF; the point mass flies q = 0 and the
  trim elevator). The wing's ``CL_w(alpha)``: linear (slope CL_alpha) up to ``alpha_linear_end``, then
  cubic Hermite pieces through the source's knots, each with the source's value and slope: the peak
  CL_max at alpha_cl_max, the post-stall dip CL_min at alpha_cl_min, the second peak CL_max2 at
  alpha_cl_max2 and CL = 0 at 90 deg; the negative side through the source's knots at minus those
  angles. C1 (value and slope continuous) everywhere, as IPOPT needs. (The Hermite piece from the
  linear end to CL_max overshoots it slightly: the peak is 1.006 at 12.15 deg wing alpha.)
* **Drag on the total lift** (:func:`drag_coefficient_at_lift`): no lift is free, whatever makes it,

      CD = CD_w(alpha) + CD_parasite + k (CL^2 - CL_w(alpha)^2),     k = 1/(pi e AR),

  CL the total lift coefficient above. ``CD_w(alpha)`` (:func:`drag_coefficient`, the drag at the
  wing's own lift): the wing's parabolic polar CD0 + k CL_w^2 matched, value and slope, at
  +-alpha_linear_end and at 0 (a cubic Hermite reproduces a quadratic, so there it *is* the parabola),
  cubic Hermite pieces to the drag kink CD_kink at alpha_kink and on to CD_max at 90 deg (slope
  1.4 (CD_max - CD_kink)/(90 deg - alpha_kink) at the kink, as in the source); plus ``CD_parasite``,
  the zero-lift drag of the tail surfaces and the fuselage. Written as the two drags it contains,
  CD = CD0 + CD_parasite + k CL^2 + dCD_sep(alpha): the lift-induced drag charged on the total lift,
  and the separation drag of LADAC's spline past the linear lift range,
  dCD_sep = CD_w(alpha) - (CD0 + k CL_w(alpha)^2), charged at the wing's own angle; dCD_sep is zero
  for wing alpha in [-9, +9] deg and positive outside (0.021 at 10 deg, 0.135 at 12 deg, 0.232 at 14 deg).
  So wherever the wing flies its linear range the drag at a given total CL is LADAC's attached polar
  CD0 + CD_parasite + k CL^2 at that CL exactly, however the lift is split between angle of
  attack, pitch rate and elevator, and both plants agree on it [D]. Sources: the form is openKITE's
  (EPFL, src/kite_model/kite.cpp, KiteDynamics::getModel: DRAG = CD0 + CL^2/(pi e AR), its CL
  including the CLq and CLde terms), k is LADAC's own, from its wing's e = 0.85 and AR = 9.81 [S] (the k of the attached
  parabola above). Our choice [C] over the other design, the polar's own increment
  CD_pol(CL) - CD_pol(CL_w(alpha)) with CD_pol a monotone interpolant of LADAC's (CL, CD) wing points on
  the attached branch (-9...12 deg): past 9 deg that polar's dCD/dCL climbs from 0.07 to 39 at 12 deg,
  a drag rise that is the wing's flow separating at its angle, which lift from the tail (pitch rate,
  elevator) does not cause; so +0.047 of pitch-rate lift at 10 deg would cost 0.134 of CD (more than
  the wing's whole 0.086 there; the induced part is 0.0035), an elevator's -0.04 on a wing stalled at
  14 deg would take a third of its drag away, and a PCHIP interpolant of the points misses the drag
  curve between them by up to 0.029 (at 11.1 deg). Not modelled [C]: the tail's own induced drag
  and the tilt of its lift in the wing's downwash (about 0.001 and 0.003 of CD for the 0.05 of
  pitch-rate lift of a tight circle); a trim download (CL_de de < 0) lowers the induced drag by
  k (CL_w^2 - CL^2), so the trimmed airframe flies LADAC's polar at its trimmed lift.
* **Pitching moment** ``Cm0 + Cm_alpha alpha + Cm_q (c/2V) q + Cm_de de`` plus a nose-down pitch break
  from the wing-tail build-up: when the wing stalls its lift falls below the linear line, the downwash
  at the tail (epsilon = 2 CL_w/(pi AR), Etkin & Reid, *Dynamics of Flight*, 3rd ed., sec. 2.4) falls
  with it, the tail meets the air at a larger angle and pushes the nose down:
  dCm = pitch_break (CL_w(alpha) - CL_linear(alpha)) with pitch_break = eta V_H a_t 2/(pi AR). The
  derivatives are openKITE's, whose angle of attack is its own reference: its model applies
  CL0 + CLa (aoa + wingSettingAngle) and Cm0 + Cma (aoa + wingSettingAngle) at the same angle
  (kite.cpp, getModel; data/eg4_xflr.yaml: CL0 = 0.605, Cm0 = 0.002, set_ang = 0), so its Cm0
  holds where its glider carries CL = 0.605. The lift here is LADAC's (0.365 at body alpha 0); the
  two sources share no body axis, only the lift, so the moment line is placed by the lift: ``Cm0``
  here is openKITE's Cm0 moved to the body alpha where this wing's linear lift is 0.605 (2.71 deg,
  :func:`moment_at_body_axis`) [D], and the neutral elevator trims at CL 0.616 as in the source.
  Cm_alpha stays per radian of body alpha as stated (part of it is the tail's, which follows the
  body's angle, not the wing's lift) [C].

Angles of attack are the body's (alpha of the fuselage reference line); the wing flies at
alpha + ``wing_incidence``. Both plants call :func:`lift_coefficient`,
:func:`drag_coefficient_at_lift` and :func:`pitching_moment_coefficient`, so they cannot disagree on
the polar.

Sign conventions (Beard & McLain): positive elevator trailing edge down (nose-down moment, Cm_de < 0);
positive aileron rolls right (Cl_da > 0); positive rudder yaws left (Cn_dr < 0).

Tags: [S] a number stated by the cited source, [D] derived from the source's numbers by the formula
given, [C] a choice of soarbench (see ``docs/spec.md``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import casadi as ca

GRAVITY = 9.81  # m/s^2
AIR_DENSITY = 1.225  # kg/m^3, ISA sea level; the paper's flights stay below ~200 m [C]

MODEL_VERSION = "3"
"""Version of the plant's equations, part of every scenario digest, so no stored result of one model
version is ever reused by another. Model 3: LADAC's EasyGlider wing polar with its recoverable stall
(lift peak 1.006 at 12.15 deg wing alpha) and drag build-up, the drag charged on the total lift
coefficient (angle of attack, pitch rate and elevator: the attached polar's induced drag on all of
the lift, the spline's separation drag at the wing's angle), openKITE's derivatives with the pitching
moment placed at the source's lift, a nose-down pitch break past the stall, the point mass's angle of
attack bounded by the elevator's authority, the frozen spatial Dryden field, and the command box of
``soarbench.model.plant`` (pitch +-10 deg, bank +-45 deg)."""


@dataclass(frozen=True)
class Airframe:
    """Mass, geometry and aerodynamic coefficients of a rigid glider (SI units, angles in rad).

    Attributes are named as in Beard & McLain ch. 4 (``CL_alpha`` is dCL/dalpha in 1/rad, rate
    derivatives are per non-dimensional rate, e.g. ``Cm_q`` multiplies q*c/(2V)). The wing polar's
    angles (``alpha_*``) are the wing's own angle of attack, body alpha + ``wing_incidence``.
    """

    name: str
    source: str
    # mass and inertia
    mass: float  # kg
    Jx: float  # kg m^2
    Jy: float
    Jz: float
    Jxz: float
    # geometry
    wing_area: float  # S, m^2
    span: float  # b, m
    chord: float  # mean aerodynamic chord c, m
    wing_incidence: float  # rad, wing alpha minus body alpha
    # wing lift (wing alpha)
    CL0: float  # CL at zero wing alpha
    CL_alpha: float  # attached lift-curve slope, 1/rad
    alpha_linear_end: float  # end of the linear lift curve
    alpha_cl_max: float
    CL_max: float
    alpha_cl_min: float  # the post-stall dip
    CL_min: float
    alpha_cl_max2: float  # the second, flat-plate peak
    CL_max2: float
    # drag
    CD0: float  # wing profile drag at zero lift
    oswald: float  # span efficiency e; induced drag CL^2 / (pi e AR)
    alpha_kink: float  # wing alpha of the stall's drag kink
    CD_kink: float
    CD_max: float  # at 90 deg
    CD_parasite: float  # zero-lift drag of the tail surfaces and fuselage, on the wing area
    # rate and control derivatives of lift
    CL_q: float
    CL_de: float
    # pitching moment
    Cm0: float  # Cm at body alpha 0, q = 0, zero elevator
    Cm_alpha: float
    Cm_q: float
    Cm_de: float
    pitch_break: float  # dCm per unit of wing lift lost below the linear line (nose-down > 0)
    # side force
    CY_beta: float
    CY_p: float
    CY_r: float
    CY_da: float
    CY_dr: float
    # rolling moment
    Cl_beta: float
    Cl_p: float
    Cl_r: float
    Cl_da: float
    Cl_dr: float
    # yawing moment
    Cn_beta: float
    Cn_p: float
    Cn_r: float
    Cn_da: float
    Cn_dr: float
    # control-surface limits, rad
    elevator_max: float
    aileron_max: float
    rudder_max: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f"airframe.{f.name} must be a finite number, got {value!r}")
        for name in ("mass", "Jx", "Jy", "Jz", "wing_area", "span", "chord", "oswald", "CL_alpha",
                     "CL_max", "CD_max"):
            if getattr(self, name) <= 0:
                raise ValueError(f"airframe.{name} must be > 0, got {getattr(self, name)!r}")
        knots = (0.0, self.alpha_linear_end, self.alpha_cl_max, self.alpha_cl_min, self.alpha_cl_max2,
                 math.pi / 2)
        if any(b <= a for a, b in zip(knots, knots[1:], strict=False)):
            given = [round(math.degrees(k), 3) for k in knots]
            raise ValueError("airframe: the lift knots must satisfy 0 < alpha_linear_end < alpha_cl_max < "
                             f"alpha_cl_min < alpha_cl_max2 < 90 deg, got {given} deg")
        if not self.alpha_linear_end < self.alpha_kink < math.pi / 2:
            raise ValueError("airframe.alpha_kink must lie between alpha_linear_end and 90 deg, got "
                             f"{math.degrees(self.alpha_kink):.3f} deg")

    @property
    def aspect_ratio(self) -> float:
        return self.span**2 / self.wing_area

    @property
    def induced_drag_factor(self) -> float:
        """k in CD = CD0 + k CL^2: 1 / (pi e AR)."""
        return 1.0 / (math.pi * self.oswald * self.aspect_ratio)

    @property
    def wing_loading(self) -> float:
        """W/S in N/m^2."""
        return self.mass * GRAVITY / self.wing_area

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


# --------------------------------------------------------------------------------------------------
# piecewise cubic Hermite curves in CasADi (value and slope given at every knot: C1)


def _hermite(x: Any, knots: list[tuple[float, float, float]]) -> Any:
    """The C1 curve through ``knots`` = [(x_i, value_i, slope_i), ...] (x increasing), at ``x``.

    Below the first or above the last knot the end pieces are extrapolated (callers keep x inside).
    """
    result = None
    for (x0, y0, m0), (x1, y1, m1) in zip(knots, knots[1:], strict=False):
        h = x1 - x0
        t = (x - x0) / h
        piece = ((2 * t**3 - 3 * t**2 + 1) * y0 + (t**3 - 2 * t**2 + t) * h * m0
                 + (-2 * t**3 + 3 * t**2) * y1 + (t**3 - t**2) * h * m1)
        result = piece if result is None else ca.if_else(x >= x0, piece, result)
    return result


def _fold(alpha_wing: Any) -> tuple[Any, Any]:
    """(alpha in [-90, 90] deg, sign): past 90 deg the flat-plate wing is read backwards [C].

    CL(alpha) = -CL(180 deg - alpha) and CD(alpha) = CD(180 deg - alpha) beyond 90 deg (and likewise
    below -90 deg), C1 at +-90 deg; only tail slides reach it, and they end the episode (airspeed).
    """
    half = math.pi / 2
    folded = ca.if_else(alpha_wing > half, math.pi - alpha_wing,
                        ca.if_else(alpha_wing < -half, -math.pi - alpha_wing, alpha_wing))
    sign = ca.if_else(ca.fabs(alpha_wing) > half, -1.0, 1.0)
    return folded, sign


def wing_linear_lift(airframe: Airframe, alpha: Any) -> Any:
    """The attached wing's lift line CL0 + CL_alpha (alpha + incidence), unbounded (alpha: body, rad)."""
    return airframe.CL0 + airframe.CL_alpha * (alpha + airframe.wing_incidence)


def _lift_knots(a: Airframe) -> list[tuple[float, float, float]]:
    """The wing's lift knots (wing alpha rad, CL, dCL/dalpha per rad), LADAC's construction."""
    linear = a.CL0 + a.CL_alpha * a.alpha_linear_end
    linear_neg = a.CL0 - a.CL_alpha * a.alpha_linear_end
    end_slope = -a.CL_max2 * math.pi / (math.pi - a.alpha_cl_max2)
    return [
        (-math.pi / 2, 0.0, end_slope),
        (-a.alpha_cl_max2, -a.CL_max2, 0.0),
        (-a.alpha_cl_min, -a.CL_min + a.CL0, 0.0),
        (-a.alpha_cl_max, -a.CL_max + 2 * a.CL0, 0.0),
        (-a.alpha_linear_end, linear_neg, a.CL_alpha),
        (a.alpha_linear_end, linear, a.CL_alpha),
        (a.alpha_cl_max, a.CL_max, 0.0),
        (a.alpha_cl_min, a.CL_min, 0.0),
        (a.alpha_cl_max2, a.CL_max2, 0.0),
        (math.pi / 2, 0.0, end_slope),
    ]


def _drag_knots(a: Airframe) -> list[tuple[float, float, float]]:
    """The wing's drag knots (wing alpha rad, CD, dCD/dalpha per rad), LADAC's construction."""
    k = a.induced_drag_factor

    def parabola(alpha: float) -> tuple[float, float, float]:
        cl = a.CL0 + a.CL_alpha * alpha
        return (alpha, a.CD0 + k * cl**2, 2 * k * cl * a.CL_alpha)

    kink_slope = 1.4 * (a.CD_max - a.CD_kink) / (math.pi / 2 - a.alpha_kink)
    return [
        (-math.pi / 2, a.CD_max, 0.0),
        (-a.alpha_kink, a.CD_kink, -kink_slope),
        parabola(-a.alpha_linear_end),
        parabola(0.0),
        parabola(a.alpha_linear_end),
        (a.alpha_kink, a.CD_kink, kink_slope),
        (math.pi / 2, a.CD_max, 0.0),
    ]


def wing_lift_coefficient(airframe: Airframe, alpha: Any) -> Any:
    """The wing's CL at body ``alpha`` (rad) over the whole circle (module docstring)."""
    folded, sign = _fold(alpha + airframe.wing_incidence)
    return sign * _hermite(folded, _lift_knots(airframe))


def lift_coefficient(airframe: Airframe, alpha: Any) -> Any:
    """CL(alpha) of the airframe at rest (q = 0, elevator 0): the wing's lift (module docstring).

    The tail's own lift is left out of CL (it is a few per cent of the wing's in trim) and kept in the
    pitching moment [C]; the elevator's lift enters through ``CL_de``.
    """
    return wing_lift_coefficient(airframe, alpha)


def drag_coefficient(airframe: Airframe, alpha: Any) -> Any:
    """CD_w(alpha) + CD_parasite: the drag at the wing's own lift CL_w(alpha), q = 0 and zero elevator.

    The wing's drag curve plus the parasite drag of tail and fuselage (module docstring); the plants
    fly :func:`drag_coefficient_at_lift`, which adds the drag of the lift that pitch rate and
    elevator add or take away.
    """
    folded, _ = _fold(alpha + airframe.wing_incidence)
    return _hermite(folded, _drag_knots(airframe)) + airframe.CD_parasite


def drag_coefficient_at_lift(airframe: Airframe, alpha: Any, lift: Any) -> Any:
    """CD at body ``alpha`` (rad) carrying the total lift coefficient ``lift`` (module docstring).

    CD_w(alpha) + CD_parasite + k (lift^2 - CL_w(alpha)^2): the induced drag of the whole lift, the
    separation drag at the wing's angle. ``lift`` = CL_w(alpha) gives :func:`drag_coefficient`.
    """
    wing = wing_lift_coefficient(airframe, alpha)
    return drag_coefficient(airframe, alpha) + airframe.induced_drag_factor * (lift**2 - wing**2)


def attached_polar_drag(airframe: Airframe, lift: Any) -> Any:
    """CD0 + CD_parasite + k CL^2: LADAC's attached polar at total lift coefficient ``lift``.

    :func:`drag_coefficient_at_lift` equals it wherever the wing flies its linear lift range.
    """
    return airframe.CD0 + airframe.CD_parasite + airframe.induced_drag_factor * lift**2


def separation_drag(airframe: Airframe, alpha: Any) -> Any:
    """dCD_sep(alpha) = CD_w(alpha) - (CD0 + k CL_w(alpha)^2): the drag of the wing's separating flow.

    Zero on the linear lift range, positive past it (module docstring).
    """
    return (drag_coefficient(airframe, alpha)
            - attached_polar_drag(airframe, wing_lift_coefficient(airframe, alpha)))


def pitching_moment_coefficient(airframe: Airframe, alpha: Any) -> Any:
    """Cm(alpha) at q = 0 and zero elevator: linear, plus the nose-down break of a stalled wing."""
    lift_lost = wing_lift_coefficient(airframe, alpha) - wing_linear_lift(airframe, alpha)
    return airframe.Cm0 + airframe.Cm_alpha * alpha + airframe.pitch_break * lift_lost


def trim_elevator(airframe: Airframe, alpha: Any) -> Any:
    """Elevator (rad) that zeroes the pitching moment at ``alpha`` with q = 0: -Cm(alpha)/Cm_de."""
    return -pitching_moment_coefficient(airframe, alpha) / airframe.Cm_de


def trimmed_lift_coefficient(airframe: Airframe, alpha: Any) -> Any:
    """CL of the trimmed airframe: wing lift plus the trim elevator's CL_de * de.

    This is the 3-DOF reduction of the 6-DOF model: in steady flight the autopilot holds the
    elevator at its trim value, so the point mass flies the trimmed polar.
    """
    return lift_coefficient(airframe, alpha) + airframe.CL_de * trim_elevator(airframe, alpha)


def trimmed_drag_coefficient(airframe: Airframe, alpha: Any) -> Any:
    """CD of the trimmed airframe: :func:`drag_coefficient_at_lift` at the trimmed lift."""
    return drag_coefficient_at_lift(airframe, alpha, trimmed_lift_coefficient(airframe, alpha))


@functools.lru_cache(maxsize=16)
def elevator_alpha_range(airframe: Airframe) -> tuple[float, float]:
    """Body alpha (rad) that full down and full up elevator trim: the range the autopilot can hold.

    Past it the 6-DOF's elevator saturates and alpha stops following the pitch command; the point
    mass uses the range as its angle-of-attack limits (``soarbench.model.pointmass``).
    """
    from scipy.optimize import brentq  # numeric search, outside the symbolic hot path

    alpha = ca.SX.sym("alpha")
    elevator = ca.Function("elevator", [alpha], [trim_elevator(airframe, alpha)])

    def solve(target: float, low: float, high: float) -> float:
        return float(brentq(lambda a: float(elevator(a)) - target, low, high, xtol=1e-12))

    return (solve(airframe.elevator_max, -math.pi / 3, 0.0), solve(-airframe.elevator_max, 0.0, math.pi / 3))


def downwash_pitch_break(airframe: Airframe, tail_volume: float, tail_lift_slope: float,
                         tail_efficiency: float) -> float:
    """pitch_break = eta V_H a_t d(epsilon)/d(CL_w), with epsilon = 2 CL_w / (pi AR) (Etkin & Reid)."""
    return tail_efficiency * tail_volume * tail_lift_slope * 2.0 / (math.pi * airframe.aspect_ratio)


def lift_curve_slope(aspect_ratio: float, oswald: float) -> float:
    """Finite-wing lift-curve slope 2 pi / (1 + 2/(e AR)) per rad (Anderson; LADAC simpleWing)."""
    return 2 * math.pi / (1 + 2 / (oswald * aspect_ratio))


def moment_at_body_axis(source_cm0: float, source_lift: float, cm_alpha: float, cl0: float, cl_alpha: float,
                        wing_incidence: float) -> float:
    """Cm at body alpha 0 of a moment line Cm0 + Cm_alpha alpha given where its source's lift is ``source_lift``.

    The source's Cm = ``source_cm0`` holds at its alpha = 0, where it carries ``source_lift``; here that lift
    is carried at body alpha_ref = (source_lift - cl0)/cl_alpha - wing_incidence (the wing's linear
    lift line), so Cm0 = source_cm0 - cm_alpha alpha_ref (module docstring, pitching moment).
    """
    alpha_ref = (source_lift - cl0) / cl_alpha - wing_incidence
    return source_cm0 - cm_alpha * alpha_ref


# Multiplex EasyGlider 4 (1.8 m span foam RC glider).
#
#  Source of lift, drag and geometry: TU Braunschweig Institute of Flight Guidance, LADAC example
#  data (github.com/iff-gsc/LADAC-Examples-Data, LADAC_params/EasyGlider/): the main wing's
#  params_aero_simple_wing_EasyGliderMainWing.m, the tail's ...Htp.m / ...Vtp.m, the fuselage's
#  params_aero_fuselage_EasyGlider.m and the layout of params_conventional_airplane_*.m, processed as
#  LADAC's aerodynamics/simple_wing code does (reference area S = b c, slope 2 pi/(1 + 2/(e AR))).
#  LADAC's numbers are an engineering build-up for simulation, not a wind-tunnel or flight test; no
#  measured EasyGlider polar is public.
#   * wing [S]: b = 1.815 m, c = 0.185 m, e = 0.85, incidence 3 deg, CL0 = 0.1, linear to 9 deg,
#     CL_max = 1.0 at 14 deg, dip to 0.8 at 20 deg, second peak 1.0 at 40 deg; CD0 = 0.03, drag
#     kink 0.30 at 14 deg, CD_max = 1.4 at 90 deg.  [D]: S = 0.33578 m^2, AR = 9.81,
#     CL_alpha = 5.068 /rad, k = 0.0382.
#   * parasite drag of the rest [D]: horizontal tail 0.03 x 0.0456 m^2, vertical tail 0.03 x 0.03025
#     m^2, fuselage CD_min 0.07 on V^(2/3) = 0.0184 m^2 (V = 0.0025 m^3 [S]; the volume-based reference
#     area is our reading [I], LADAC's own is inside a binary Simulink file): 0.0106 on the wing area.
#   * pitch break [D]: horizontal tail 0.48 x 0.095 m [S], arm 0.65 m between the quarter chords [S]:
#     V_H = 0.477; a_t = 4.287 /rad (same slope formula, e = 0.85, AR 5.05); tail efficiency eta = 0.9
#     [C: a textbook value, the source gives none]: 0.9 * 0.477 * 4.287 * 2/(pi 9.81) = 0.1194.
#  Mass and inertia [S]: LADAC params_rigid_body_EasyGlider.m (1.0 kg, the stock glider).
#  Other derivatives: EPFL Automatic Control Laboratory, openKITE (github.com/PREDICT-EPFL/openkite,
#  data/eg4_xflr.yaml; an XFLR5 linear set in Beard & McLain's form, aileron sign converted), which are
#  non-dimensional and so carried over to LADAC's reference geometry (openKITE's S, b, c differ by
#  1-4 %) [C]: CL_q, CL_de, Cm_alpha, Cm_q, Cm_de and the lateral set [S]; Cm0 [D] is openKITE's 0.002
#  at its CL0 = 0.605 (its aoa = 0, set_ang = 0), moved to this body axis by the lift:
#  0.002 + 0.93691 * 0.04729 = 0.0463 (module docstring, pitching moment).
#  Our choices [C]: Jxz from openKITE's Ixz scaled by mass (sign converted to Beard & McLain); Cn_da
#  with the adverse-yaw sign; control-surface limits of +-20 deg (neither source gives them).
_CL0, _CL_ALPHA, _INCIDENCE, _CM_ALPHA = 0.1, lift_curve_slope(1.815 / 0.185, 0.85), math.radians(3.0), -0.93691
_OPENKITE_CL0, _OPENKITE_CM0 = 0.605, 0.002  # data/eg4_xflr.yaml, aero_aoa [S]

EASYGLIDER = Airframe(
    name="easyglider4",
    source="LADAC EasyGlider simple-wing polar + rigid body (TU Braunschweig); openKITE eg4_xflr.yaml "
           "derivatives (EPFL)",
    mass=1.0, Jx=0.0712, Jy=0.0482, Jz=0.1182, Jxz=0.0025,
    wing_area=1.815 * 0.185, span=1.815, chord=0.185, wing_incidence=_INCIDENCE,
    CL0=_CL0, CL_alpha=_CL_ALPHA,
    alpha_linear_end=math.radians(9.0), alpha_cl_max=math.radians(14.0), CL_max=1.0,
    alpha_cl_min=math.radians(20.0), CL_min=0.8, alpha_cl_max2=math.radians(40.0), CL_max2=1.0,
    CD0=0.03, oswald=0.85, alpha_kink=math.radians(14.0), CD_kink=0.30, CD_max=1.4,
    CD_parasite=(0.03 * 0.48 * 0.095 + 0.03 * 0.275 * 0.11 + 0.07 * 0.0025 ** (2 / 3)) / (1.815 * 0.185),
    CL_q=7.95396, CL_de=0.27577,
    Cm0=moment_at_body_axis(_OPENKITE_CM0, _OPENKITE_CL0, _CM_ALPHA, _CL0, _CL_ALPHA, _INCIDENCE),
    Cm_alpha=_CM_ALPHA, Cm_q=-13.44834, Cm_de=-0.89884, pitch_break=0.1194,
    CY_beta=-0.30098, CY_p=-0.13217, CY_r=0.23838, CY_da=0.0, CY_dr=0.20012,
    Cl_beta=-0.10303, Cl_p=-0.53864, Cl_r=0.16467, Cl_da=0.31367, Cl_dr=0.01198,
    Cn_beta=0.08078, Cn_p=-0.08630, Cn_r=-0.06590, Cn_da=-0.0078, Cn_dr=-0.07403,
    elevator_max=0.349, aileron_max=0.349, rudder_max=0.349,
)

DEFAULT_AIRFRAME = EASYGLIDER

# The source's wing polar as points (wing alpha deg, CL, CD of the wing alone): LADAC's EasyGlider main
# wing through LADAC's spline construction (knots at -20, -14, 9, 14, 20, 40 deg [S]; the points between
# from an independent evaluation of that construction [D]). `soarbench airframe` and the tests compare
# the plants against these.
LADAC_WING_POINTS = (
    (-20.0, -0.700, 0.423), (-14.0, -0.800, 0.300), (-9.0, -0.696, 0.0485), (0.0, 0.100, 0.030),
    (4.0, 0.454, 0.038), (8.0, 0.808, 0.055), (9.0, 0.896, 0.061), (10.0, 0.963, 0.086),
    (12.0, 1.006, 0.204), (14.0, 1.000, 0.300), (16.0, 0.948, 0.341), (20.0, 0.800, 0.423),
    (25.0, 0.831, 0.526), (30.0, 0.900, 0.628), (35.0, 0.969, 0.728), (40.0, 1.000, 0.826),
)

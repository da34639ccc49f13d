"""The glider airframe: one coefficient set, shared by the 6-DOF plant and the 3-DOF point mass.

The coefficient form is the linear stability-derivative model of Beard & McLain, *Small Unmanned
Aircraft: Theory and Practice* (Princeton, 2012), ch. 4, with their sigmoid blend to a flat plate past
the stall (eq. 4.9-4.10). Lift and drag are functions of the angle of attack alone; both models call
:func:`lift_coefficient` and :func:`drag_coefficient`, so they cannot disagree on the polar.

Sign conventions (Beard & McLain): positive elevator trailing edge down (nose-down moment, Cm_de < 0);
positive aileron rolls right (Cl_da > 0); positive rudder yaws left (Cn_dr < 0).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import casadi as ca

GRAVITY = 9.81  # m/s^2
AIR_DENSITY = 1.225  # kg/m^3, ISA sea level; the paper's flights stay below ~200 m [C]


@dataclass(frozen=True)
class Airframe:
    """Mass, geometry and aerodynamic coefficients of a rigid glider (SI units, angles in rad).

    Attributes are named as in Beard & McLain ch. 4 (``CL_alpha`` is dCL/dalpha in 1/rad, rate
    derivatives are per non-dimensional rate, e.g. ``Cm_q`` multiplies q*c/(2V)).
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
    # lift and drag
    CL0: float
    CL_alpha: float
    CL_q: float
    CL_de: float
    CD0: float  # parasite drag coefficient
    oswald: float  # span efficiency e; induced drag CL^2 / (pi e AR)
    alpha_stall: float  # rad, centre of the sigmoid blend to the flat plate
    stall_blend: float  # M in Beard & McLain eq. 4.10 (sharpness of the stall), 1/rad
    # pitching moment
    Cm0: float
    Cm_alpha: float
    Cm_q: float
    Cm_de: float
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
        for name in ("mass", "Jx", "Jy", "Jz", "wing_area", "span", "chord", "oswald"):
            if getattr(self, name) <= 0:
                raise ValueError(f"airframe.{name} must be > 0, got {getattr(self, name)!r}")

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


def stall_sigma(airframe: Airframe, alpha: Any) -> Any:
    """Blending weight from attached flow (0) to a flat plate (1); Beard & McLain eq. 4.10."""
    m, a0 = airframe.stall_blend, airframe.alpha_stall
    num = 1 + ca.exp(-m * (alpha - a0)) + ca.exp(m * (alpha + a0))
    den = (1 + ca.exp(-m * (alpha - a0))) * (1 + ca.exp(m * (alpha + a0)))
    return num / den


def lift_coefficient(airframe: Airframe, alpha: Any) -> Any:
    """CL(alpha): linear lift blended into flat-plate lift 2 sin^2(a) cos(a) sign(a) past the stall."""
    sigma = stall_sigma(airframe, alpha)
    linear = airframe.CL0 + airframe.CL_alpha * alpha
    # sign(a) sin^2(a) written as sin(a)|sin(a)|, smooth enough and defined at a = 0
    flat_plate = 2 * ca.sin(alpha) * ca.fabs(ca.sin(alpha)) * ca.cos(alpha)
    return (1 - sigma) * linear + sigma * flat_plate


def trim_elevator(airframe: Airframe, alpha: Any) -> Any:
    """Elevator (rad) that zeroes the pitching moment at ``alpha`` with q = 0: -(Cm0 + Cm_a a)/Cm_de."""
    return -(airframe.Cm0 + airframe.Cm_alpha * alpha) / airframe.Cm_de


def trimmed_lift_coefficient(airframe: Airframe, alpha: Any) -> Any:
    """CL of the trimmed airframe: wing-body lift plus the trim elevator's CL_de * de.

    This is the 3-DOF reduction of the 6-DOF model: in steady flight the autopilot holds the
    elevator at its trim value, so the point mass flies the trimmed polar.
    """
    return lift_coefficient(airframe, alpha) + airframe.CL_de * trim_elevator(airframe, alpha)


def drag_coefficient(airframe: Airframe, alpha: Any) -> Any:
    """CD(alpha): parabolic polar CD0 + k CL_lin^2, blended into flat-plate drag 2 sin^2(a) past the stall.

    The induced term uses the attached-flow CL so that the polar is exactly parabolic below the stall.
    """
    sigma = stall_sigma(airframe, alpha)
    linear_cl = airframe.CL0 + airframe.CL_alpha * alpha
    attached = airframe.CD0 + airframe.induced_drag_factor * linear_cl**2
    return (1 - sigma) * attached + sigma * (airframe.CD0 + 2 * ca.sin(alpha) ** 2)


# Multiplex EasyGlider 4 (1.8 m span foam RC glider).
#  * Aerodynamic derivatives, geometry: EPFL Automatic Control Laboratory, openKITE (ROS package of the
#    AWESCO project), file data/eg4_xflr.yaml of github.com/PREDICT-EPFL/openkite (an XFLR5-style
#    linear set in Beard & McLain's form; aileron sign converted to Beard & McLain's, Cl_da > 0).
#  * Mass and inertia: TU Braunschweig Institute of Flight Guidance, LADAC example data,
#    LADAC_params/EasyGlider/params_rigid_body_EasyGlider.m of github.com/iff-gsc/LADAC-Examples-Data
#    (1.0 kg, the stock glider; openKITE's 1.50 kg airframe carried kite equipment).
#  * Our choices [C]: Jxz from openKITE's Ixz scaled by mass (sign converted to Beard & McLain);
#    Oswald e = 0.86 from openKITE's older EasyGlider files (the XFLR value 0.982 is inviscid);
#    Cn_da with the adverse-yaw sign; a stall at CL_max = 1.10 near alpha = 6 deg (sigmoid centre 0.14 rad,
#    sharpness 80/rad; TU Braunschweig's wing data give CL_max 1.0-1.1); control-surface limits of +-20 deg
#    (neither source gives them).
#  CD0 = 0.010 is optimistic for a foam airframe (real ones are nearer 0.02-0.03): it is what the
#  paper's flight envelope (start 8 m/s, cruise ~10 m/s, stall well below 8 m/s) needs with this
#  wing; the resulting best L/D (~25) is that of a clean 2 m sailplane rather than a foam trainer.
EASYGLIDER = Airframe(
    name="easyglider4",
    source="openKITE data/eg4_xflr.yaml (EPFL) + LADAC EasyGlider rigid body (TU Braunschweig)",
    mass=1.0, Jx=0.0712, Jy=0.0482, Jz=0.1182, Jxz=0.0025,
    wing_area=0.32347, span=1.8, chord=0.18523,
    CL0=0.605, CL_alpha=5.33366, CL_q=7.95396, CL_de=0.27577, CD0=0.010, oswald=0.86,
    alpha_stall=0.14, stall_blend=80.0,
    Cm0=0.002, Cm_alpha=-0.93691, Cm_q=-13.44834, Cm_de=-0.89884,
    CY_beta=-0.30098, CY_p=-0.13217, CY_r=0.23838, CY_da=0.0, CY_dr=0.20012,
    Cl_beta=-0.10303, Cl_p=-0.53864, Cl_r=0.16467, Cl_da=0.31367, Cl_dr=0.01198,
    Cn_beta=0.08078, Cn_p=-0.08630, Cn_r=-0.06590, Cn_da=-0.0078, Cn_dr=-0.07403,
    elevator_max=0.349, aileron_max=0.349, rudder_max=0.349,
)

DEFAULT_AIRFRAME = EASYGLIDER

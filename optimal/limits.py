"""Flight-envelope limits of the airframe-level references (3-DOF point mass and steady circling).

The interface reference is bounded by the agents' action box; the airframe references by the airframe
itself (a wider box, but not a relaxation of the 6-DOF: the 6-DOF's lift from pitch rate and elevator
pays induced drag but spares the wing's separation drag past 9 deg of wing alpha, and its wind-axis bank
can pass 45 deg, so the point mass's optimum can lie below the interface reference; README "Concepts"):

* angle of attack alpha in [alpha at zero trimmed lift, alpha that full up elevator trims]: the
  range the 3-DOF plant itself allows (``soarbench.model.pointmass``) and the 6-DOF's autopilot can
  hold. The stall is recoverable and keeps its lift (the trimmed CL of
  :func:`soarbench.model.airframe.trimmed_lift_coefficient` peaks at 0.97 near alpha = 8.6 deg and
  is still 0.74 at the elevator's 15.5 deg), so the post-stall range is flyable and the airframe
  reference must include it. Both bounds found numerically from the airframe's own functions, never
  typed in;
* bank |mu| <= ``ROLL_LIMIT`` = 45 deg, the agents' bank limit (SPEC 1: 45...60 deg) [C]: a looser bank
  would make "the airframe can do better" mean "a steeper turn" rather than "better use of the air";
  pass ``bank_limit`` to change it;
* load factor n = L / (m g) <= 3.0 [C]: the steady 45 deg turn needs 1.41, so this bounds only the
  pull-ups the optimiser might fly; the foam airframe is good for more, but a reference that pulls
  5 g at 25 m/s is not a glider anyone flies.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
from scipy.optimize import brentq, minimize_scalar

from soarbench.model.airframe import (
    AIR_DENSITY,
    GRAVITY,
    Airframe,
    elevator_alpha_range,
    trimmed_lift_coefficient,
)
from soarbench.model.plant import ROLL_LIMIT

LOAD_FACTOR_LIMIT = 3.0


@dataclass(frozen=True)
class EnvelopeLimits:
    """Bounds on the point mass's controls (rad) and load factor (dimensionless)."""

    alpha_min: float
    alpha_max: float
    bank_limit: float
    load_factor_limit: float

    def __post_init__(self) -> None:
        if not self.alpha_min < self.alpha_max:
            raise ValueError(f"alpha_min must be < alpha_max, got {self.alpha_min} >= {self.alpha_max}")
        if not 0 < self.bank_limit < math.pi / 2:
            raise ValueError(f"bank_limit must be in (0, pi/2) rad, got {self.bank_limit!r}")
        if not self.load_factor_limit > 1:
            raise ValueError(f"load_factor_limit must be > 1, got {self.load_factor_limit!r}")


@functools.lru_cache(maxsize=16)
def stall_alpha(airframe: Airframe) -> float:
    """alpha (rad) where the trimmed lift coefficient peaks (bounded search between 0 and 0.3 rad)."""
    cl = ca.Function("cl", [a := ca.SX.sym("a")], [trimmed_lift_coefficient(airframe, a)])
    found = minimize_scalar(lambda x: -float(cl(x)), bounds=(0.0, 0.3), method="bounded",
                            options={"xatol": 1e-10})
    return float(found.x)


@functools.lru_cache(maxsize=16)
def zero_lift_alpha(airframe: Airframe) -> float:
    """alpha (rad) where the trimmed lift coefficient is zero (root between -0.3 and the peak)."""
    cl = ca.Function("cl", [a := ca.SX.sym("a")], [trimmed_lift_coefficient(airframe, a)])
    return float(brentq(lambda x: float(cl(x)), -0.3, stall_alpha(airframe), xtol=1e-12))


def envelope(airframe: Airframe, bank_limit: float = ROLL_LIMIT,
             load_factor_limit: float = LOAD_FACTOR_LIMIT) -> EnvelopeLimits:
    """The airframe's control bounds (module docstring)."""
    return EnvelopeLimits(zero_lift_alpha(airframe), elevator_alpha_range(airframe)[1], float(bank_limit),
                          float(load_factor_limit))


def load_factor(airframe: Airframe, airspeed, alpha):
    """n = L / (m g) = rho V^2 S CL(alpha) / (2 m g) (dimensionless; symbolic or numeric)."""
    return (0.5 * AIR_DENSITY * airspeed**2 * airframe.wing_area * trimmed_lift_coefficient(airframe, alpha)
            / (airframe.mass * GRAVITY))

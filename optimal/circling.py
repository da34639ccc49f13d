"""Steady circling: the best sustained climb of the point mass once centred in a thermal.

A descriptive equilibrium climb rate, not a ceiling: the 6-DOF glider flies its circle with pitch
rate and a free elevator (their lift pays induced drag, but lets the wing fly less angle of attack,
short of the separation drag past 9 deg), and a glider that starts far from the centre does not
begin centred. Stored as g x climb x horizon for comparison with the flights.

A glider circling at constant airspeed V, flight-path angle gamma and bank mu on a circle of radius r
around the thermal's centre climbs at

    climb = w(r) - sink(V, mu),        sink = -V sin(gamma) > 0,

the classic thermalling trade-off (a steeper bank flies a tighter circle in stronger lift but sinks
faster; e.g. Reichmann, *Cross-Country Soaring*, ch. 1, or Wharington & Herszberg 1998). Nothing is
retyped here: the steady circle is the equilibrium of the 3-DOF plant's own equations
(:func:`soarbench.model.pointmass.air_relative_dynamics`, the airframe's lift and drag, the
thermal's own ``wind``), found as the small NLP

    maximise   dh/dt
    over       alpha, mu, V, gamma, r
    subject to dV/dt = 0,  dgamma/dt = 0,  dchi/dt = V cos(gamma) / r     (a steady circle)
               at (r, 0) from the centre, heading +y (a right turn), t = 0, altitude h,
               alpha and |mu| and n within :mod:`soarbench.optimal.limits`, V within the episode's airspeeds.

The right turn is no loss of generality for a round thermal (the mirror image is the left turn).
For a thermal whose updraft varies with altitude (Allen) the result is the climb *at* ``altitude``
(quasi-steady); a drifting thermal is circled in its own frame (the centre at t = 0; the glider is
taken to drift with it, as it does in a mean wind the thermal drifts with).

Solved with IPOPT from a grid of (mu, alpha) starts; the best converged one is returned.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np

from soarbench.atmosphere.base import Air, AirComponent
from soarbench.model.airframe import AIR_DENSITY, DEFAULT_AIRFRAME, GRAVITY, Airframe, trimmed_lift_coefficient
from soarbench.model.plant import ROLL_LIMIT
from soarbench.model.pointmass import air_relative_dynamics
from soarbench.optimal.limits import LOAD_FACTOR_LIMIT, envelope, load_factor
from soarbench.optimal.result import CONVERGED, CirclingResult

_ACTIVE_TOLERANCE = 1e-5  # relative distance to a bound that counts as "resting on it"


def _centre(thermal: AirComponent) -> tuple[float, float]:
    names = {f.name for f in dataclasses.fields(thermal)} if dataclasses.is_dataclass(thermal) else set()
    if {"x", "y"} <= names:
        return float(thermal.x), float(thermal.y)  # type: ignore[attr-defined]
    return 0.0, 0.0


def steady_circling(thermal: AirComponent, airframe: Airframe = DEFAULT_AIRFRAME, *, altitude: float = 100.0,
                    bank_limit: float = ROLL_LIMIT, load_factor_limit: float = LOAD_FACTOR_LIMIT,
                    min_airspeed: float = 5.0, max_airspeed: float = 30.0) -> CirclingResult:
    """Best steady climb rate in ``thermal`` (module docstring).

    Args:
        thermal: an air component with a round updraft (``BellThermal``, ``GedeonThermal``,
            ``AllenThermal``); its centre is its ``x``, ``y`` at t = 0.
        airframe: the glider.
        altitude: h at which the updraft is evaluated (m).
        bank_limit: |mu| bound (rad), default the agents' ROLL_LIMIT (45 deg).
        load_factor_limit: n bound.
        min_airspeed, max_airspeed: airspeed bounds (m/s), the episode's [5, 30] by default [P].

    Returns:
        :class:`soarbench.optimal.result.CirclingResult`; its ``ipopt_status`` is that of the best start. Raises
        ``RuntimeError`` when no start converges (there is always a steady glide, so that is a bug).
    """
    limits = envelope(airframe, bank_limit, load_factor_limit)
    air = Air((thermal,))
    cx, cy = _centre(thermal)

    alpha, mu, speed, gamma, radius = (ca.SX.sym(n) for n in ("alpha", "mu", "V", "gamma", "r"))
    position = ca.vertcat(ca.SX.sym("x"), ca.SX.sym("y"), ca.SX.sym("h"))
    t = ca.SX.sym("t")
    rates, _ = air_relative_dynamics(airframe, air, ca.DM(air.parameter_vector()), position, speed, gamma,
                                     math.pi / 2, t, alpha, mu)
    # evaluate at the circle's point (r, 0) from the centre, at the given altitude, t = 0
    at_circle = ca.substitute(rates, ca.vertcat(position, t), ca.vertcat(cx + radius, cy, altitude, 0.0))
    variables = ca.vertcat(alpha, mu, speed, gamma, radius)
    constraints = ca.vertcat(
        at_circle[3],  # dV/dt = 0
        at_circle[4],  # dgamma/dt = 0
        at_circle[5] * radius - speed * ca.cos(gamma),  # dchi/dt r = horizontal speed
        load_factor(airframe, speed, alpha),
    )
    climb = at_circle[2]
    solver = ca.nlpsol("steady_circling", "ipopt", {"x": variables, "f": -climb, "g": constraints},
                       {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "ipopt.tol": 1e-10})
    lbx = [limits.alpha_min, 1e-3, min_airspeed, -0.5, 0.5]
    ubx = [limits.alpha_max, limits.bank_limit, max_airspeed, 0.5, 1e4]
    bounds = {"lbx": lbx, "ubx": ubx, "lbg": [0, 0, 0, -np.inf], "ubg": [0, 0, 0, limits.load_factor_limit]}

    cl = ca.Function("cl", [alpha], [trimmed_lift_coefficient(airframe, alpha)])
    best = None
    for bank in np.radians([10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 75.0]):
        bank = min(float(bank), limits.bank_limit)
        for a in np.linspace(limits.alpha_min, limits.alpha_max, 6)[2:]:
            lift = float(cl(a))
            # start on the level-turn relations (a guess only; the constraints do the physics)
            v = math.sqrt(2 * airframe.mass * GRAVITY / (AIR_DENSITY * airframe.wing_area * lift * math.cos(bank)))
            v = min(max(v, min_airspeed), max_airspeed)
            guess = [a, bank, v, -0.05, v**2 / (GRAVITY * math.tan(bank))]
            sol = solver(x0=guess, **bounds)
            status = solver.stats()["return_status"]
            if status in CONVERGED and (best is None or -float(sol["f"]) > best[0]):
                best = (-float(sol["f"]), np.asarray(sol["x"]).ravel(), status)
    if best is None:
        raise RuntimeError("steady_circling: no start converged")
    rate, (a, m, v, g, r), status = best
    updraft = float(air.wind_at((cx + r, cy, altitude), 0.0)[2])
    n = float(load_factor(airframe, v, a))
    active = "none"
    if m >= limits.bank_limit * (1 - _ACTIVE_TOLERANCE):
        active = "bank"
    elif a >= limits.alpha_max - _ACTIVE_TOLERANCE * abs(limits.alpha_max):
        active = "alpha"
    elif n >= limits.load_factor_limit * (1 - _ACTIVE_TOLERANCE):
        active = "load_factor"
    return CirclingResult(climb_rate=rate, bank=float(m), airspeed=float(v), radius=float(r), alpha=float(a),
                          sink_rate=updraft - rate, updraft=updraft, load_factor=n, altitude=float(altitude),
                          active_limit=active, ipopt_status=status)

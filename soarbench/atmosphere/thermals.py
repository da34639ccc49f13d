"""Thermal updraft models: bell-shaped (round), Gedeon (1973) and Allen (2006).

Every thermal is a vertical updraft whose centre sits at ``(x + drift_north*t, y + drift_east*t)``;
the horizontal components of its wind are zero (the inflow at the base and outflow at the top of a real
thermal are left out) [C]. To make a thermal drift with a mean wind, use
:func:`soarbench.atmosphere.wind.drifting`.

Tags: [P] stated by the source paper (Aerospace 10(10):895, 2023), [I] inferred from it, [C] a choice
of soarbench; see ``docs/spec.md``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np

from soarbench.atmosphere._common import check_real, describe, smooth_clip, smooth_max, smooth_min
from soarbench.atmosphere.base import Symbolic, Thermal

_RADIAL_FIELDS = ("w_max", "radius", "x", "y", "drift_north", "drift_east")


def _centre_offset(x0: Symbolic, y0: Symbolic, drift_north: Symbolic, drift_east: Symbolic,
                   position: Symbolic, t: Symbolic) -> tuple[Symbolic, Symbolic]:
    """North and east offsets (m) of ``position`` from the drifting centre at time ``t``."""
    return position[0] - (x0 + drift_north * t), position[1] - (y0 + drift_east * t)


@dataclass(frozen=True)
class _RadialThermal(Thermal):
    """Shared fields and checks of the thermals whose updraft is w_max * f((r/R)^2)."""

    @staticmethod
    def _profile(ratio_squared: Symbolic) -> Symbolic:
        """f of (r/R)^2: each subclass defines its own."""
        raise NotImplementedError

    w_max: float = 8.0
    radius: float = 50.0
    x: float = 0.0
    y: float = 0.0
    drift_north: float = 0.0
    drift_east: float = 0.0

    def __post_init__(self) -> None:
        self.validate()

    def parameters(self) -> tuple[float, ...]:
        return tuple(float(getattr(self, name)) for name in _RADIAL_FIELDS)

    def parameter_names(self) -> tuple[str, ...]:
        return _RADIAL_FIELDS

    def validate(self) -> None:
        # a negative w_max would be a sink, which neither the paper nor these shapes describe
        check_real(self.kind, "w_max", self.w_max, "m/s", low=0.0)
        check_real(self.kind, "radius", self.radius, "m", low=0.0, low_open=True)
        check_real(self.kind, "x", self.x, "m")
        check_real(self.kind, "y", self.y, "m")
        check_real(self.kind, "drift_north", self.drift_north, "m/s")
        check_real(self.kind, "drift_east", self.drift_east, "m/s")

    def wind(self, params: Symbolic, position: Symbolic, t: Symbolic) -> Symbolic:
        w_max, radius, x0, y0, drift_north, drift_east = (params[i] for i in range(6))
        north, east = _centre_offset(x0, y0, drift_north, drift_east, position, t)
        # (r/R)^2 straight from the offsets: no sqrt, so no derivative singularity at the centre
        ratio_squared = (north**2 + east**2) / radius**2
        return ca.vertcat(0, 0, w_max * self._profile(ratio_squared))


@dataclass(frozen=True)
class BellThermal(_RadialThermal):
    """Round, "bell-shaped" thermal [P]: w = w_max * exp(-(r/R)^2) [I].

    The paper trains and tests in "a simple round thermal" it calls bell-shaped; the Gaussian form is
    the usual one of the model family it cites [I], and R = 50 m follows from its Gedeon test (see
    :class:`GedeonThermal`) [I]. Horizontal wind is zero [C].

    Attributes:
        w_max: updraft at the centre (m/s), >= 0; 8 m/s in training [P].
        radius: R, the distance at which the updraft has fallen to w_max/e (m), > 0; 50 m [I].
        x: centre north at t = 0 (m); 0, the thermal at the origin [I].
        y: centre east at t = 0 (m).
        drift_north: north velocity of the centre (m/s); 0 in the paper.
        drift_east: east velocity of the centre (m/s).
    """

    kind: ClassVar[str] = "bell_thermal"
    @staticmethod
    def _profile(ratio_squared: Symbolic) -> Symbolic:
        return ca.exp(-ratio_squared)


@dataclass(frozen=True)
class GedeonThermal(_RadialThermal):
    """Gedeon (1973) thermal [P]: w = w_max * exp(-(r/R)^2) * (1 - (r/R)^2).

    The updraft is positive inside r < R, zero at r = R, and a downdraft ring outside with its
    minimum, -w_max * exp(-2), at r = sqrt(2)*R. The paper calls its start (-50, -50) m "exactly the
    lowest" point, so sqrt(2)*R = 50*sqrt(2) m with the centre at the origin: R = 50 m [I].

    Source: J. Gedeon, "Dynamic analysis of dolphin-style thermal cross-country flight",
    Technical Soaring 3(1), 1973.

    Attributes:
        w_max: updraft at the centre (m/s), >= 0.
        radius: R, the radius of the zero crossing (m), > 0; 50 m [I].
        x: centre north at t = 0 (m).
        y: centre east at t = 0 (m).
        drift_north: north velocity of the centre (m/s).
        drift_east: east velocity of the centre (m/s).
    """

    kind: ClassVar[str] = "gedeon_thermal"
    @staticmethod
    def _profile(ratio_squared: Symbolic) -> Symbolic:
        return ca.exp(-ratio_squared) * (1 - ratio_squared)


# Allen (2006), Table 1: r1/r2 -> (k1, k2, k3, k4) of the shape
#     w_s = 1 / (1 + (k1 * |r/r2 + k3|)^k2) + k4 * r/r2.
ALLEN_SHAPE_TABLE: dict[float, tuple[float, float, float, float]] = {
    0.14: (1.5352, 2.5826, -0.0113, 0.0008),
    0.25: (1.5265, 3.6054, -0.0176, 0.0005),
    0.36: (1.4866, 4.8356, -0.0320, 0.0001),
    0.47: (1.2042, 7.7904, 0.0848, 0.0001),
    0.58: (0.8816, 13.9720, 0.3404, 0.0001),
    0.69: (0.7067, 23.9940, 0.5689, 0.0002),
    0.80: (0.6189, 42.7965, 0.7157, 0.0001),
}

_ALLEN_FIELDS = ("w_star", "z_i", "x", "y", "drift_north", "drift_east",
                 "environment_sink", "area_per_thermal", "shape_k1", "shape_k2", "shape_k3", "shape_k4")

# Widths of the smooth corners (each in the unit of the quantity rounded). They are small against
# every scale of the model, so the smooth form matches Allen's to well under 1 % of w_peak.
_ALTITUDE_RATIO_WIDTH = 1e-3  # z/z_i floor at 0: s^(1/3) has an infinite slope at 0
_RADIUS_FLOOR_WIDTH = 1.0  # m, Allen's 10 m floor on r2
_RATIO_CAP_WIDTH = 0.01  # Allen's cap r1/r2 <= 0.8
_UPDRAFT_FLOOR_WIDTH = 0.01  # m/s, mean updraft clipped at 0 above z = z_i/1.1
_RING_WIDTH = 0.02  # r/r2 window [0.5, 2] and sign clip of the downdraft ring
_RAMP_WIDTH = 0.02  # downdraft ramp between z/z_i = 0.5 and 0.9
_CENTRE_SOFTENING = 0.1  # m: r = sqrt(d^2 + 0.1^2), a smooth distance at the centre
_SHAPE_SOFTENING = 1e-3  # |r/r2 + k3| -> sqrt((r/r2 + k3)^2 + 1e-6), no kink, base > 0 for the power


def _allen_vertical_profile(w_star: Symbolic, z_i: Symbolic, h: Symbolic) -> dict[str, Symbolic]:
    """Altitude-dependent quantities of Allen's model (smoothed, see :class:`AllenThermal`).

    Returns:
        ``s`` (z/z_i floored at 0), ``r2`` (outer radius, m), ``ratio`` (r1/r2), ``w_bar`` (mean
        updraft over the disc of radius r2, m/s) and ``w_peak`` (updraft at the centre, m/s).
    """
    s = smooth_max(h / z_i, 0.0, _ALTITUDE_RATIO_WIDTH)
    cube_root = s ** (1.0 / 3.0)
    r2 = smooth_max(0.102 * cube_root * (1 - 0.25 * s) * z_i, 10.0, _RADIUS_FLOOR_WIDTH)  # Allen eq. 12
    ratio = smooth_min(0.0011 * r2 + 0.14, 0.8, _RATIO_CAP_WIDTH)
    w_bar = smooth_max(w_star * cube_root * (1 - 1.1 * s), 0.0, _UPDRAFT_FLOOR_WIDTH)  # Allen eq. 11
    # Allen eq. 15, w_peak = 3 w_bar (r2^3 - r2^2 r1)/(r2^3 - r1^3), with r1 = ratio*r2 divided out
    w_peak = 3 * w_bar / (1 + ratio + ratio**2)
    return {"s": s, "r2": r2, "ratio": ratio, "w_bar": w_bar, "w_peak": w_peak}


@functools.cache
def _profile_function() -> ca.Function:
    w_star, z_i, h = ca.SX.sym("w_star"), ca.SX.sym("z_i"), ca.SX.sym("h")
    p = _allen_vertical_profile(w_star, z_i, h)
    return ca.Function("allen_profile", [w_star, z_i, h],
                       [p["r2"], p["ratio"] * p["r2"], p["w_bar"], p["w_peak"]],
                       ["w_star", "z_i", "h"], ["r2", "r1", "w_bar", "w_peak"])


@dataclass(frozen=True)
class AllenThermal(Thermal):
    """Allen (2006) thermal: strength and size vary with altitude in the convective boundary layer.

    Source: M. J. Allen, "Updraft Model for Development of Autonomous Soaring Uninhabited Air
    Vehicles", AIAA 2006-1510. With s = h/z_i (equation numbers of the paper):

    * outer radius r2 = max(10, 0.102 s^(1/3) (1 - 0.25 s) z_i) (eq. 12): it grows with altitude up
      to h = z_i (r2 = 0.0765 z_i) and shrinks above;
    * r1/r2 = 0.0011 r2 + 0.14, capped at 0.8 (reached at r2 = 600 m);
    * mean updraft w_bar = w* s^(1/3) (1 - 1.1 s) (eq. 11), peak w_peak = 3 w_bar (r2^3 - r2^2 r1) /
      (r2^3 - r1^3) (eq. 15);
    * shape w_s = 1/(1 + (k1 |r/r2 + k3|)^k2) + k4 r/r2 (eq. 16), written as in Allen's reference
      MATLAB implementation (run_model2_3.m, NASA DFRC), where k1 multiplies |r/r2 + k3|;
    * downdraft ring w_D = (pi/6) sin(pi r/r2) for r1 < r < 2 r2, kept only where negative, scaled
      by s_wd = 2.5 (s - 0.5) for 0.5 < s <= 0.9 (eq. 17);
    * optional environmental sink w_e = -A_t w_bar (1 - s_wd) / (A - A_t), A_t = pi r2^2 the
      thermal's area and A the area per thermal, and the updraft stretched to blend into it:
      w = w_2 (1 - w_e/w_peak) + w_e with w_2 = w_peak w_s + w_bar w_D.

    Choices of soarbench, each [C]:

    * Shape constants: ONE row of Allen's Table 1, chosen per thermal by ``shape_r1_r2`` (default
      the 0.25 row) and passed in as parameters, instead of Allen's lookup of the row nearest the
      current r1/r2. The lookup switches the shape at altitudes where r1/r2 crosses a midpoint
      between rows; symbolically that is a jump in w, which gradient-based optimisers cannot handle.
      The 0.25 row is the nearest for the r1/r2 = 0.15 ... 0.31 that the formula gives for
      z_i = 1 ... 2 km at every altitude a glider of this benchmark flies. r1/r2 still enters
      through w_peak.
    * The mean updraft is clipped (smoothly) at 0: above s = 1/1.1 the thermal has ended. Allen's
      formula instead turns the core into sink between s = 0.91 and 1 and cuts the updraft off
      abruptly at s = 1; with the clip, w falls continuously to ~0 above 0.91 z_i and stays there
      (the ramp s_wd is kept at 1 above s = 0.9 rather than dropping to 0, which changes nothing
      there since w_bar is ~0).
    * Every corner is rounded (floors, caps, the ring window, |.|): the widths are module
      constants, small against every scale of the model (e.g. 1 m on the 10 m radius floor,
      0.01 m/s on the updraft clip), so w matches Allen's values away from the corners and is
      C-infinity in position and time. At h <= 0, s is floored at 5e-4 (finite slope of s^(1/3)),
      so the centre at ground level still rises at w_peak ~ 0.2 w* (Allen: 0); by h = 20 m, the
      episode floor, the smoothing no longer matters.
    * The distance to the centre is sqrt(d^2 + (0.1 m)^2), smooth at the centre.
    * The environmental-sink stretch is applied at every radius, not only outside r1 as in Allen's
      code (a jump at r1 otherwise); inside the core it changes w by w_e (1 - w_s), a few mm/s.
    * The sink uses the thermal's own r2 and w_bar (Allen: the mean r_bar and w_bar of all
      thermals, identical for one thermal), and A is given per thermal: A = (test area) / N.
    * Several thermals add (Allen uses only the nearest). The term k4 r/r2 grows without bound: at
      r = 20 r2 it is 1 % of w_peak, so thermals should be spaced so that each is "nearest" in the
      region the glider flies.

    Attributes:
        w_star: convective velocity scale w* (m/s), >= 0 [C default: 3 m/s].
        z_i: convective mixing-layer (boundary-layer) depth (m), > 0 [C default: 1000 m].
        x: centre north at t = 0 (m).
        y: centre east at t = 0 (m).
        drift_north: north velocity of the centre (m/s).
        drift_east: east velocity of the centre (m/s).
        environment_sink: add Allen's environmental sink outside the thermal (default False).
        area_per_thermal: test area divided by the number of thermals (m^2); must exceed the
            thermal's largest cross-section pi * r2_max^2 [C default: 1 km^2].
        shape_r1_r2: row of Allen's Table 1 (one of ``ALLEN_SHAPE_TABLE``) [C default: 0.25].
    """

    kind: ClassVar[str] = "allen_thermal"

    w_star: float = 3.0
    z_i: float = 1000.0
    x: float = 0.0
    y: float = 0.0
    drift_north: float = 0.0
    drift_east: float = 0.0
    environment_sink: bool = False
    area_per_thermal: float = 1.0e6
    shape_r1_r2: float = 0.25

    def __post_init__(self) -> None:
        self.validate()

    def parameters(self) -> tuple[float, ...]:
        k1, k2, k3, k4 = ALLEN_SHAPE_TABLE[float(self.shape_r1_r2)]
        return (float(self.w_star), float(self.z_i), float(self.x), float(self.y),
                float(self.drift_north), float(self.drift_east), float(self.environment_sink),
                float(self.area_per_thermal), k1, k2, k3, k4)

    def parameter_names(self) -> tuple[str, ...]:
        return _ALLEN_FIELDS

    def validate(self) -> None:
        check_real(self.kind, "w_star", self.w_star, "m/s", low=0.0)
        check_real(self.kind, "z_i", self.z_i, "m", low=0.0, low_open=True)
        check_real(self.kind, "x", self.x, "m")
        check_real(self.kind, "y", self.y, "m")
        check_real(self.kind, "drift_north", self.drift_north, "m/s")
        check_real(self.kind, "drift_east", self.drift_east, "m/s")
        if not isinstance(self.environment_sink, bool):
            raise ValueError(f"{self.kind}.environment_sink must be True or False, "
                             f"got {describe(self.environment_sink)}")
        # r2 peaks at h = z_i (0.0765 z_i), plus at most half the rounding width
        largest_area = math.pi * (max(10.0, 0.0765 * float(self.z_i)) + 0.5 * _RADIUS_FLOOR_WIDTH) ** 2
        check_real(self.kind, "area_per_thermal", self.area_per_thermal, "m^2",
                   low=largest_area, low_open=True)
        rows = tuple(ALLEN_SHAPE_TABLE)
        if not (isinstance(self.shape_r1_r2, float | int) and float(self.shape_r1_r2) in rows):
            raise ValueError(f"{self.kind}.shape_r1_r2 must be one of {', '.join(f'{r:g}' for r in rows)} "
                             f"(rows of Allen's Table 1), got {describe(self.shape_r1_r2)}")

    def wind(self, params: Symbolic, position: Symbolic, t: Symbolic) -> Symbolic:
        w_star, z_i, x0, y0, drift_north, drift_east = (params[i] for i in range(6))
        sink_on, area = params[6], params[7]
        k1, k2, k3, k4 = (params[i] for i in range(8, 12))
        p = _allen_vertical_profile(w_star, z_i, position[2])
        r2, ratio, w_bar, w_peak = p["r2"], p["ratio"], p["w_bar"], p["w_peak"]

        north, east = _centre_offset(x0, y0, drift_north, drift_east, position, t)
        rho = ca.sqrt(north**2 + east**2 + _CENTRE_SOFTENING**2) / r2
        shape_base = k1 * ca.sqrt((rho + k3) ** 2 + _SHAPE_SOFTENING**2)
        shape = 1 / (1 + shape_base**k2) + k4 * rho  # > 0 for every row (k4 > 0): no clip needed

        # sin(pi r/r2) is negative only for 1 < r/r2 < 2; clamping r/r2 to [0.5, 2] keeps the core
        # (where Allen requires r > r1) and the far field free of it
        ring = smooth_min(ca.sin(ca.pi * smooth_clip(rho, 0.5, 2.0, _RING_WIDTH)), 0.0, _RING_WIDTH)
        ramp = smooth_clip(2.5 * (p["s"] - 0.5), 0.0, 1.0, _RAMP_WIDTH)
        downdraft = ramp * (ca.pi / 6) * ring

        thermal_area = ca.pi * r2**2
        sink = -sink_on * thermal_area * w_bar * (1 - ramp) / (area - thermal_area)
        # Allen's stretch w2 (1 - w_e/w_peak) + w_e, with w_bar/w_peak = (1 + q + q^2)/3 written out
        # so nothing is divided by w_peak, which is ~0 above the thermal top
        updraft = (w_peak * shape + downdraft * w_bar
                   + sink * (1 - shape - downdraft * (1 + ratio + ratio**2) / 3))
        return ca.vertcat(0, 0, updraft)

    def _profile_at(self, h: float | np.ndarray, output: str) -> np.ndarray:
        altitudes = np.atleast_1d(np.asarray(h, dtype=float))
        batch = _profile_function().map(altitudes.size)
        values = batch(w_star=float(self.w_star), z_i=float(self.z_i), h=altitudes.reshape(1, -1))[output]
        return np.asarray(values, dtype=float).reshape(altitudes.shape)

    def outer_radius(self, h: float | np.ndarray) -> np.ndarray:
        """r2 (m) at altitude(s) ``h`` (m), from the same smoothed expression as :meth:`wind`."""
        return self._profile_at(h, "r2")

    def core_radius(self, h: float | np.ndarray) -> np.ndarray:
        """The outer radius r2 (m) at ``h``: where Allen's updraft ends (:class:`Thermal`)."""
        return self.outer_radius(h)

    def inner_radius(self, h: float | np.ndarray) -> np.ndarray:
        """r1 (m) at altitude(s) ``h`` (m)."""
        return self._profile_at(h, "r1")

    def mean_updraft(self, h: float | np.ndarray) -> np.ndarray:
        """w_bar (m/s) at altitude(s) ``h`` (m), clipped at 0 above the thermal top."""
        return self._profile_at(h, "w_bar")

    def peak_updraft(self, h: float | np.ndarray) -> np.ndarray:
        """w_peak (m/s) at altitude(s) ``h`` (m): the updraft at the centre, before the sink term."""
        return self._profile_at(h, "w_peak")

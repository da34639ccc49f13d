"""Dryden continuous turbulence (MIL-F-8785C, low altitude), as a seeded sum of sinusoids.

The paper tests its agents in "Dryden continuous turbulence", MIL-F-8785C, moderate level, low
altitude (< 1000 ft = 304.8 m), with W20 = 15 m/s at 6.1 m [P]. Its simulation block (forming filters
driven by white noise, in the aircraft's axes) is lost in extraction. soarbench needs gusts that are
a *deterministic function of seed and time*, so that an optimiser, a controller and a re-simulation
all see the same air. Each axis is therefore the spectral-representation sum

    u_g(t) = sum_i a_i cos(omega_i t + phase_i),   a_i^2 / 2 = integral of Phi over bin i,

whose amplitudes, frequencies (rad/s) and phases are drawn in numpy from the seed and handed to the
CasADi expression as parameters (one compiled Function serves every seed). The amplitude uses the
bin's exact integral (closed form) instead of 2 Phi(omega_i) d_omega_i: equal to first order in the
bin width, but wide log bins then still carry exactly their share of sigma^2 [C].

Spectra (one-sided, temporal, per rad/s; Taylor's frozen-turbulence hypothesis at airspeed V):

    Phi_u(omega) = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u omega / V)^2)
    Phi_w(omega) = sigma_w^2 (L_w / (pi V)) (1 + 3 (L_w omega / V)^2) / (1 + (L_w omega / V)^2)^2
    Phi_v        = Phi_w with sigma_v, L_v

Low-altitude scales, h in ft inside the formulas [MIL-F-8785C]: sigma_w = 0.1 W20,
sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4, L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2.

Tags: [P] paper, [I] inferred, [C] soarbench's choice (see ``SPEC.md``).
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
import numbers
from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np

from soarbench.atmosphere._common import check_real, describe
from soarbench.atmosphere.base import AirComponent, Symbolic

FOOT = 0.3048  # m
KNOT = 1852.0 / 3600.0  # m/s

LOW_ALTITUDE_RANGE = (10 * FOOT, 1000 * FOOT)  # m: where MIL-F-8785C's low-altitude model applies

# Highest gust frequency represented (rad/s). Above 5 Hz the glider's attitude loop and rigid-body
# modes (a few rad/s) do not respond, the 6-DOF plant's RK4 step (0.02 s) would start to under-sample
# the gust, and at h = 100 m, V = 10 m/s the spectrum beyond holds < 0.3 % of sigma_w^2 [C].
MAX_GUST_FREQUENCY = 2 * math.pi * 5.0

# Bin edges in normalised frequency x = L omega / V (the Dryden break is at x = 1): log-spaced
# between these two, plus one bin [0, X_LOW] and one [X_HIGH, x_max]. The band holds all but
# ~3 % (u) / ~1.6 % (v, w) of the variance, and those two end bins keep the rest, so that the modes
# carry the whole sigma^2 up to MAX_GUST_FREQUENCY whatever the mode count [C].
_X_LOW = 0.05
_X_HIGH = 50.0

DEFAULT_N_MODES = 32

_SAMPLE_CHUNK = 4096


class TurbulenceIntensity(enum.StrEnum):
    """MIL-F-8785C low-altitude turbulence levels, by the wind speed W20 at 20 ft (6.1 m)."""

    LIGHT = "light"
    MODERATE = "moderate"
    SEVERE = "severe"

    @property
    def w20(self) -> float:
        """W20 in m/s: light 15 kt, moderate 15 m/s [P] (MIL: 30 kt = 15.4 m/s), severe 45 kt."""
        return _W20[self]


_W20 = {
    TurbulenceIntensity.LIGHT: 15 * KNOT,
    TurbulenceIntensity.MODERATE: 15.0,
    TurbulenceIntensity.SEVERE: 45 * KNOT,
}


@dataclass(frozen=True)
class DrydenScales:
    """Standard deviations (m/s) and scale lengths (m) of the three gust components."""

    sigma_u: float
    sigma_v: float
    sigma_w: float
    length_u: float
    length_v: float
    length_w: float

    @property
    def sigmas(self) -> tuple[float, float, float]:
        return (self.sigma_u, self.sigma_v, self.sigma_w)

    @property
    def lengths(self) -> tuple[float, float, float]:
        return (self.length_u, self.length_v, self.length_w)

    def psd(self, omega: float | np.ndarray, airspeed: float) -> np.ndarray:
        """One-sided temporal PSDs (Phi_u, Phi_v, Phi_w) in (m/s)^2 per rad/s, shape (N, 3).

        Args:
            omega: angular frequency (rad/s), >= 0.
            airspeed: V (m/s), the speed at which the frozen field is flown through.
        """
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        columns = []
        for axis, (sigma, length) in enumerate(zip(self.sigmas, self.lengths, strict=True)):
            x = length * omega / airspeed
            if axis == 0:
                columns.append(sigma**2 * 2 * length / (math.pi * airspeed) / (1 + x**2))
            else:
                columns.append(sigma**2 * length / (math.pi * airspeed) * (1 + 3 * x**2) / (1 + x**2) ** 2)
        return np.stack(columns, axis=1)


def dryden_scales(altitude: float, w20: float) -> DrydenScales:
    """MIL-F-8785C low-altitude sigmas and lengths at ``altitude`` (m) for wind speed W20 (m/s).

    Raises:
        ValueError: altitude outside 10 ... 1000 ft, or W20 not > 0.
    """
    check_real("dryden", "reference_altitude", altitude, "m", low=LOW_ALTITUDE_RANGE[0],
               high=LOW_ALTITUDE_RANGE[1])
    check_real("dryden", "w20", w20, "m/s", low=0.0, low_open=True)
    height_ft = altitude / FOOT
    factor = 0.177 + 0.000823 * height_ft
    sigma_w = 0.1 * w20
    sigma_uv = sigma_w / factor**0.4
    # L_w = h and L_u = h / factor^1.2 hold in feet; both are linear in h, so they hold in metres
    length_uv = altitude / factor**1.2
    return DrydenScales(sigma_uv, sigma_uv, sigma_w, length_uv, length_uv, altitude)


def _cumulative_power(x: np.ndarray, transverse: bool) -> np.ndarray:
    """Fraction of sigma^2 below normalised frequency x = L omega / V (closed form of the PSD's integral)."""
    if transverse:
        return (2 * np.arctan(x) - x / (1 + x**2)) / math.pi
    return 2 * np.arctan(x) / math.pi


def _inverse_cumulative(target: np.ndarray, low: np.ndarray, high: np.ndarray,
                        transverse: bool) -> np.ndarray:
    """x in [low, high] with _cumulative_power(x) = target (bisection: the transverse form has no inverse)."""
    if not transverse:
        return np.clip(np.tan(0.5 * math.pi * target), low, high)
    low, high = low.copy(), high.copy()
    for _ in range(80):  # halves the bracket to below one ulp of the widest bin
        middle = 0.5 * (low + high)
        below = _cumulative_power(middle, True) < target
        low = np.where(below, middle, low)
        high = np.where(below, high, middle)
    return 0.5 * (low + high)


def _axis_modes(sigma: float, length: float, airspeed: float, transverse: bool, n_modes: int,
                rng: np.random.Generator) -> np.ndarray:
    """(amplitudes, frequencies, phases) of one axis, shape (3, n_modes)."""
    per_x = airspeed / length  # rad/s per unit of normalised frequency
    x_max = MAX_GUST_FREQUENCY / per_x
    # short scale lengths or fast flight push x_max down; keep the log band below it
    x_high = min(_X_HIGH, x_max / 1.5)
    x_low = min(_X_LOW, x_high / 100)
    edges = np.concatenate(([0.0], np.geomspace(x_low, x_high, n_modes - 1), [x_max]))
    power = _cumulative_power(edges, transverse)
    bin_power = np.diff(power)
    # drawing each mode's frequency from the spectrum restricted to its bin makes the expected
    # spectrum of the realisation exactly Phi, not a staircase of bin averages
    fraction = rng.random(n_modes)
    x = _inverse_cumulative(power[:-1] + fraction * bin_power, edges[:-1], edges[1:], transverse)
    phases = rng.uniform(0.0, 2 * math.pi, n_modes)
    amplitudes = sigma * np.sqrt(2 * bin_power)
    return np.stack((amplitudes, x * per_x, phases))


@dataclass(frozen=True)
class DrydenTurbulence(AirComponent):
    """Seeded Dryden gusts (MIL-F-8785C, low altitude) as a deterministic function of time.

    Sum of ``n_modes`` sinusoids per axis (module docstring). The bins are log-spaced in frequency
    around the Dryden break V/L, between 0.05 and 50 times it, with one extra bin below and one above
    (up to 5 Hz); each bin's mode has the bin's exact power and a frequency drawn from the spectrum
    inside the bin, and a uniform random phase. So the modes carry sigma^2 in full (up to 5 Hz) and
    the expected spectrum over seeds is exactly Dryden's.

    Choices [C]:

    * axes: u along north, v east, w up, fixed to the earth. MIL-F-8785C's u is along the flight
      path and v, w in the aircraft's axes; the paper's body-axis Dryden block is lost, and earth
      axes keep the gusts the same whatever path a controller flies;
    * no mean wind: the paper's "mean wind speed of 15 m/s at 6.1 m" is read as MIL's W20, the
      input that sets the intensity [I]; add a ``MeanWind`` for a steady wind;
    * uniform in space: the same gust at the centre and at both wing tips, so turbulence adds no
      wing-tip updraft difference (no rolling gust);
    * evaluated at a fixed reference altitude (100 m, the paper's start [P]) and airspeed (10 m/s,
      the paper's cruise [P]), not at the glider's current ones: the spectrum would otherwise
      depend on the state and the modes could not be fixed by the seed;
    * n_modes = 32 per axis by default: 30 log bins over three decades is 10 per decade (adjacent
      frequencies ~26 % apart), ~5 modes in every half-decade band. The Welch PSD, averaged over
      8 seeds of 3600 s, then matches Dryden's within 15 % in each half-decade band from 0.3 to 30
      times the break frequency (the test in ``tests/atmosphere``; observed <= 7 % for seeds 0-7 and
      <= 13 % over 48 seeds; 16 modes miss by up to ~20 %, 24 by up to 15 %). The cost is 96
      cosines per wind evaluation: ~2 us in generated C, ~5 us in CasADi's SX interpreter, against
      200 evaluations per simulated second per point in the 6-DOF plant (RK4, 0.02 s). The
      gusts do not depend on position, so the centre and wing-tip evaluations at one time are the
      same sum: a Function built with ``{"cse": True}`` computes it once;
    * moderate W20 = 15 m/s as in the paper [P] (MIL-F-8785C: 30 kt = 15.4 m/s); light and severe
      are MIL's 15 kt and 45 kt.

    Attributes:
        intensity: a :class:`TurbulenceIntensity` (or its name); default moderate [P]. Give either
            this or ``w20``.
        seed: non-negative integer; equal seeds give bit-identical gusts.
        w20: explicit wind speed at 20 ft (m/s), > 0, instead of ``intensity``.
        reference_altitude: h at which sigmas and lengths are evaluated (m), 3.048 ... 304.8.
        reference_airspeed: V of the frozen-field conversion (m/s), 1 ... 100.
        n_modes: sinusoids per axis, 4 ... 1000.
    """

    kind: ClassVar[str] = "dryden"

    intensity: TurbulenceIntensity | str | None = None
    seed: int = 0
    w20: float | None = None
    reference_altitude: float = 100.0
    reference_airspeed: float = 10.0
    n_modes: int = DEFAULT_N_MODES
    # the mirror image (y -> -y) of a realisation flips the sign of its east (v) gust
    mirror_east: bool = False

    def __post_init__(self) -> None:
        if self.intensity is not None and self.w20 is not None:
            raise ValueError("dryden.w20: give intensity or w20, not both "
                             f"(got intensity={describe(str(self.intensity))}, w20={describe(self.w20)})")
        if self.w20 is None:
            names = ", ".join(repr(level.value) for level in TurbulenceIntensity)
            given = TurbulenceIntensity.MODERATE if self.intensity is None else self.intensity
            try:
                level = TurbulenceIntensity(given.lower() if isinstance(given, str) else given)
            except ValueError:
                raise ValueError(f"dryden.intensity must be one of {names} (or give w20 in m/s), "
                                 f"got {describe(self.intensity)}") from None
            object.__setattr__(self, "intensity", level)
        self.validate()

    @property
    def wind_speed_20ft(self) -> float:
        """W20 (m/s) in use: ``w20`` if given, else the intensity's."""
        if self.w20 is not None:
            return float(self.w20)
        return TurbulenceIntensity(self.intensity).w20

    @property
    def scales(self) -> DrydenScales:
        """Sigmas (m/s) and scale lengths (m) at the reference altitude."""
        return dryden_scales(float(self.reference_altitude), self.wind_speed_20ft)

    def psd(self, omega: float | np.ndarray) -> np.ndarray:
        """Theoretical one-sided PSDs (Phi_u, Phi_v, Phi_w), (m/s)^2 per rad/s, shape (N, 3)."""
        return self.scales.psd(omega, float(self.reference_airspeed))

    def validate(self) -> None:
        if self.w20 is not None:
            check_real(self.kind, "w20", self.w20, "m/s", low=0.0, low_open=True)
        for name, low, high in (("seed", 0, None), ("n_modes", 4, 1000)):
            value = getattr(self, name)
            valid = isinstance(value, numbers.Integral) and not isinstance(value, bool)
            if not valid or value < low or (high is not None and value > high):
                allowed = f">= {low}" if high is None else f"in [{low}, {high}]"
                raise ValueError(f"{self.kind}.{name} must be an integer {allowed}, got {describe(value)}")
        check_real(self.kind, "reference_altitude", self.reference_altitude, "m",
                   low=LOW_ALTITUDE_RANGE[0], high=LOW_ALTITUDE_RANGE[1])
        check_real(self.kind, "reference_airspeed", self.reference_airspeed, "m/s", low=1.0, high=100.0)

    @functools.cached_property
    def modes(self) -> np.ndarray:
        """Mode table, shape (3 axes u/v/w, 3 rows amplitude m/s / frequency rad/s / phase rad, n)."""
        scales = self.scales
        rng = np.random.default_rng(int(self.seed))
        table = np.stack([
            _axis_modes(sigma, length, float(self.reference_airspeed), axis > 0, int(self.n_modes), rng)
            for axis, (sigma, length) in enumerate(zip(scales.sigmas, scales.lengths, strict=True))
        ])
        if self.mirror_east:
            table[1, 0, :] = -table[1, 0, :]
        table.setflags(write=False)
        return table

    def mirrored(self) -> DrydenTurbulence:
        """The same realisation seen in the mirror y -> -y: the east gust changes sign."""
        return dataclasses.replace(self, mirror_east=not self.mirror_east)

    def modelled_variance(self) -> np.ndarray:
        """Variance (m/s)^2 per axis carried by the modes, sum a_i^2/2 (= sigma^2 minus > 5 Hz)."""
        return 0.5 * np.sum(self.modes[:, 0, :] ** 2, axis=1)

    def parameters(self) -> tuple[float, ...]:
        return tuple(self.modes.ravel().tolist())

    def parameter_names(self) -> tuple[str, ...]:
        return tuple(f"{axis}_{row}_{i}" for axis in "uvw" for row in ("amplitude", "frequency", "phase")
                     for i in range(int(self.n_modes)))

    def wind(self, params: Symbolic, position: Symbolic, t: Symbolic) -> Symbolic:
        n = int(self.n_modes)
        gusts = []
        for axis in range(3):
            base = 3 * n * axis
            amplitudes = params[base : base + n]
            frequencies = params[base + n : base + 2 * n]
            phases = params[base + 2 * n : base + 3 * n]
            gusts.append(ca.dot(amplitudes, ca.cos(frequencies * t + phases)))
        return ca.vertcat(*gusts)

    def sample(self, times: float | np.ndarray) -> np.ndarray:
        """The same gusts in numpy: (north, east, up) in m/s at each time (s), shape (N, 3)."""
        t = np.atleast_1d(np.asarray(times, dtype=float)).ravel()
        amplitudes, frequencies, phases = self.modes[:, 0, :], self.modes[:, 1, :], self.modes[:, 2, :]
        gusts = np.empty((t.size, 3))
        for start in range(0, t.size, _SAMPLE_CHUNK):  # bounds the (chunk, 3, n) temporary
            chunk = t[start : start + _SAMPLE_CHUNK]
            # the same operation order as wind(): frequency * t, then + phase
            arguments = frequencies[None, :, :] * chunk[:, None, None] + phases[None, :, :]
            gusts[start : start + chunk.size] = np.sum(amplitudes[None, :, :] * np.cos(arguments), axis=2)
        return gusts

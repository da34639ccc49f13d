"""Dryden continuous turbulence (MIL-F-8785C, low altitude) as a frozen, seeded, spatial field.

The paper tests its agents in "Dryden continuous turbulence", MIL-F-8785C, moderate level, low
altitude (< 1000 ft = 304.8 m), with W20 = 15 m/s at 6.1 m [P]; its simulation block is lost in
extraction. MIL-F-8785C defines the gusts as a field frozen in space that the aircraft flies
through (Taylor's hypothesis), with a rolling gust p_g from the span-wise difference of w. soarbench
builds that field as a deterministic function of position and seed [C], so that an optimiser, a
controller and a re-simulation all see the same air, and so that the two wing tips, 1.8 m apart,
feel different gusts (the paper's agents read tau = k (w_L - w_R) in turbulence [P]).

Field [C]: two independent random-Fourier-mode fields, each isotropic and divergence-free, with the
Dryden energy spectrum (k in rad/m, sigma^2 per component):

    E(k) = 8 sigma^2 L^5 k^4 / (pi (1 + L^2 k^2)^3),      integral of E = (3/2) sigma^2.

Along any straight line its longitudinal 1-D spectrum is Dryden's longitudinal form
sigma^2 (2L/pi) / (1 + (L Omega)^2) and its transverse one Dryden's transverse form
sigma^2 (L/pi) (1 + 3 (L Omega)^2) / (1 + (L Omega)^2)^2 (longitudinal correlation exp(-r/L)).
MIL-F-8785C's low-altitude gusts are not isotropic (sigma_u = sigma_v != sigma_w, L_u = L_v != L_w),
hence two fields: field A (sigma_u, L_u) gives the horizontal gust (north, east), field B
(sigma_w, L_w) the vertical one. Each is a sum over modes n of

    g(x) = sum_n a_n e_n cos(k_n . (x - W t) + phi_n),

W = (drift_north, drift_east, 0) the drift of the frozen field (default 0: frozen over the ground).

Low-altitude scales, h in ft inside the formulas [MIL-F-8785C]: sigma_w = 0.1 W20,
sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4, L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2.

Rolling gust [MIL-F-8785C]: Phi_p(Omega) = (sigma_w^2 / L_w) 0.8 (pi L_w / (4 b))^(1/3) / (1 + (4 b Omega / pi)^2);
its integral over Omega in [0, inf) is sigma_p^2 = (pi^2 / 8) (0.8 sigma_w^2 / (L_w b)) (pi L_w / (4 b))^(1/3),
i.e. sigma_p = (pi / (2 sqrt 2)) sigma_w sqrt(0.8 / (L_w b)) (pi L_w / (4 b))^(1/6) (the factor
pi / (2 sqrt 2) = 1.11 is the integral of the first-order span filter; the formula without it is
sometimes quoted). For b = 1.8 m, L_w = 100 m, sigma_w = 1.5 m/s: sigma_p = 0.208 rad/s and
sigma_p b = 0.375 m/s (0.338 without the factor).

Tags: [P] paper, [I] inferred, [C] soarbench's choice (see ``docs/spec.md``).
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

from soarbench.atmosphere._common import check_real, describe, smooth_clip
from soarbench.atmosphere.base import AirComponent, Symbolic

FOOT = 0.3048  # m
KNOT = 1852.0 / 3600.0  # m/s

LOW_ALTITUDE_RANGE = (10 * FOOT, 1000 * FOOT)  # m: where MIL-F-8785C's low-altitude model applies

# Highest wavenumber represented (rad/m): wavelength 2 m, about the 1.8 m span [C]. Both plants must
# integrate what the field holds: at 10 m/s the shortest wave passes in 0.2 s, 10 RK4 sub-steps of the
# 6-DOF (0.02 s) and 4 of the point mass (0.05 s), which also differentiates the wind in space. At
# 2 pi rad/m (1 m) the point mass's sub-step would be half a wavelength and its energy budget (aero +
# updraft + gust work = energy change) would miss by up to 6e-3 J/kg per hold instead of ~1e-4 (the
# 6-DOF by 8e-4), measured with tests/model/test_energy.py's flight. Above pi rad/m lie ~0.5 % of
# sigma_w^2 (L_w = 100 m) and ~0.2 % of sigma_u^2, but ~20 % of the variance of w_L - w_R across the
# 1.8 m span: the field's sigma(w_L - w_R) is 0.310 m/s in expectation, against 0.346 for the
# untruncated Dryden field (3 sigma_w^2 b / L_w for b << L_w) and MIL-F-8785C's sigma_p b = 0.375
# (sigma_w = 1.5 m/s, L_w = 100 m; module docstring) [C].
MAX_WAVENUMBER = math.pi

# Bins are log-spaced in x = L k from this value to L * MAX_WAVENUMBER, the first bin extended down to
# 0: E(k) ~ k^4 at small k, so [0, 0.3] holds 1.6e-4 of the variance (at the defaults field B puts
# ~10.6 bins per decade over 3.0 decades, field A ~8.7 over 3.4) [C]. Along a line the 1-D spectrum
# at L Omega < 0.3 still comes from the oblique modes of higher k.
_X_LOW = 0.3

DEFAULT_N_MODES = 32

# h is clipped to MIL's low-altitude range (10 ... 1000 ft) before it enters sigma_u(h), each corner
# rounded over this width (m) so that the gust stays C-infinity in h (optimisers differentiate it) [C].
_ALTITUDE_CORNER = 2.0

_SAMPLE_CHUNK = 4096

# rows of the parameter table: field A (horizontal gust), field B (vertical gust)
_HORIZONTAL_ROWS = ("wavenumber_north", "wavenumber_east", "wavenumber_up", "phase", "amplitude_north",
                    "amplitude_east")
_VERTICAL_ROWS = ("wavenumber_north", "wavenumber_east", "wavenumber_up", "phase", "amplitude_up")
_TAIL = ("drift_north", "drift_east", "reference_factor")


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

        Along a straight horizontal path flown at ``airspeed``: u along the path (longitudinal form),
        v across it and w vertical (transverse form).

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

    def roll_rate_sigma(self, span: float) -> float:
        """MIL-F-8785C's rolling-gust sigma_p (rad/s) for wing span ``span`` (m): sqrt of Phi_p's integral."""
        variance = (math.pi**2 / 8) * 0.8 * self.sigma_w**2 / (self.length_w * span) \
            * (math.pi * self.length_w / (4 * span)) ** (1 / 3)
        return math.sqrt(variance)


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


def _clipped_factor(altitude: Symbolic) -> Symbolic:
    """0.177 + 0.000823 h (h in ft), h smoothly clipped to 10 ... 1000 ft (CasADi or numpy)."""
    width = _ALTITUDE_CORNER / FOOT
    if isinstance(altitude, (ca.SX, ca.MX, ca.DM)):
        height_ft = smooth_clip(altitude / FOOT, 10.0, 1000.0, width)
    else:  # the same operations in numpy, so that sample() and wind() agree to rounding
        a = np.asarray(altitude, dtype=float) / FOOT
        a = 0.5 * (a + 10.0 + np.sqrt((a - 10.0) ** 2 + width**2))
        height_ft = 0.5 * (a + 1000.0 - np.sqrt((a - 1000.0) ** 2 + width**2))
    return 0.177 + 0.000823 * height_ft


def _energy_fraction(x: np.ndarray) -> np.ndarray:
    """Fraction of integral(E) below normalised wavenumber x = L k (closed form of x^4 / (1 + x^2)^3)."""
    return (2 * np.arctan(x) - 2 * x * (5 * x**2 + 3) / (3 * (1 + x**2) ** 2)) / math.pi


def _inverse_energy_fraction(target: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """x in [low, high] with _energy_fraction(x) = target (bisection)."""
    low, high = low.copy(), high.copy()
    for _ in range(80):  # halves the bracket to below one ulp of the widest bin
        middle = 0.5 * (low + high)
        below = _energy_fraction(middle) < target
        low = np.where(below, middle, low)
        high = np.where(below, high, middle)
    return 0.5 * (low + high)


@dataclass(frozen=True)
class FieldModes:
    """One random-Fourier-mode field: n wave vectors (n, 3) rad/m, phases (n,) rad, amplitudes (n, 3) m/s."""

    wavevectors: np.ndarray
    phases: np.ndarray
    amplitudes: np.ndarray


def _field_modes(sigma: float, length: float, n_modes: int, rng: np.random.Generator,
                 used: slice) -> FieldModes:
    """Modes of one isotropic, divergence-free Dryden field; ``used`` picks the components kept."""
    x_max = MAX_WAVENUMBER * length
    x_low = min(_X_LOW, x_max / 100)
    edges = np.geomspace(x_low, x_max, n_modes + 1)
    edges[0] = 0.0
    power = _energy_fraction(edges)
    bin_power = np.diff(power)
    # |k| drawn from E restricted to its bin: the expected spectrum is E itself, not a staircase
    x = _inverse_energy_fraction(power[:-1] + rng.random(n_modes) * bin_power, edges[:-1], edges[1:])
    # direction uniform on the sphere; e_h horizontal and e_v = d x e_h span the plane normal to d
    cos_polar = rng.uniform(-1.0, 1.0, n_modes)
    azimuth = rng.uniform(0.0, 2 * math.pi, n_modes)
    sin_polar = np.sqrt(1.0 - cos_polar**2)
    direction = np.stack((sin_polar * np.cos(azimuth), sin_polar * np.sin(azimuth), cos_polar), axis=1)
    e_h = np.stack((-np.sin(azimuth), np.cos(azimuth), np.zeros(n_modes)), axis=1)
    e_v = np.stack((-cos_polar * np.cos(azimuth), -cos_polar * np.sin(azimuth), sin_polar), axis=1)
    sign = np.where(rng.random(n_modes) < 0.5, -1.0, 1.0)
    polarisation = (e_h + sign[:, None] * e_v) / math.sqrt(2.0)
    phases = rng.uniform(0.0, 2 * math.pi, n_modes)
    # a_n^2 / 2 = 2 integral of E over the bin = 3 sigma^2 bin_power: the mode's variance summed over
    # the three components; its expected share in each component is 1/3
    amplitudes = sigma * np.sqrt(6.0 * bin_power)[:, None] * polarisation
    # one factor on every amplitude (so they stay normal to k) makes the space-mean square of the
    # components in use, summed, exactly its expectation: count * sigma^2 * power[-1] (the variance
    # below MAX_WAVENUMBER)
    kept = amplitudes[:, used]
    amplitudes *= math.sqrt(kept.shape[1] * sigma**2 * power[-1] / (0.5 * np.sum(kept**2)))
    return FieldModes(x[:, None] / length * direction, phases, amplitudes)


@dataclass(frozen=True)
class DrydenModes:
    """The realisation: field A (horizontal gust) and field B (vertical gust), as drawn and mirrored."""

    horizontal: FieldModes
    vertical: FieldModes


@dataclass(frozen=True)
class DrydenTurbulence(AirComponent):
    """Seeded Dryden gusts (MIL-F-8785C, low altitude) as a frozen field in space.

    Two fields of ``n_modes`` random Fourier modes each (module docstring): field A (sigma_u, L_u)
    gives the north and east gusts, field B (sigma_w, L_w) the vertical one. Each mode: |k| drawn
    from E(k) inside its bin (log-spaced bins in L k from 0.3 to L * pi rad/m, the first bin
    extended to 0, each bin's exact share of E), direction uniform on the sphere, amplitude vector
    normal to k (divergence-free) at 45 degrees between the horizontal normal and the other one with
    a random sign, and a uniform random phase.

    What is exact and what holds in expectation:

    * exact for every seed: the space-mean square of w is sigma_w^2 F_B and that of the horizontal
      gust (north^2 + east^2) is 2 sigma_u^2 F_A, F = the fraction of E below pi rad/m (0.995 and
      0.999 at the defaults): the modes are normalised to it after drawing [C];
    * in expectation over seeds: the variance of each single component (north, east, the
      along-path one) and the 1-D spectra along any line (Dryden's longitudinal form for the
      gust component along the line, transverse for the others), the two-point correlations, and
      sigma(w_L - w_R) across the span. The 45-degree polarisation has the second moments of a
      uniformly random one (E[e e^T | k] = (I - k k^T / k^2) / 2) and fixes the share of a mode's power
      that is vertical or horizontal given its direction, removing one source of scatter;
    * one realisation's spectrum along one line is a set of lines (one per mode): a Welch estimate
      averaged over 16 seeds x 2 headings is within 16 % of Dryden's in half-decade bands, the mean
      square within 3.3 %, sigma(w_L - w_R) within 1 % of its expectation (``tests/atmosphere``).

    Choices [C]:

    * axes fixed to the earth: north, east, up. MIL-F-8785C's u is along the flight path; in an
      isotropic field the component along any path has the longitudinal form, so the earth axes lose
      nothing;
    * no mean wind: the paper's "mean wind speed of 15 m/s at 6.1 m" is read as MIL's W20, the
      input that sets the intensity [I]; add a ``MeanWind`` for a steady wind, and give the field
      ``drift_north``/``drift_east`` (m/s) to carry it with that wind (``drifting()``);
    * the modes are drawn at the scale lengths of ``reference_altitude`` (100 m, the paper's start
      [P]): a frozen field cannot follow L(h) exactly. The gust's intensity does follow the altitude:
      the horizontal gust is multiplied by sigma_u(h) / sigma_u(h_ref) = ((0.177 + 0.000823 h_ref) /
      (0.177 + 0.000823 h))^0.4 (h in ft), h smoothly clipped to MIL's 10 ... 1000 ft (corners rounded
      over 2 m), and sigma_w = 0.1 W20 does not depend on h. Above 1000 ft the intensities stay at
      their 1000 ft values (sigma_u = sigma_v = sigma_w there, continuous; MIL's medium/high-altitude
      model would take them from its exceedance table, with L = 1750 ft);
    * ``reference_airspeed`` only converts the spatial spectra to temporal ones in :meth:`psd`: the
      field itself is spatial, and what a glider sees depends on how it flies through it;
    * the highest wavenumber is pi rad/m, a 2 m wavelength (``MAX_WAVENUMBER``; its comment gives the
      reason, 2 pi would be too fine for the point mass's integrator, and the share above it);
    * n_modes = 32 per field by default: ~10 bins per decade, which keeps the Welch band errors
      within 16 % (24 modes: up to 22 %). The price is 64 cosines per wind evaluation and three
      evaluations (centre and both tips, at different points) per derivative. Measured in one run
      (process CPU time, 2-core machine shared with other jobs, seed 0, moderate): 6-DOF env step
      1.11 ms (bell thermal: 0.36), batched 6-DOF (256) 1,500 sim s/s (thermal: 15,600); point mass
      env step 0.645 ms, batched 4,860 sim s/s. The ``benchmarks/sim_speed.py`` targets are set in a
      thermal;
    * moderate W20 = 15 m/s as in the paper [P] (MIL-F-8785C: 30 kt = 15.4 m/s); light and severe
      are MIL's 15 kt and 45 kt.

    Attributes:
        intensity: a :class:`TurbulenceIntensity` (or its name); default moderate [P]. Give either
            this or ``w20``.
        seed: non-negative integer; equal seeds give bit-identical gusts.
        w20: explicit wind speed at 20 ft (m/s), > 0, instead of ``intensity``.
        reference_altitude: h at which the scale lengths (and sigma_u's reference) are taken (m),
            3.048 ... 304.8.
        reference_airspeed: V of the temporal spectra in :meth:`psd` (m/s), 1 ... 100.
        n_modes: Fourier modes per field (two fields), 4 ... 1000.
        drift_north, drift_east: velocity (m/s) at which the frozen field moves over the ground.
        mirror_east: this is the mirror image (y -> -y) of the realisation drawn from ``seed``.
    """

    kind: ClassVar[str] = "dryden"

    intensity: TurbulenceIntensity | str | None = None
    seed: int = 0
    w20: float | None = None
    reference_altitude: float = 100.0
    reference_airspeed: float = 10.0
    n_modes: int = DEFAULT_N_MODES
    drift_north: float = 0.0
    drift_east: float = 0.0
    # the mirror image (y -> -y) of a realisation: east wavenumbers and the east gust change sign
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
        # not None here: __post_init__ sets the level whenever w20 is None
        return TurbulenceIntensity(self.intensity).w20  # type: ignore[arg-type]

    @property
    def scales(self) -> DrydenScales:
        """Sigmas (m/s) and scale lengths (m) at the reference altitude."""
        return dryden_scales(float(self.reference_altitude), self.wind_speed_20ft)

    def sigmas_at(self, altitude: float | np.ndarray) -> np.ndarray:
        """(sigma_u, sigma_v, sigma_w) in m/s that the field has at ``altitude`` (m), shape (N, 3)."""
        ratio = (_reference_factor(self) / _clipped_factor(np.atleast_1d(altitude))) ** 0.4
        scales = self.scales
        return np.stack((scales.sigma_u * ratio, scales.sigma_v * ratio,
                         np.full_like(ratio, scales.sigma_w)), axis=1)

    def psd(self, omega: float | np.ndarray) -> np.ndarray:
        """Theoretical one-sided PSDs (along-path, cross-path, vertical), (m/s)^2 per rad/s, (N, 3).

        Dryden's, at the reference altitude, flown straight and level at ``reference_airspeed``; the
        field carries them below MAX_WAVENUMBER * V (and slightly less just below it).
        """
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
        for name in ("drift_north", "drift_east"):
            check_real(self.kind, name, getattr(self, name), "m/s")
        if not isinstance(self.mirror_east, bool):
            raise ValueError(f"{self.kind}.mirror_east must be true or false, got {describe(self.mirror_east)}")

    @functools.cached_property
    def modes(self) -> DrydenModes:
        """The realisation's modes (read-only arrays), mirrored if ``mirror_east``."""
        scales = self.scales
        rng = np.random.default_rng(int(self.seed))
        n = int(self.n_modes)
        horizontal = _field_modes(scales.sigma_u, scales.length_u, n, rng, slice(0, 2))
        vertical = _field_modes(scales.sigma_w, scales.length_w, n, rng, slice(2, 3))
        fields = []
        for field in (horizontal, vertical):
            if self.mirror_east:  # g'(x, y, h) = M g(x, -y, h): k_east and the east amplitude flip
                field.wavevectors[:, 1] = -field.wavevectors[:, 1]
                field.amplitudes[:, 1] = -field.amplitudes[:, 1]
            for array in (field.wavevectors, field.phases, field.amplitudes):
                array.setflags(write=False)
            fields.append(field)
        return DrydenModes(*fields)

    def mirrored(self) -> DrydenTurbulence:
        """The same realisation seen in the mirror y -> -y (east gust and east drift change sign)."""
        return dataclasses.replace(self, mirror_east=not self.mirror_east, drift_east=-self.drift_east)

    def modelled_variance(self) -> np.ndarray:
        """Space-mean square (m/s)^2 of (north, east, up) at the reference altitude, 0.5 sum a^2."""
        modes = self.modes
        return np.array([0.5 * np.sum(modes.horizontal.amplitudes[:, 0] ** 2),
                         0.5 * np.sum(modes.horizontal.amplitudes[:, 1] ** 2),
                         0.5 * np.sum(modes.vertical.amplitudes[:, 2] ** 2)])

    def updraft_range(self) -> tuple[float, float]:
        """Bounds (m/s) of the vertical gust anywhere: -+ sum |a_n| over field B (exact for a cosine sum)."""
        bound = float(np.sum(np.abs(self.modes.vertical.amplitudes[:, 2])))
        return -bound, bound

    def parameters(self) -> tuple[float, ...]:
        modes = self.modes
        h, v = modes.horizontal, modes.vertical
        table = np.concatenate([
            h.wavevectors[:, 0], h.wavevectors[:, 1], h.wavevectors[:, 2], h.phases,
            h.amplitudes[:, 0], h.amplitudes[:, 1],
            v.wavevectors[:, 0], v.wavevectors[:, 1], v.wavevectors[:, 2], v.phases, v.amplitudes[:, 2],
            [float(self.drift_north), float(self.drift_east), _reference_factor(self)],
        ])
        return tuple(table.tolist())

    def parameter_names(self) -> tuple[str, ...]:
        n = int(self.n_modes)
        return (tuple(f"horizontal_{row}_{i}" for row in _HORIZONTAL_ROWS for i in range(n))
                + tuple(f"vertical_{row}_{i}" for row in _VERTICAL_ROWS for i in range(n)) + _TAIL)

    def wind(self, params: Symbolic, position: Symbolic, t: Symbolic) -> Symbolic:
        n = int(self.n_modes)

        def row(index: int) -> Symbolic:
            return params[index * n : (index + 1) * n]

        tail = 11 * n
        drift_north, drift_east, reference_factor = params[tail], params[tail + 1], params[tail + 2]
        north = position[0] - drift_north * t
        east = position[1] - drift_east * t
        up = position[2]
        cos_horizontal = ca.cos(row(0) * north + row(1) * east + row(2) * up + row(3))
        cos_vertical = ca.cos(row(6) * north + row(7) * east + row(8) * up + row(9))
        ratio = (reference_factor / _clipped_factor(up)) ** 0.4
        return ca.vertcat(ratio * ca.dot(row(4), cos_horizontal), ratio * ca.dot(row(5), cos_horizontal),
                          ca.dot(row(10), cos_vertical))

    def sample(self, positions: np.ndarray, times: float | np.ndarray = 0.0) -> np.ndarray:
        """The same gusts in numpy: (north, east, up) in m/s at points (N, 3) (m) and times (s).

        Args:
            positions: (x north, y east, h up), shape (3,) or (N, 3).
            times: scalar or shape (N,); broadcast against the points.
        """
        points = np.atleast_2d(np.asarray(positions, dtype=float))
        if points.shape[-1] != 3 or points.ndim != 2:
            raise ValueError(f"positions must have shape (3,) or (N, 3), got {np.shape(positions)}")
        t = np.broadcast_to(np.asarray(times, dtype=float).ravel() if np.ndim(times) else float(times),
                            (points.shape[0],))
        params = np.asarray(self.parameters())
        n = int(self.n_modes)
        rows = params[: 11 * n].reshape(11, n)
        drift_north, drift_east, reference_factor = params[11 * n :]
        gusts = np.empty((points.shape[0], 3))
        for start in range(0, points.shape[0], _SAMPLE_CHUNK):  # bounds the (chunk, n) temporaries
            chunk = slice(start, start + _SAMPLE_CHUNK)
            # the same operation order as wind()
            north = (points[chunk, 0] - drift_north * t[chunk])[:, None]
            east = (points[chunk, 1] - drift_east * t[chunk])[:, None]
            up = points[chunk, 2]
            cos_h = np.cos(rows[0] * north + rows[1] * east + rows[2] * up[:, None] + rows[3])
            cos_v = np.cos(rows[6] * north + rows[7] * east + rows[8] * up[:, None] + rows[9])
            ratio = (reference_factor / _clipped_factor(up)) ** 0.4
            gusts[chunk, 0] = ratio * (cos_h @ rows[4])
            gusts[chunk, 1] = ratio * (cos_h @ rows[5])
            gusts[chunk, 2] = cos_v @ rows[10]
        return gusts


def _reference_factor(turbulence: DrydenTurbulence) -> float:
    """_clipped_factor at the reference altitude, as a float (a parameter of the expression)."""
    return float(_clipped_factor(np.asarray(float(turbulence.reference_altitude))))

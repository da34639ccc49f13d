"""Dryden continuous turbulence (MIL-F-8785C, low altitude) as a frozen, seeded, spatial field.

The paper tests its agents in "Dryden continuous turbulence", MIL-F-8785C, moderate level, low
altitude (< 1000 ft = 304.8 m), with W20 = 15 m/s at 6.1 m [P]; its simulation block is lost in
extraction. MIL-F-8785C defines the gusts as a field frozen in space that the aircraft flies
through (Taylor's hypothesis), with a rolling gust p_g from the span-wise difference of w. soarbench
builds that field as a deterministic function of position and seed [C], so that an optimiser, a
controller and a re-simulation all see the same air, and so that the two wing tips, 1.8 m apart,
feel different gusts (the paper's agents read tau = k (w_L - w_R) in turbulence [P]).

Field [C]: random Fourier modes with the Dryden energy spectrum (k in rad/m, sigma^2 per component),
isotropic and divergence-free in expectation over seeds:

    E(k) = 8 sigma^2 L^5 k^4 / (pi (1 + L^2 k^2)^3),      integral of E = (3/2) sigma^2.

Along any straight line its longitudinal 1-D spectrum is Dryden's longitudinal form
sigma^2 (2L/pi) / (1 + (L Omega)^2) and its transverse one Dryden's transverse form
sigma^2 (L/pi) (1 + 3 (L Omega)^2) / (1 + (L Omega)^2)^2 (longitudinal correlation exp(-r/L)).
MIL-F-8785C's low-altitude gusts are not isotropic (sigma_u = sigma_v != sigma_w, L_u = L_v != L_w),
hence two fields: field A (sigma_u, L_u) gives the horizontal gust (north, east), field B
(sigma_w, L_w) the vertical one. Both are sums over the same n wave vectors k_n, each field with its
own amplitude vectors a_n (normal to k_n) and phases phi_n:

    g(x) = sum_n a_n cos(k_n . (x - W t) + phi_n),

W = (drift_north, drift_east, 0) the drift of the frozen field (default 0: frozen over the ground).

Where the wave vectors lie [C]: in four direction groups, the body diagonals of a cube turned by a
uniformly random rotation (a spherical 2-design: the four unit vectors e_g sum e e^T to (4/3) I).
Within group g the wavenumbers are harmonics, |k| = 4^j kappa_g (j = 0, 1, ...). The n bins are
log-spaced by 4^(1/4) = sqrt 2 from pi / 2^(n/2) to pi rad/m, and group g holds bins g, g + 4,
g + 8, ...: every factor 4 in k holds one mode of each direction. kappa_g is drawn log-uniformly in
bin g, so every harmonic lies log-uniformly in its own bin, and each mode's power is E at its own k
times its log-width (a_n^2 / 2 = 3 sigma^2 x f(x) ln sqrt 2, x = L |k|, f the density of E's
fraction): the expected spectrum is E itself on the bins, not a staircase.

Why harmonics: a mode's phase is an integer multiple m = 4^j of its group's phase
psi_g = kappa_g e_g . (x - W t), so e^{i m psi} follows from e^{i psi} by two complex squarings each
((c - s)(c + s), 2 c s: the magnitude error doubles per squaring, as the argument's rounding error
does in a direct cos(k . x)); a point costs one sine and cosine per group and ~10 flops per mode
instead of a cosine per mode. The wing tips x -+ d shift each phase by m kappa_g e_g . d: by angle
addition the span difference g(x + d) - g(x - d) = -2 sum a_n sin(k_n . x + phi_n) sin(k_n . d) takes
the tip phases' sines from the same squarings, started from a Taylor polynomial of the group's small
base phase (|kappa_g e_g . d| <= pi 2^(2 - n/2) |d|). Both are the field's values to rounding
(measured, severe intensity, points within 3 km: within 9e-13 m/s of the modes' cosine sums, the span
difference within 1.4e-12 m/s of the tips' winds' difference; :meth:`DrydenTurbulence.wind_span`,
:meth:`DrydenTurbulence.wind_and_gradient`).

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
from typing import Any, ClassVar

import casadi as ca
import numpy as np

from soarbench.atmosphere._common import check_real, describe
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

# Direction groups and the ratio of consecutive harmonics in a group (module docstring) [C]. Four
# directions with harmonics 4 apart give bins sqrt 2 apart (6.6 per decade); 20 modes then reach from
# pi / 1024 rad/m (L_u k = 0.81, L_w k = 0.31 at the defaults; below lie 3.9 % of sigma_u^2 and 0.08 %
# of sigma_w^2, given to the modes above by the normalisation) to pi. Measured over 128 seeds in blocks
# of 16 (the statistics of tests/atmosphere/test_dryden.py, 2 headings), against 32 modes per field in
# random directions with the same spectrum (benchmarks/turbulence_speed.py draws that field): worst
# Welch band within 21.6 % of Dryden's (32 random modes: 19.8 %), the blocks' worst 15.4 % on average
# (14.6 %); mean square within 3.6 % (3.3 %), 1.8 % on average (2.0 %); sigma(w_L - w_R) 0.309 ...
# 0.321 m/s (0.298 ... 0.323); seeds 0-15: 10.7 %, 0.9 %, 0.321 m/s. The 6-DOF's centre and span
# difference cost 4 sines and cosines and ~40 flops per wave vector (both fields) per RK4 stage, against
# 192 cosines at the centre and the tips (what that buys: benchmarks/turbulence_speed.py).
DIRECTIONS = 4
HARMONIC_RATIO = 4
BIN_RATIO = HARMONIC_RATIO ** (1 / DIRECTIONS)
# the body diagonals of a cube: four directions that sum e e^T to (4/3) I
_CUBE_DIAGONALS = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, 1.0], [-1.0, 1.0, 1.0], [-1.0, -1.0, 1.0]]) / math.sqrt(3.0)

DEFAULT_N_MODES = 20

# The span phase kappa_g e_g . d of a group is small (|d| = b/2, kappa_g <= pi 2^(2 - n/2)); its sine
# and cosine are a Taylor polynomial where the largest such phase is below this (rad), with as many
# terms as bring the first one left out below 2^-60 of the result; above, the math library's [C].
_TAYLOR_PHASE = 1.0

# h is clipped to MIL's low-altitude range (10 ... 1000 ft) before it enters sigma_u(h), each corner
# rounded over this width (m) so that the gust stays C-infinity in h (optimisers differentiate it) [C].
_ALTITUDE_CORNER = 2.0

_SAMPLE_CHUNK = 4096

# rows of the parameter table: per direction group, then per wave vector (module docstring)
_GROUP_ROWS = ("wavenumber_north", "wavenumber_east", "wavenumber_up", "horizontal_north", "horizontal_east",
               "vertical_up")
_MODE_ROWS = ("horizontal_cos", "horizontal_sin", "vertical_cos", "vertical_sin")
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


def clipped_altitude_factor(altitude: Symbolic) -> Symbolic:
    """0.177 + 0.000823 h (h in ft), h smoothly clipped to 10 ... 1000 ft (CasADi or numpy).

    The low-altitude factor of MIL-F-8785C: sigma_u = sigma_w / factor^0.4, L_u = h / factor^1.2
    (module docstring); ``altitude`` in m."""
    width = _ALTITUDE_CORNER / FOOT
    if isinstance(altitude, (ca.SX, ca.MX, ca.DM)):
        # smooth_clip's operations, each square written (a - b)(b - a) subtracted: CasADi writes x*x as a
        # call of its casadi_sq, which a shared library cannot inline; the values are the same to the bit
        a: Any = altitude / FOOT
        a = 0.5 * (a + 10.0 + ca.sqrt(width**2 - (a - 10.0) * (10.0 - a)))
        height_ft = 0.5 * (a + 1000.0 - ca.sqrt(width**2 - (a - 1000.0) * (1000.0 - a)))
    else:  # the same operations in numpy, so that sample() and wind() agree to rounding
        a = np.asarray(altitude, dtype=float) / FOOT
        a = 0.5 * (a + 10.0 + np.sqrt((a - 10.0) ** 2 + width**2))
        height_ft = 0.5 * (a + 1000.0 - np.sqrt((a - 1000.0) ** 2 + width**2))
    return 0.177 + 0.000823 * height_ft


# the smallest clipped_altitude_factor (h clipped at 10 ft; the rounded corner reaches a little below)
_FACTOR_MIN = 0.177 + 0.000823 * 9.9


def _factor_ratio_terms(max_offset: float) -> int | None:
    """Terms of the binomial series of (1 + e)^-0.4 for the tips' altitude ratio, |e| <= the factor's change
    over ``max_offset`` (m) in height, relative; None where that exceeds 0.1 (then pow)."""
    bound = 0.000823 * max_offset / FOOT / _FACTOR_MIN
    if bound > 0.1:
        return None
    terms, coefficient = 1, 1.0
    while abs(coefficient) * bound**terms > 2.0**-60:
        coefficient *= (-0.4 - terms + 1) / terms
        terms += 1
    return terms


def _tip_ratio(ratio: Symbolic, factor: Symbolic, tip_factor: Symbolic, reference_factor: Symbolic,
               terms: int | None) -> Symbolic:
    """(reference / tip_factor)^0.4 from the centre's ratio: ratio (1 + e)^-0.4, e = tip_factor / factor - 1,
    by its binomial series (``terms`` terms, Horner), or by pow where ``terms`` is None."""
    if terms is None:
        return (reference_factor / tip_factor) ** 0.4
    change = (tip_factor - factor) / factor
    coefficients = [1.0]
    for k in range(1, terms):
        coefficients.append(coefficients[-1] * (-0.4 - k + 1) / k)
    series = coefficients[-1]
    for coefficient in reversed(coefficients[:-1]):
        series = coefficient + change * series
    return ratio * series


def spectrum_energy_fraction(x: np.ndarray) -> np.ndarray:
    """Fraction of integral(E) below normalised wavenumber x = L k (closed form of x^4 / (1 + x^2)^3)."""
    return (2 * np.arctan(x) - 2 * x * (5 * x**2 + 3) / (3 * (1 + x**2) ** 2)) / math.pi


def _energy_density(x: np.ndarray) -> np.ndarray:
    """d(spectrum_energy_fraction)/dx: (16 / (3 pi)) x^4 / (1 + x^2)^3."""
    return 16.0 / (3.0 * math.pi) * x**4 / (1 + x**2) ** 3


def _group_counts(n_modes: int) -> list[int]:
    """Modes in each direction group: group g holds bins g, g + DIRECTIONS, ... below n_modes."""
    return [len(range(g, n_modes, DIRECTIONS)) for g in range(DIRECTIONS)]


def _rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation matrix (QR of a Gaussian matrix, signs fixed; det +1)."""
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


@dataclass(frozen=True)
class FieldModes:
    """One field as a cosine sum: n wave vectors (n, 3) rad/m, phases (n,) rad, amplitudes (n, 3) m/s."""

    wavevectors: np.ndarray
    phases: np.ndarray
    amplitudes: np.ndarray


@dataclass(frozen=True)
class DrydenModes:
    """The realisation: field A (horizontal gust) and field B (vertical gust), as drawn and mirrored.

    Both fields share their wave vectors; the modes are in group order (group 0's harmonics first).
    """

    horizontal: FieldModes
    vertical: FieldModes


@dataclass(frozen=True)
class _Layout:
    """The realisation as the evaluation reads it: per group the base wave vector (G, 3) rad/m and the
    unit polarisations of the two fields (G, 3); per mode (group order) amplitudes (m/s) and phases (rad)."""

    base: np.ndarray
    horizontal_polarisation: np.ndarray
    vertical_polarisation: np.ndarray
    horizontal_amplitude: np.ndarray
    horizontal_phase: np.ndarray
    vertical_amplitude: np.ndarray
    vertical_phase: np.ndarray


def _draw_layout(scales: DrydenScales, n_modes: int, rng: np.random.Generator) -> _Layout:
    """Wave vectors, polarisations, amplitudes and phases of one realisation (module docstring)."""
    groups = np.arange(n_modes) % DIRECTIONS
    harmonics = np.arange(n_modes) // DIRECTIONS
    edges = MAX_WAVENUMBER * BIN_RATIO ** (np.arange(DIRECTIONS + 1) - n_modes)  # bins 0 ... G of group bases
    axes = _CUBE_DIAGONALS @ _rotation(rng).T
    kappa = edges[:-1] * BIN_RATIO ** rng.random(DIRECTIONS)  # log-uniform in each group's base bin
    wavenumber = kappa[groups] * float(HARMONIC_RATIO) ** harmonics
    # the horizontal normal e_h and e_v = e x e_h span the plane normal to each direction e
    cos_polar = axes[:, 2]
    sin_polar = np.sqrt(np.maximum(0.0, 1.0 - cos_polar**2))
    azimuth = np.arctan2(axes[:, 1], axes[:, 0])
    e_h = np.stack((-np.sin(azimuth), np.cos(azimuth), np.zeros(DIRECTIONS)), axis=1)
    e_v = np.stack((-cos_polar * np.cos(azimuth), -cos_polar * np.sin(azimuth), sin_polar), axis=1)
    fields = []
    for sigma, length, used in ((scales.sigma_u, scales.length_u, slice(0, 2)),
                                (scales.sigma_w, scales.length_w, slice(2, 3))):
        # polarisation at 45 degrees between e_h and e_v with a random sign: E[p p^T | e] = (I - e e^T) / 2,
        # the second moments of a uniformly random one, and a fixed vertical share given the direction
        sign = np.where(rng.random(DIRECTIONS) < 0.5, -1.0, 1.0)
        polarisation = (e_h + sign[:, None] * e_v) / math.sqrt(2.0)
        phases = rng.uniform(0.0, 2 * math.pi, n_modes)
        x = length * wavenumber
        # a^2 / 2 = 3 sigma^2 x f(x) ln(BIN_RATIO): E at the mode's own k times its bin's log-width, a mode's
        # power summed over the three components (its expected share in each is 1/3)
        amplitude = sigma * np.sqrt(6.0 * x * _energy_density(x) * math.log(BIN_RATIO))
        # one factor on every amplitude makes the space-mean square of the components in use, summed,
        # exactly count * sigma^2 * F(pi L): the variance below MAX_WAVENUMBER
        kept = amplitude[:, None] * polarisation[groups][:, used]
        target = kept.shape[1] * sigma**2 * float(spectrum_energy_fraction(np.array(MAX_WAVENUMBER * length)))
        amplitude = amplitude * math.sqrt(target / (0.5 * np.sum(kept**2)))
        fields.append((polarisation, amplitude, phases))
    order = np.lexsort((harmonics, groups))  # group order: the evaluation runs each group's harmonics in turn
    (h_pol, h_amp, h_phase), (v_pol, v_amp, v_phase) = fields
    return _Layout(kappa[:, None] * axes, h_pol, v_pol, h_amp[order], h_phase[order], v_amp[order], v_phase[order])


def _square(c: Any, s: Any) -> tuple[Any, Any]:
    """(cos 2a, sin 2a) from (cos a, sin a): the complex square; (c - s)(c + s) rather than c*c - s*s,
    which CasADi writes as calls of its casadi_sq."""
    return (c - s) * (c + s), (2 * c) * s


def _harmonic(c: Any, s: Any) -> tuple[Any, Any]:
    """(cos 4a, sin 4a) from (cos a, sin a)."""
    return _square(*_square(c, s))


def _taylor_terms(bound: float) -> int | None:
    """Terms of the span phase's Taylor sine and cosine for |phase| <= bound; None: use the math library."""
    if bound > _TAYLOR_PHASE:
        return None
    terms = 1
    while bound ** (2 * terms) / math.factorial(2 * terms) > 2.0**-60:
        terms += 1
    return terms


def _taylor_sincos(phase: Any, terms: int) -> tuple[Any, Any]:
    """(cos, sin) of a small phase: their Taylor series to ``terms`` terms, nested (Horner in phase^2)."""
    square = (2 * phase) * phase * 0.5
    cos = sin = 1
    for k in range(terms - 1, 0, -1):
        cos = 1 - square * (1.0 / ((2 * k - 1) * (2 * k))) * cos
        sin = 1 - square * (1.0 / ((2 * k) * (2 * k + 1))) * sin
    return cos, phase * sin


def _group_rows(table: Any, row: int) -> list[Any]:
    return [table[row * DIRECTIONS + g] for g in range(DIRECTIONS)]


def _harmonic_sums(c: Any, s: Any, coefficients: list[tuple[Any, Any, Any, Any]], span: tuple[Any, Any] | None,
                   gradient: bool) -> dict[str, Any]:
    """One group's sums over its harmonics, from its phase's (cos, sin) and, with ``span``, its span phase's.

    ``coefficients``: per harmonic (a cos phi, a sin phi) of the horizontal and of the vertical field.
    Returns the sums of a cos(m psi + phi) (``horizontal``, ``vertical``); with ``span`` the sums of
    a sin(m psi + phi) sin(m u) (``horizontal_difference``, ``vertical_difference``) and of
    a cos(m psi + phi) cos(m u) (``horizontal_tips``); with ``gradient`` those of m a sin(m psi + phi)
    (``horizontal_rate``, ``vertical_rate``).
    """
    sums: dict[str, Any] = dict.fromkeys(("horizontal", "vertical", "horizontal_difference", "vertical_difference",
                                          "horizontal_tips", "horizontal_rate", "vertical_rate"), 0)
    for j, (h_cos, h_sin, v_cos, v_sin) in enumerate(coefficients):
        if j:
            c, s = _harmonic(c, s)
            if span is not None:
                span = _harmonic(*span)
        # a cos(m psi + phi) = (a cos phi) cos(m psi) - (a sin phi) sin(m psi)
        h_re, v_re = h_cos * c - h_sin * s, v_cos * c - v_sin * s
        sums["horizontal"] = sums["horizontal"] + h_re
        sums["vertical"] = sums["vertical"] + v_re
        if span is None and not gradient:
            continue
        h_im, v_im = h_cos * s + h_sin * c, v_cos * s + v_sin * c
        if span is not None:  # cos(t + u) - cos(t - u) = -2 sin t sin u; cos(t + u) + cos(t - u) = 2 cos t cos u
            sums["horizontal_difference"] = sums["horizontal_difference"] + h_im * span[1]
            sums["vertical_difference"] = sums["vertical_difference"] + v_im * span[1]
            sums["horizontal_tips"] = sums["horizontal_tips"] + h_re * span[0]
        if gradient:
            order = float(HARMONIC_RATIO**j)
            sums["horizontal_rate"] = sums["horizontal_rate"] + order * h_im
            sums["vertical_rate"] = sums["vertical_rate"] + order * v_im
    return sums


def _mode_sums(table: Any, north: Any, east: Any, up: Any, n_modes: int, cos: Any, sin: Any,
               offset: Any = None, terms: int | None = None, gradient: bool = False) -> dict[str, Any]:
    """The mode sums of both fields at (north, east, up) (m, drift removed): CasADi or numpy alike.

    ``table`` holds the field's group and mode rows (:meth:`DrydenTurbulence.parameters` without its
    tail). Returns ``horizontal`` (the north and east sums, before the altitude ratio) and ``vertical``;
    with ``offset`` (the vector d, m) also the span differences M(x + d) - M(x - d) (``horizontal_difference``,
    ``vertical_difference``) and the horizontal tips' sum M(x + d) + M(x - d) (``horizontal_tips``), by angle
    addition, the span phases' sines and cosines a Taylor polynomial of ``terms`` terms (None: the math
    library's); with ``gradient`` the derivatives by (north, east, up) (``horizontal_gradient``, 2 rows of 3,
    and ``vertical_gradient``).
    """
    base = [_group_rows(table, r) for r in range(3)]
    polarisation = [_group_rows(table, 3), _group_rows(table, 4), _group_rows(table, 5)]  # north, east of A; up of B
    first = len(_GROUP_ROWS) * DIRECTIONS
    rows = [[table[first + r * n_modes + i] for i in range(n_modes)] for r in range(len(_MODE_ROWS))]
    out: dict[str, Any] = {"sums": [0, 0, 0], "difference": [0, 0, 0], "tips": [0, 0],
                           "gradient": [[0, 0, 0] for _ in range(3)]}
    mode = 0
    for g, count in enumerate(_group_counts(n_modes)):
        if count == 0:
            continue
        phase = base[0][g] * north + base[1][g] * east + base[2][g] * up
        span = None
        if offset is not None:
            span_phase = base[0][g] * offset[0] + base[1][g] * offset[1] + base[2][g] * offset[2]
            span = (cos(span_phase), sin(span_phase)) if terms is None else _taylor_sincos(span_phase, terms)
        coefficients = [tuple(row[i] for row in rows) for i in range(mode, mode + count)]
        sums = _harmonic_sums(cos(phase), sin(phase), coefficients, span, gradient)
        mode += count
        for axis, field in enumerate(("horizontal", "horizontal", "vertical")):
            p = polarisation[axis][g]
            out["sums"][axis] = out["sums"][axis] + p * sums[field]
            if span is not None:
                out["difference"][axis] = out["difference"][axis] - p * sums[f"{field}_difference"]
                if axis < 2:
                    out["tips"][axis] = out["tips"][axis] + p * sums["horizontal_tips"]
            if gradient:
                rate = p * sums[f"{field}_rate"]
                out["gradient"][axis] = [out["gradient"][axis][k] - rate * base[k][g] for k in range(3)]
    result = {"horizontal": out["sums"][:2], "vertical": out["sums"][2]}
    if offset is not None:
        result.update(horizontal_difference=[2 * d for d in out["difference"][:2]],
                      vertical_difference=2 * out["difference"][2], horizontal_tips=[2 * m for m in out["tips"]])
    if gradient:
        result.update(horizontal_gradient=out["gradient"][:2], vertical_gradient=out["gradient"][2])
    return result


def _table_size(n_modes: int) -> int:
    return len(_GROUP_ROWS) * DIRECTIONS + len(_MODE_ROWS) * n_modes


@functools.cache
def _span_function(n_modes: int, terms: int | None) -> ca.Function:
    """``(table, point, offset) -> (centre, difference, tips)``: the mode sums at a point and across its span,
    one called Function (never inlined: the code exists once, however many RK4 stages call it)."""
    table, point, offset = ca.SX.sym("table", _table_size(n_modes)), ca.SX.sym("point", 3), ca.SX.sym("offset", 3)
    sums = _mode_sums(table, point[0], point[1], point[2], n_modes, ca.cos, ca.sin, offset=offset, terms=terms)
    outputs = [ca.vertcat(*sums["horizontal"], sums["vertical"]),
               ca.vertcat(*sums["horizontal_difference"], sums["vertical_difference"]),
               ca.vertcat(*sums["horizontal_tips"])]
    return ca.Function(f"dryden_span_{n_modes}", [table, point, offset], outputs,
                       ["table", "point", "offset"], ["centre", "difference", "tips"],
                       {"never_inline": True, "cse": True})


@functools.cache
def _gradient_function(n_modes: int) -> ca.Function:
    """``(table, point) -> (centre, gradient)``: the mode sums and their derivatives by position (3 x 3)."""
    table, point = ca.SX.sym("table", _table_size(n_modes)), ca.SX.sym("point", 3)
    sums = _mode_sums(table, point[0], point[1], point[2], n_modes, ca.cos, ca.sin, gradient=True)
    gradient = ca.vertcat(*[ca.horzcat(*row) for row in (*sums["horizontal_gradient"], sums["vertical_gradient"])])
    return ca.Function(f"dryden_gradient_{n_modes}", [table, point],
                       [ca.vertcat(*sums["horizontal"], sums["vertical"]), gradient],
                       ["table", "point"], ["centre", "gradient"], {"never_inline": True, "cse": True})


@dataclass(frozen=True)
class DrydenTurbulence(AirComponent):
    """Seeded Dryden gusts (MIL-F-8785C, low altitude) as a frozen field in space.

    Two fields over the same ``n_modes`` wave vectors (module docstring): field A (sigma_u, L_u) gives
    the north and east gusts, field B (sigma_w, L_w) the vertical one. The wave vectors lie in four
    direction groups (a randomly turned cube's body diagonals) with harmonic wavenumbers 4^j kappa_g,
    each mode log-uniform in its bin (bins sqrt 2 apart, from pi / 2^(n/2) to pi rad/m) with E's power
    at its k; each field's amplitude vectors are normal to k (divergence-free) at 45 degrees between
    the horizontal normal and the other one, with a random sign per group and field, and each mode has
    a uniform random phase per field.

    What is exact and what holds in expectation:

    * exact for every seed: the space-mean square of w is sigma_w^2 F_B and that of the horizontal
      gust (north^2 + east^2) is 2 sigma_u^2 F_A, F = the fraction of E below pi rad/m (0.995 and
      0.999 at the defaults): the modes are normalised to it after drawing [C];
    * in expectation over seeds: the variance of each single component (north, east, the
      along-path one) and the 1-D spectra along any line (Dryden's longitudinal form for the
      gust component along the line, transverse for the others), the two-point correlations, and
      sigma(w_L - w_R) across the span, on the bins (below pi / 2^(n/2) rad/m there is no mode; its
      share of the variance, 3.9 % of sigma_u^2 and 0.08 % of sigma_w^2 at the defaults, is spread over
      the others by the normalisation). The 45-degree polarisation has the second moments of a
      uniformly random one (E[e e^T | k] = (I - k k^T / k^2) / 2) and fixes the share of a mode's power
      that is vertical or horizontal given its direction, removing one source of scatter;
    * one realisation's spectrum along one line is a set of lines (one per mode): a Welch estimate
      averaged over seeds 0-15 x 2 headings is within 11 % of Dryden's in half-decade bands, the mean
      square within 0.9 %, sigma(w_L - w_R) within 3.6 % of its expectation (``tests/atmosphere``;
      other blocks of 16 seeds: ``DIRECTIONS``).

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
    * n_modes = 20 wave vectors by default, 6.6 per decade in four directions (``DIRECTIONS`` gives the
      statistics against 32 random modes per field). The plants evaluate it through :meth:`wind_span`
      (6-DOF: centre and span difference) and :meth:`wind_and_gradient` (point mass: centre and its
      gradient), one called Function each per RK4 stage;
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
        n_modes: wave vectors (Fourier modes per field, two fields), 4 ... 1000.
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
        ratio = (_reference_factor(self) / clipped_altitude_factor(np.atleast_1d(altitude))) ** 0.4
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
    def _layout(self) -> _Layout:
        """The realisation drawn from ``seed``, mirrored if ``mirror_east`` (read-only arrays)."""
        layout = _draw_layout(self.scales, int(self.n_modes), np.random.default_rng(int(self.seed)))
        if self.mirror_east:  # g'(x, y, h) = M g(x, -y, h): k_east and the east amplitudes flip
            for array in (layout.base, layout.horizontal_polarisation, layout.vertical_polarisation):
                array[:, 1] = -array[:, 1]
        for field in dataclasses.fields(layout):
            getattr(layout, field.name).setflags(write=False)
        return layout

    @functools.cached_property
    def modes(self) -> DrydenModes:
        """The realisation as two cosine sums (read-only arrays), mirrored if ``mirror_east``."""
        layout = self._layout
        groups = np.repeat(np.arange(DIRECTIONS), _group_counts(int(self.n_modes)))
        harmonics = np.concatenate([np.arange(count) for count in _group_counts(int(self.n_modes))])
        wavevectors = layout.base[groups] * (float(HARMONIC_RATIO) ** harmonics)[:, None]
        fields = []
        for polarisation, amplitude, phase in (
                (layout.horizontal_polarisation, layout.horizontal_amplitude, layout.horizontal_phase),
                (layout.vertical_polarisation, layout.vertical_amplitude, layout.vertical_phase)):
            field = FieldModes(wavevectors.copy(), phase.copy(), amplitude[:, None] * polarisation[groups])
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
        layout = self._layout
        table = np.concatenate([
            layout.base[:, 0], layout.base[:, 1], layout.base[:, 2],
            layout.horizontal_polarisation[:, 0], layout.horizontal_polarisation[:, 1],
            layout.vertical_polarisation[:, 2],
            layout.horizontal_amplitude * np.cos(layout.horizontal_phase),
            layout.horizontal_amplitude * np.sin(layout.horizontal_phase),
            layout.vertical_amplitude * np.cos(layout.vertical_phase),
            layout.vertical_amplitude * np.sin(layout.vertical_phase),
            [float(self.drift_north), float(self.drift_east), _reference_factor(self)],
        ])
        return tuple(table.tolist())

    def parameter_names(self) -> tuple[str, ...]:
        n = int(self.n_modes)
        return (tuple(f"group_{row}_{g}" for row in _GROUP_ROWS for g in range(DIRECTIONS))
                + tuple(f"mode_{row}_{i}" for row in _MODE_ROWS for i in range(n)) + _TAIL)

    def _unpack(self, params: Symbolic, position: Symbolic, t: Symbolic) -> tuple[Any, ...]:
        """(table, the drift-free point (north, east, up), reference factor) from the parameter column."""
        size = _table_size(int(self.n_modes))
        drift_north, drift_east, reference_factor = params[size], params[size + 1], params[size + 2]
        return (params[:size], position[0] - drift_north * t, position[1] - drift_east * t, position[2],
                reference_factor)

    def wind(self, params: Symbolic, position: Symbolic, t: Symbolic) -> Symbolic:
        table, north, east, up, reference_factor = self._unpack(params, position, t)
        sums = _mode_sums(table, north, east, up, int(self.n_modes), ca.cos, ca.sin)
        ratio = (reference_factor / clipped_altitude_factor(up)) ** 0.4
        return ca.vertcat(ratio * sums["horizontal"][0], ratio * sums["horizontal"][1], sums["vertical"])

    def wind_span(self, params: Symbolic, position: Symbolic, offset: Symbolic, t: Symbolic,
                  max_offset: float) -> tuple[Symbolic, Symbolic, Symbolic, Symbolic]:
        """The wind at ``position``, at ``position -+ offset`` and their difference (right - left), the
        difference by angle addition from the centre's phases (module docstring): one called Function.

        The horizontal gust's altitude ratio r(h) differs between the tips: with M the mode sums,
        r_R M_R - r_L M_L = (r_R + r_L)/2 (M_R - M_L) + (r_R - r_L)/2 (M_R + M_L); the tips' r from the
        centre's by the binomial series of (f(h) / f(h -+ d_h))^0.4 (``_tip_ratio``; pow where
        ``max_offset`` exceeds 6.9 m).
        """
        n = int(self.n_modes)
        table, north, east, up, reference_factor = self._unpack(params, position, t)
        bound = max_offset * MAX_WAVENUMBER * BIN_RATIO ** (min(DIRECTIONS, n) - n)  # |kappa_g e_g . d| <= it
        centre_sums, difference_sums, tips = _span_function(n, _taylor_terms(bound))(
            table, ca.vertcat(north, east, up), offset)
        factor = clipped_altitude_factor(up)
        ratio = (reference_factor / factor) ** 0.4
        centre = ca.vertcat(ratio * centre_sums[0], ratio * centre_sums[1], centre_sums[2])
        terms = _factor_ratio_terms(max_offset)
        left_ratio = _tip_ratio(ratio, factor, clipped_altitude_factor(up - offset[2]), reference_factor, terms)
        right_ratio = _tip_ratio(ratio, factor, clipped_altitude_factor(up + offset[2]), reference_factor, terms)
        mean, half = (right_ratio + left_ratio) / 2, (right_ratio - left_ratio) / 2
        difference = ca.vertcat(mean * difference_sums[0] + half * tips[0],
                                mean * difference_sums[1] + half * tips[1], difference_sums[2])
        left = self.wind(params, position - offset, t)
        right = self.wind(params, position + offset, t)
        return centre, left, right, difference

    def wind_and_gradient(self, params: Symbolic, position: Symbolic,
                          t: Symbolic) -> tuple[Symbolic, Symbolic, Symbolic]:
        """The wind, its derivatives by position (3 x 3, 1/s) and by time (3, m/s^2) at a symbolic ``position``,
        the gradient from the modes' own (one called Function), not by differentiating the wind's expression."""
        table, north, east, up, reference_factor = self._unpack(params, position, t)
        centre_sums, gradient = _gradient_function(int(self.n_modes))(table, ca.vertcat(north, east, up))
        factor = clipped_altitude_factor(up)
        ratio = (reference_factor / factor) ** 0.4
        # d ratio / dh = -0.4 ratio f'(h) / f(h): from the ratio, not a second pow
        ratio_rate = -0.4 * ratio * ca.jacobian(factor, up) / factor
        wind = ca.vertcat(ratio * centre_sums[0], ratio * centre_sums[1], centre_sums[2])
        rows = [ratio * gradient[axis, :] + ca.horzcat(0, 0, ratio_rate * centre_sums[axis]) for axis in range(2)]
        jacobian = ca.vertcat(*rows, gradient[2, :])
        drift_north, drift_east = params[_table_size(int(self.n_modes))], params[_table_size(int(self.n_modes)) + 1]
        return wind, jacobian, -(jacobian[:, 0] * drift_north + jacobian[:, 1] * drift_east)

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
        size = _table_size(int(self.n_modes))
        table = params[:size]
        drift_north, drift_east, reference_factor = params[size:]
        gusts = np.empty((points.shape[0], 3))
        for start in range(0, points.shape[0], _SAMPLE_CHUNK):  # bounds the temporaries
            chunk = slice(start, start + _SAMPLE_CHUNK)
            # the same operations in the same order as wind()
            north = points[chunk, 0] - drift_north * t[chunk]
            east = points[chunk, 1] - drift_east * t[chunk]
            up = points[chunk, 2]
            sums = _mode_sums(table, north, east, up, int(self.n_modes), np.cos, np.sin)
            ratio = (reference_factor / clipped_altitude_factor(up)) ** 0.4
            gusts[chunk, 0] = ratio * sums["horizontal"][0]
            gusts[chunk, 1] = ratio * sums["horizontal"][1]
            gusts[chunk, 2] = sums["vertical"]
        return gusts


def _reference_factor(turbulence: DrydenTurbulence) -> float:
    """clipped_altitude_factor at the reference altitude, as a float (a parameter of the expression)."""
    return float(clipped_altitude_factor(np.asarray(float(turbulence.reference_altitude))))

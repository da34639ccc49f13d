"""Dryden turbulence: MIL-F-8785C scales, the frozen spatial field's variance, spectra and rolling
gust, determinism, mirror, drift, altitude, numpy/CasADi agreement."""

import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import welch
from scipy.stats import kurtosis

from soarbench.atmosphere import Air, DrydenTurbulence, TurbulenceIntensity, dryden_scales
from soarbench.atmosphere.dryden import MAX_WAVENUMBER

FOOT = 0.3048
AIRSPEED = 10.0  # m/s: the straight paths are read as flown at this speed
SPACING = 1.0  # m between samples along a path (Nyquist pi rad/m, far above the bands tested)
PATH_LENGTH = 36_000.0  # m (an hour at 10 m/s)
SEEDS = range(16)
HEADINGS = (0.0, math.pi / 2)  # north and east paths: the field is isotropic, the axes are not special
SPAN = 1.8  # m, the paper's glider


def mil_low_altitude(h_m, w20):
    """MIL-F-8785C low-altitude sigmas and lengths, in feet inside, written independently."""
    h = h_m / FOOT
    sigma_w = 0.1 * w20
    sigma_u = sigma_w / (0.177 + 0.000823 * h) ** 0.4
    length_u_ft = h / (0.177 + 0.000823 * h) ** 1.2
    return (sigma_u, sigma_u, sigma_w), (length_u_ft * FOOT, length_u_ft * FOOT, h * FOOT)


def dryden_phi(omega, sigma, length, airspeed, longitudinal):
    """One-sided temporal Dryden PSD per rad/s."""
    x = length * omega / airspeed
    if longitudinal:
        return sigma**2 * 2 * length / (math.pi * airspeed) / (1 + x**2)
    return sigma**2 * length / (math.pi * airspeed) * (1 + 3 * x**2) / (1 + x**2) ** 2


def path_axes(heading):
    along = np.array([math.cos(heading), math.sin(heading), 0.0])
    across = np.array([-along[1], along[0], 0.0])
    return along, across


def straight_path(heading, length=PATH_LENGTH, start=(123.0, -456.0, 100.0)):
    along, _ = path_axes(heading)
    distance = np.arange(0.0, length, SPACING)
    return np.asarray(start) + distance[:, None] * along


@pytest.fixture(scope="module")
def paths():
    """(along-path, cross-path, up) gusts on a north and an east path for each seed, shape (N, 3)."""
    records = []
    for seed in SEEDS:
        turbulence = DrydenTurbulence(seed=seed)
        for heading in HEADINGS:
            along, across = path_axes(heading)
            gusts = turbulence.sample(straight_path(heading))
            records.append(np.column_stack((gusts[:, :2] @ along[:2], gusts[:, :2] @ across[:2], gusts[:, 2])))
    return records


@pytest.mark.parametrize("altitude", [10.0, 100.0, 250.0])
def test_scales_are_mil_f_8785c(altitude):
    scales = dryden_scales(altitude, 15.0)
    sigmas, lengths = mil_low_altitude(altitude, 15.0)
    np.testing.assert_allclose(scales.sigmas, sigmas, rtol=1e-12)
    np.testing.assert_allclose(scales.lengths, lengths, rtol=1e-12)


def test_low_altitude_model_becomes_isotropic_at_1000_ft():
    scales = dryden_scales(1000 * FOOT, 15.0)
    assert scales.sigma_u == pytest.approx(scales.sigma_w, rel=1e-12)
    assert scales.length_u == pytest.approx(scales.length_w, rel=1e-12)
    assert scales.length_w == pytest.approx(1000 * FOOT)


def test_intensity_levels():
    assert DrydenTurbulence().scales.sigma_w == pytest.approx(1.5)  # paper: W20 = 15 m/s [P]
    light = DrydenTurbulence(intensity=TurbulenceIntensity.LIGHT).scales
    severe = DrydenTurbulence(intensity="severe").scales
    assert light.sigma_w == pytest.approx(0.1 * 15 * 1852 / 3600)
    assert severe.sigma_u / light.sigma_u == pytest.approx(3.0)
    assert DrydenTurbulence(w20=7.0).scales.sigma_w == pytest.approx(0.7)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_psd_integrates_to_sigma_squared(axis):
    turbulence = DrydenTurbulence()
    sigma = turbulence.scales.sigmas[axis]
    total, _ = quad(lambda omega: turbulence.psd(omega)[0, axis], 0.0, np.inf, limit=200)
    assert total == pytest.approx(sigma**2, rel=1e-6)
    omega = np.geomspace(1e-3, 30.0, 50)
    length = turbulence.scales.lengths[axis]
    np.testing.assert_allclose(turbulence.psd(omega)[:, axis],
                               dryden_phi(omega, sigma, length, 10.0, axis == 0), rtol=1e-12)


def test_roll_rate_sigma_is_the_integral_of_mil_rolling_gust_spectrum():
    scales = DrydenTurbulence().scales  # sigma_w = 1.5 m/s, L_w = 100 m
    length_w, sigma_w = scales.length_w, scales.sigma_w

    def phi_p(spatial_frequency):  # MIL-F-8785C, per rad/m
        return (sigma_w**2 / length_w * 0.8 * (math.pi * length_w / (4 * SPAN)) ** (1 / 3)
                / (1 + (4 * SPAN * spatial_frequency / math.pi) ** 2))

    variance, _ = quad(phi_p, 0.0, np.inf)
    assert scales.roll_rate_sigma(SPAN) == pytest.approx(math.sqrt(variance), rel=1e-9)
    assert scales.roll_rate_sigma(SPAN) == pytest.approx(0.208, abs=0.001)  # the module docstring's example


def test_modes_carry_the_variance_below_the_highest_wavenumber():
    # the space-mean square of w, and of the horizontal gust (north^2 + east^2), is exact for every seed
    for seed in (0, 1, 17):
        turbulence = DrydenTurbulence(seed=seed)
        sigma_u, _, sigma_w = turbulence.scales.sigmas
        variance = turbulence.modelled_variance()
        assert 0.99 * sigma_w**2 < variance[2] < sigma_w**2
        assert 0.99 * 2 * sigma_u**2 < variance[0] + variance[1] < 2 * sigma_u**2
        for field in (turbulence.modes.horizontal, turbulence.modes.vertical):
            assert np.all(np.linalg.norm(field.wavevectors, axis=1) <= MAX_WAVENUMBER)
            # divergence-free: each amplitude vector is normal to its wave vector
            np.testing.assert_allclose(np.sum(field.wavevectors * field.amplitudes, axis=1), 0.0, atol=1e-12)


def test_sample_variance_matches_sigma(paths):
    # mean square along 32 straight 36 km paths (16 seeds, north and east) against sigma^2: w within
    # 5 % (its space-mean square is exact per seed; observed <= 1.2 %), the horizontal components
    # within 10 % (one path's value scatters by ~25 %: few long-wavelength modes; observed <= 3.3 %
    # over seeds 0-15, 16-31 and 32-47)
    sigmas = np.array(DrydenTurbulence().scales.sigmas)
    mean_square = np.mean([np.mean(gusts**2, axis=0) for gusts in paths], axis=0)
    ratio = mean_square / sigmas**2
    assert ratio[2] == pytest.approx(1.0, abs=0.05)
    np.testing.assert_allclose(ratio[:2], 1.0, atol=0.10)


def test_gusts_are_near_gaussian(paths):
    # a single sinusoid has kurtosis 1.5; a Gaussian 3
    values = np.mean([kurtosis(g, axis=0, fisher=False) for g in paths], axis=0)
    assert np.all((values > 2.5) & (values < 3.5)), values


def test_welch_spectra_along_a_path_are_dryden_in_bands(paths):
    # half-decade bands of x = L Omega from 0.3 to 30 (both sides of the break at x = 1), 16 seeds x
    # 2 headings: along-path horizontal gust against the longitudinal form, cross-path and w against
    # the transverse form, within 20 % (seeds 0-15: 10.7 %; over 128 seeds in blocks of 16 the worst
    # 15.4 % on average: dryden.DIRECTIONS). One path sees one line per mode: the scatter is that of the
    # field's 20 modes in four direction groups
    scales = DrydenTurbulence().scales
    sample_rate = AIRSPEED / SPACING
    spectra = []
    for gusts in paths:
        frequency, psd = welch(gusts, fs=sample_rate, nperseg=2**15, axis=0)
        spectra.append(psd)
    measured = np.mean(spectra, axis=0)  # (m/s)^2 per Hz
    omega = 2 * math.pi * frequency
    edges = [10 ** (k / 2) for k in range(-1, 4)]  # 0.316 ... 31.6
    for axis in range(3):
        sigma, length = scales.sigmas[axis], scales.lengths[axis]
        theory = 2 * math.pi * dryden_phi(omega, sigma, length, AIRSPEED, axis == 0)  # per Hz
        for low, high in zip(edges[:-1], edges[1:], strict=True):
            band = (omega >= low * AIRSPEED / length) & (omega < high * AIRSPEED / length)
            assert band.sum() >= 4
            ratio = measured[band, axis].sum() / theory[band].sum()
            assert ratio == pytest.approx(1.0, abs=0.20), (axis, low, ratio)


def test_wing_tips_see_the_mil_rolling_gust():
    # sigma(w_L - w_R) with the tips 1.8 m apart across a horizontal path, rms over 16 seeds x 2
    # headings, against MIL-F-8785C's sigma_p b = 0.375 m/s within 20 %. Theory for this field: 0.346
    # m/s for the untruncated Dryden field (3 sigma_w^2 b / L_w), 0.310 m/s below pi rad/m (what the
    # field holds, MAX_WAVENUMBER); observed 0.310 (and 0.312, 0.315 for seeds 16-31, 32-47)
    turbulence = DrydenTurbulence()
    spec = turbulence.scales.roll_rate_sigma(SPAN) * SPAN
    squares = []
    for seed in SEEDS:
        turbulence = DrydenTurbulence(seed=seed)
        for heading in HEADINGS:
            _, across = path_axes(heading)
            centre = straight_path(heading, length=6000.0)
            left = turbulence.sample(centre - 0.5 * SPAN * across)[:, 2]
            right = turbulence.sample(centre + 0.5 * SPAN * across)[:, 2]
            squares.append(np.mean((left - right) ** 2))
    measured = math.sqrt(np.mean(squares))
    assert measured == pytest.approx(spec, rel=0.20), (measured, spec)
    assert measured == pytest.approx(0.310, rel=0.05)  # the field's own expectation


def test_points_far_apart_see_different_gusts():
    turbulence = DrydenTurbulence(seed=5)
    here, there = turbulence.sample([[0.0, 0.0, 100.0], [500.0, 300.0, 50.0]])
    assert np.all(np.abs(here - there) > 1e-3)
    # and over many pairs 3.6 km apart (14 L_u) the gusts are far from equal: mean square difference
    # 2 sigma^2 (1 - correlation), above sigma^2 for every component
    rng = np.random.default_rng(0)
    points = rng.uniform([-5e3, -5e3, 80.0], [5e3, 5e3, 120.0], (4000, 3))
    first, second = turbulence.sample(points), turbulence.sample(points + [3000.0, -2000.0, 0.0])
    sigmas = np.array(turbulence.scales.sigmas)
    assert np.all(np.mean((first - second) ** 2, axis=0) > sigmas**2)


def test_same_seed_same_gusts_different_seed_different():
    points = straight_path(0.3, length=2000.0)
    first, again = DrydenTurbulence(seed=7), DrydenTurbulence(seed=7)
    assert first.parameters() == again.parameters()
    assert np.array_equal(first.sample(points, 12.0), again.sample(points, 12.0))
    other = DrydenTurbulence(seed=8)
    assert first.parameters() != other.parameters()
    difference = first.sample(points) - other.sample(points)
    assert np.all(np.std(difference, axis=0) > 0.3)


def test_frozen_without_drift():
    turbulence = DrydenTurbulence(seed=2)
    points = straight_path(1.0, length=500.0)
    assert np.array_equal(turbulence.sample(points, 0.0), turbulence.sample(points, 345.0))


def test_drifting_field_moves_with_its_drift():
    turbulence = DrydenTurbulence(seed=9, drift_north=3.0, drift_east=-1.5)
    rng = np.random.default_rng(2)
    points = rng.uniform([-2e3, -2e3, 20.0], [2e3, 2e3, 300.0], (300, 3))
    times = rng.uniform(0.0, 600.0, 300)
    moved = points + times[:, None] * np.array([3.0, -1.5, 0.0])
    np.testing.assert_allclose(turbulence.sample(moved, times), turbulence.sample(points, 0.0),
                               rtol=0, atol=1e-9)
    # and it does move: the same ground point sees other gusts later
    assert not np.allclose(turbulence.sample(points, 100.0), turbulence.sample(points, 0.0))


@pytest.mark.parametrize("drift_east", [0.0, 2.0])
def test_mirrored_field_is_the_exact_mirror_image(drift_east):
    gusts = DrydenTurbulence(seed=3, drift_north=1.0, drift_east=drift_east)
    mirror = gusts.mirrored()
    assert mirror.drift_east == -drift_east and mirror.mirrored() == gusts
    rng = np.random.default_rng(4)
    points = rng.uniform([-1e3, -1e3, 10.0], [1e3, 1e3, 300.0], (500, 3))
    times = rng.uniform(0.0, 300.0, 500)
    original = gusts.sample(points, times)
    mirrored_points = points * [1.0, -1.0, 1.0]
    np.testing.assert_array_equal(mirror.sample(mirrored_points, times), original * [1.0, -1.0, 1.0])
    # the CasADi expression too
    air = Air((mirror,))
    symbolic = np.asarray(air.wind_function().map(500)(mirrored_points.T, times.reshape(1, -1),
                                                        air.parameter_vector())).T
    np.testing.assert_allclose(symbolic, original * [1.0, -1.0, 1.0], rtol=0, atol=1e-12)


def test_sigma_follows_altitude_as_stated():
    turbulence = DrydenTurbulence(intensity="moderate")
    altitudes = np.array([20.0, 50.0, 100.0, 200.0, 280.0])
    expected = np.array([mil_low_altitude(h, 15.0)[0] for h in altitudes])
    # the corners of the clip (10 and 1000 ft) are rounded over 2 m, which shifts h by width^2 / (4 d)
    # at a distance d from a corner: 2.5e-4 relative at 20 m, 5e-5 at 50 m; exact at h_ref
    np.testing.assert_allclose(turbulence.sigmas_at(altitudes), expected, rtol=5e-4)
    assert np.array_equal(turbulence.sigmas_at(100.0)[0], np.array(turbulence.scales.sigmas))
    # above 1000 ft held at the 1000 ft value (isotropic there), below 10 ft at the 10 ft value
    high = turbulence.sigmas_at(np.array([400.0, 1000.0]))
    np.testing.assert_allclose(high, 1.5, rtol=1e-4)
    low = turbulence.sigmas_at(np.array([-10.0, -50.0]))
    np.testing.assert_allclose(low, [mil_low_altitude(10 * FOOT, 15.0)[0]] * 2, rtol=1e-3)
    # the field applies it: the horizontal gust is sigma_u(h) / sigma_u(h_ref) times the mode sum
    modes = turbulence.modes.horizontal
    points = np.column_stack((np.linspace(0.0, 900.0, 5), np.linspace(50.0, -50.0, 5), altitudes))
    mode_sum = np.cos(points @ modes.wavevectors.T + modes.phases) @ modes.amplitudes[:, :2]
    ratio = turbulence.sigmas_at(altitudes)[:, 0] / turbulence.scales.sigma_u
    np.testing.assert_allclose(turbulence.sample(points)[:, :2], ratio[:, None] * mode_sum, atol=1e-12)


def test_numpy_sample_and_casadi_agree():
    turbulence = DrydenTurbulence(seed=11, intensity="severe", drift_north=-2.0, drift_east=0.5)
    air = Air((turbulence,))
    rng = np.random.default_rng(0)
    points = rng.uniform([-3e3, -3e3, -20.0], [3e3, 3e3, 500.0], (300, 3))
    times = rng.uniform(0.0, 3600.0, 300)
    batch = air.wind_function().map(points.shape[0])
    symbolic = np.asarray(batch(points.T, times.reshape(1, -1), air.parameter_vector())).T
    np.testing.assert_allclose(symbolic, turbulence.sample(points, times), rtol=0, atol=1e-12)


def test_one_function_serves_every_seed_and_level():
    air_a = Air((DrydenTurbulence(seed=1),))
    other = DrydenTurbulence(seed=2, intensity="light", reference_altitude=50.0, drift_east=1.0)
    air_b = Air((other,))
    assert air_a.structure() == air_b.structure()
    value = np.asarray(air_a.wind_function()([10.0, -20.0, 80.0], 12.5, air_b.parameter_vector())).ravel()
    np.testing.assert_allclose(value, other.sample([10.0, -20.0, 80.0], 12.5)[0], atol=1e-12)


def test_works_with_mx_and_is_differentiable():
    turbulence = DrydenTurbulence(seed=3, drift_north=2.0)
    air = Air((turbulence,))
    position, t = ca.MX.sym("position", 3), ca.MX.sym("t")
    params = ca.MX.sym("air", air.n_parameters)
    function = ca.Function("w", [position, t, params], [air.wind(params, position, t)])
    p = air.parameter_vector()
    value = np.asarray(function([0.0, 0.0, 100.0], 5.0, p)).ravel()
    np.testing.assert_allclose(value, turbulence.sample([0.0, 0.0, 100.0], 5.0)[0], atol=1e-12)
    # the point mass differentiates the wind by position and t (SX): check against differences
    position, t = ca.SX.sym("position", 3), ca.SX.sym("t")
    params = ca.SX.sym("air", air.n_parameters)
    wind = air.wind(params, position, t)
    jacobian = ca.Function("j", [position, t, params], [ca.jacobian(wind, ca.vertcat(position, t))])
    here, when, step = np.array([30.0, -40.0, 90.0]), 7.0, 1e-5
    analytic = np.asarray(jacobian(here, when, p))
    numeric = np.column_stack(
        [(turbulence.sample(here + step * e, when) - turbulence.sample(here - step * e, when))[0] / (2 * step)
         for e in np.eye(3)]
        + [(turbulence.sample(here, when + step) - turbulence.sample(here, when - step))[0] / (2 * step)])
    np.testing.assert_allclose(analytic, numeric, atol=1e-6)
    assert np.all(np.isfinite(analytic)) and np.abs(analytic[2, :3]).max() > 1e-3  # w varies in space


def test_updraft_range_bounds_the_vertical_gust():
    turbulence = DrydenTurbulence(seed=6)
    low, high = turbulence.updraft_range()
    assert low == -high and high > 3 * 1.5
    w = turbulence.sample(straight_path(0.7, length=20_000.0))[:, 2]
    assert low <= w.min() and w.max() <= high


@pytest.mark.parametrize(("make", "message"), [
    (lambda: DrydenTurbulence(drift_north=math.inf), "dryden.drift_north"),
    (lambda: DrydenTurbulence(drift_east="2"), "dryden.drift_east"),
])
def test_bad_drift_is_one_line_naming_the_field(make, message):
    with pytest.raises(ValueError, match=message) as caught:
        make()
    assert "\n" not in str(caught.value)

"""Dryden turbulence: MIL-F-8785C scales, variance, spectrum, determinism, numpy/CasADi agreement."""

import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import welch
from scipy.stats import kurtosis

from soarbench.atmosphere import Air, DrydenTurbulence, TurbulenceIntensity, dryden_scales

FOOT = 0.3048
SAMPLE_RATE = 20.0  # Hz
DURATION = 3600.0  # s
SEEDS = range(8)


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


@pytest.fixture(scope="module")
def realisations():
    times = np.arange(int(DURATION * SAMPLE_RATE)) / SAMPLE_RATE
    return {seed: DrydenTurbulence(seed=seed).sample(times) for seed in SEEDS}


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
    # and the module's PSD is Dryden's
    omega = np.geomspace(1e-3, 30.0, 50)
    length = turbulence.scales.lengths[axis]
    np.testing.assert_allclose(turbulence.psd(omega)[:, axis],
                               dryden_phi(omega, sigma, length, 10.0, axis == 0), rtol=1e-12)


def test_modes_carry_the_variance_up_to_5_hz():
    for seed in (0, 1):
        turbulence = DrydenTurbulence(seed=seed)
        ratio = turbulence.modelled_variance() / np.square(turbulence.scales.sigmas)
        assert np.all(ratio <= 1.0) and np.all(ratio > 0.99)


def test_sample_variance_matches_sigma(realisations):
    # mean square (the process has zero mean), averaged over 8 seeds of 3600 s: u's correlation
    # time L_u/V = 26 s makes one record's value scatter by ~10 %, the average by ~4 %
    sigmas = np.array(DrydenTurbulence().scales.sigmas)
    mean_square = np.mean([np.mean(gusts**2, axis=0) for gusts in realisations.values()], axis=0)
    np.testing.assert_allclose(mean_square / sigmas**2, 1.0, atol=0.10)


def test_gusts_are_near_gaussian(realisations):
    # a single sinusoid has kurtosis 1.5; a Gaussian 3
    values = np.mean([kurtosis(g, axis=0, fisher=False) for g in realisations.values()], axis=0)
    assert np.all((values > 2.6) & (values < 3.4))


def test_welch_psd_matches_dryden_in_bands(realisations):
    # half-decade bands of x = L omega / V from 0.3 to 30 (both sides of the break at x = 1);
    # 8 seeds, tolerance 15 % (observed at most 7 % for these seeds, 13 % over 48 seeds)
    turbulence = DrydenTurbulence()
    psds = []
    for gusts in realisations.values():
        frequency, psd = welch(gusts, fs=SAMPLE_RATE, nperseg=2**15, axis=0)
        psds.append(psd)
    measured = np.mean(psds, axis=0)  # (m/s)^2 per Hz
    omega = 2 * math.pi * frequency
    edges = [10 ** (k / 2) for k in range(-1, 4)]  # 0.316 ... 31.6
    for axis in range(3):
        sigma, length = turbulence.scales.sigmas[axis], turbulence.scales.lengths[axis]
        theory = 2 * math.pi * dryden_phi(omega, sigma, length, 10.0, axis == 0)  # per Hz
        for low, high in zip(edges[:-1], edges[1:], strict=True):
            band = (omega >= low * 10.0 / length) & (omega < high * 10.0 / length)
            assert band.sum() >= 4
            ratio = measured[band, axis].sum() / theory[band].sum()
            assert ratio == pytest.approx(1.0, abs=0.15), (axis, low, ratio)


def test_same_seed_same_gusts_different_seed_different():
    times = np.linspace(0.0, 100.0, 1001)
    first, again = DrydenTurbulence(seed=7), DrydenTurbulence(seed=7)
    assert first.parameters() == again.parameters()
    assert np.array_equal(first.sample(times), again.sample(times))
    other = DrydenTurbulence(seed=8)
    assert first.parameters() != other.parameters()
    difference = first.sample(times) - other.sample(times)
    assert np.all(np.std(difference, axis=0) > 0.3)


def test_numpy_sample_and_casadi_agree():
    turbulence = DrydenTurbulence(seed=11, intensity="severe")
    air = Air((turbulence,))
    function = air.wind_function()
    times = np.concatenate([[0.0, 0.02, 1.0], np.random.default_rng(0).uniform(0.0, 3600.0, 200)])
    batch = function.map(times.size)
    symbolic = np.asarray(batch(np.zeros((3, times.size)), times.reshape(1, -1), air.parameter_vector())).T
    np.testing.assert_allclose(symbolic, turbulence.sample(times), rtol=0, atol=1e-12)


def test_one_function_serves_every_seed_and_level():
    air_a = Air((DrydenTurbulence(seed=1),))
    air_b = Air((DrydenTurbulence(seed=2, intensity="light", reference_altitude=50.0),))
    assert air_a.structure() == air_b.structure()
    function = air_a.wind_function()
    value = np.asarray(function([0.0, 0.0, 100.0], 12.5, air_b.parameter_vector())).ravel()
    np.testing.assert_allclose(value, air_b.components[0].sample(12.5)[0], atol=1e-12)


def test_uniform_in_space_and_works_with_mx():
    turbulence = DrydenTurbulence(seed=3)
    air = Air((turbulence,))
    position, t = ca.MX.sym("position", 3), ca.MX.sym("t")
    params = ca.MX.sym("air", air.n_parameters)
    function = ca.Function("w", [position, t, params], [air.wind(params, position, t)])
    p = air.parameter_vector()
    here = np.asarray(function([0.0, 0.0, 100.0], 5.0, p)).ravel()
    tip = np.asarray(function([300.0, -80.0, 20.0], 5.0, p)).ravel()
    assert np.array_equal(here, tip)
    np.testing.assert_allclose(here, turbulence.sample(5.0)[0], atol=1e-12)


def test_each_seed_jitters_frequencies_inside_fixed_bins():
    first, second = DrydenTurbulence(seed=1).modes, DrydenTurbulence(seed=2).modes
    # same bins, so the same amplitudes; one mode per bin, so frequencies rise with the index
    np.testing.assert_array_equal(first[:, 0], second[:, 0])
    assert np.all(first[:, 1] != second[:, 1]) and np.all(first[:, 2] != second[:, 2])
    assert np.all(np.diff(first[:, 1], axis=1) > 0)
    assert np.all(first[:, 1] <= 2 * math.pi * 5.0)  # nothing above 5 Hz


def test_mirrored_realisation_flips_only_the_east_gust():
    from soarbench.atmosphere import DrydenTurbulence

    gusts = DrydenTurbulence(seed=3)
    times = np.linspace(0.0, 100.0, 501)
    original, mirror = gusts.sample(times), gusts.mirrored().sample(times)
    np.testing.assert_array_equal(mirror[:, [0, 2]], original[:, [0, 2]])
    np.testing.assert_array_equal(mirror[:, 1], -original[:, 1])
    assert gusts.mirrored().mirrored() == gusts

"""The ArduSoar-style thermal EKF on synthetic readings from a known bell thermal.

Truth: W = 4 m/s, R = 50 m, centre (30, -20) m. The glider circles at 15 m radius and 9 m/s while its
circle drifts north at 0.4 m/s (as the circle of a glider that follows its estimate moves), one
reading per second for 150 s. The filter starts as ArduSoar's THERMAL mode does: W = the first
reading, R = 80 m, the centre 5 m ahead of the glider (here 29 m from the truth), with the
controller's default noises and covariances.

Readings carry 0.2 m/s of Gaussian noise. Tolerances (stated): centre within 10 m, strength within
20 %. Measured over 20 seeds: with the controller's 50 sub-updates per reading the centre error is at
most 6.6 m (mean 3.4 m) and W 3.84-4.02 m/s; with one update per reading at most 5.3 m (mean 4.2 m)
and W 3.66-3.82 m/s.
"""

import math

import numpy as np
import pytest

from soarbench.baselines.ardusoar import ArduSoarEKF, bell_updraft

TRUTH = np.array([4.0, 50.0, 30.0, -20.0])  # W (m/s), R (m), x_c, y_c (m)


def circling_path(steps=150, radius=15.0, speed=9.0, drift=(0.4, 0.0)):
    """Positions (m) at 1 s intervals on a circle whose centre drifts at ``drift`` (m/s)."""
    t = np.arange(steps + 1.0)
    omega = speed / radius
    return drift[0] * t + radius * np.cos(omega * t), drift[1] * t + radius * np.sin(omega * t)


def fly_filter(seed, noise, updates, steps=150):
    rng = np.random.default_rng(seed)
    x, y = circling_path(steps)
    readings = np.array([bell_updraft(TRUTH, xi, yi)[0] for xi, yi in zip(x, y, strict=True)])
    readings = readings + noise * rng.standard_normal(readings.size)
    ekf = ArduSoarEKF().new_filter(readings[0], x[0], y[0], heading=math.pi / 2)  # flying east at t = 0
    start_error = centre_error(ekf)
    for k in range(1, steps + 1):
        ekf.fuse(readings[k], (x[k], y[k]), (x[k], y[k]), updates)
    return start_error, ekf


def centre_error(ekf):
    return math.hypot(ekf.centre[0] - TRUTH[2], ekf.centre[1] - TRUTH[3])


@pytest.mark.parametrize("updates, noise", [(50, 0.2), (1, 0.2)])
@pytest.mark.parametrize("seed", range(5))
def test_ekf_converges_to_the_true_thermal(seed, updates, noise):
    start_error, ekf = fly_filter(seed, noise, updates)
    assert start_error > 25.0  # the filter really had to find it
    assert centre_error(ekf) < 10.0
    assert ekf.strength == pytest.approx(TRUTH[0], rel=0.2)
    assert np.all(np.linalg.eigvalsh(ekf.P) > 0.0)  # the covariance stays positive definite


def test_jacobian_matches_finite_differences():
    state = np.array([3.0, 40.0, 12.0, -7.0])
    for x, y in [(0.0, 0.0), (30.0, 10.0), (-25.0, -40.0)]:
        _, jacobian = bell_updraft(state, x, y)
        for i in range(4):
            step = np.zeros(4)
            step[i] = 1e-6 * max(1.0, abs(state[i]))
            up, down = bell_updraft(state + step, x, y)[0], bell_updraft(state - step, x, y)[0]
            numeric = (up - down) / (2 * step[i])
            assert jacobian[i] == pytest.approx(numeric, rel=1e-6, abs=1e-10)


def test_radius_floor_is_kept():
    ekf = ArduSoarEKF().new_filter(2.0, 0.0, 0.0, 0.0)
    for _ in range(50):  # a narrow spike right under the glider pulls R down
        ekf.fuse(6.0, (0.0, 0.0), (0.0, 0.0), 1)
        ekf.fuse(0.0, (30.0, 0.0), (30.0, 0.0), 1)
    assert ekf.radius >= ekf.min_radius == 40.0  # ArduPilot's floor


def test_one_fixed_circle_cannot_identify_a_bell():
    """Why the test path drifts: on a fixed circle (centre o, radius r) ln w = A + B.u(theta), so two
    different thermals with the same A and B read exactly the same all the way round."""
    o, r = np.array([0.0, 0.0]), 20.0
    w1, r1, c1 = TRUTH[0], TRUTH[1], TRUTH[2:]
    r2 = 35.0
    c2 = o + (c1 - o) * r2**2 / r1**2  # same B = 2 r (c - o) / R^2
    a = math.log(w1) - (np.sum((o - c1) ** 2) + r**2) / r1**2  # same A = ln W - (|o - c|^2 + r^2) / R^2
    w2 = math.exp(a + (np.sum((o - c2) ** 2) + r**2) / r2**2)
    other = np.array([w2, r2, *c2])
    assert math.hypot(*(c2 - c1)) > 10.0
    for theta in np.linspace(0.0, 2 * math.pi, 37):
        x, y = o + r * np.array([math.cos(theta), math.sin(theta)])
        assert bell_updraft(other, x, y)[0] == pytest.approx(bell_updraft(TRUTH, x, y)[0], rel=1e-12)

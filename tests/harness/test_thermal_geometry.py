"""Metrics ask thermals through the Thermal base, never by field names."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from soarbench.atmosphere import Air, BellThermal, DrydenTurbulence, Thermal, thermals_of
from soarbench.harness.metrics import thermal_geometry
from soarbench.harness.records import Status
from soarbench.harness.runner import EpisodeTask, run_episode
from soarbench.suites import load_suite


@dataclass(frozen=True)
class RingThermal(Thermal):
    """A user's thermal with no ``radius`` field: its core is 30 m wide at every altitude."""

    kind = "ring_thermal_test"
    x: float = 10.0
    y: float = -20.0
    drift_north: float = 1.0
    drift_east: float = 0.0
    w: float = 3.0

    def parameters(self):
        return (self.w,)

    def wind(self, params, position, t):
        return ca.vertcat(0, 0, params[0])

    def core_radius(self, h):
        return np.full_like(np.asarray(h, dtype=float), 30.0)


def test_turbulence_with_drift_fields_is_not_a_thermal():
    air = Air((DrydenTurbulence(seed=1, drift_north=2.0), BellThermal()))
    assert thermals_of(air) == [air.components[1]]
    t = np.arange(3.0)
    (cx, cy, radius), = thermal_geometry(air, t, np.full(3, 100.0))
    assert np.all(cx == 0.0) and np.all(radius == 50.0)


def test_a_thermal_without_a_radius_field_gives_its_geometry():
    t = np.array([0.0, 10.0])
    (cx, cy, radius), = thermal_geometry(Air((RingThermal(),)), t, np.array([100.0, 300.0]))
    assert cx.tolist() == [10.0, 20.0] and cy.tolist() == [-20.0, -20.0] and radius.tolist() == [30.0, 30.0]


def test_a_paper_t6_episode_flies_through_the_harness():
    # the spatial Dryden field has drift_north/drift_east: duck-typed metrics took it for a thermal
    scenario = load_suite("paper-t6").scenarios[0]
    record = run_episode(EpisodeTask("paper-t6", scenario, "wings-level", 0, "pointmass"))
    assert record.status in (Status.OK, Status.TERMINATED)
    assert np.isfinite(record.metrics["energy_gain_J_per_kg"])

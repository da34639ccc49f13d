"""Air: components add, structures key the compiled Function, mean wind and thermal drift."""

import numpy as np
import pytest

from soarbench.atmosphere import (
    COMPONENT_TYPES,
    Air,
    AllenThermal,
    BellThermal,
    DrydenTurbulence,
    GedeonThermal,
    MeanWind,
    drifting,
)

POINTS = np.random.default_rng(5).uniform([-150, -150, 20], [150, 150, 600], size=(25, 3))


def test_still_air_is_zero():
    air = Air()
    assert air.n_parameters == 0
    assert air.structure() == ()
    for point in POINTS[:5]:
        assert np.array_equal(air.wind_at(point, 3.0), np.zeros(3))


def test_sum_of_two_thermals_is_sum_of_winds():
    first = BellThermal(w_max=5.0, radius=60.0, x=-30.0, y=10.0)
    second = GedeonThermal(w_max=3.0, radius=40.0, x=50.0, y=-20.0, drift_east=1.0)
    both = Air((first, second))
    for point in POINTS:
        total = both.wind_at(point, 7.0)
        parts = Air((first,)).wind_at(point, 7.0) + Air((second,)).wind_at(point, 7.0)
        np.testing.assert_allclose(total, parts, rtol=0, atol=1e-12)
    assert np.any(Air((second,)).wind_at([50.0, -20.0, 100.0])[2] != 0)


def test_same_kinds_share_structure_and_function():
    scenario_a = Air((BellThermal(w_max=8.0), AllenThermal(), MeanWind(1.0, 2.0), DrydenTurbulence(seed=1)))
    scenario_b = Air((BellThermal(w_max=2.0, radius=80.0, x=5.0), AllenThermal(w_star=1.5, z_i=2000.0,
                                                                               shape_r1_r2=0.36),
                      MeanWind(-3.0, 0.5), DrydenTurbulence(seed=9, intensity="light")))
    assert scenario_a.structure() == scenario_b.structure()
    function = scenario_a.wind_function()  # built for a, evaluated with b's numbers
    for point in POINTS[:5]:
        value = np.asarray(function(point, 4.0, scenario_b.parameter_vector())).ravel()
        np.testing.assert_allclose(value, scenario_b.wind_at(point, 4.0), atol=1e-12)
    assert Air((GedeonThermal(),)).structure() != Air((BellThermal(),)).structure()
    assert Air((BellThermal(), MeanWind())).structure() != Air((MeanWind(), BellThermal())).structure()


def test_mean_wind_is_constant_and_horizontal():
    air = Air((MeanWind(north=3.0, east=-4.0),))
    for point in POINTS[:5]:
        np.testing.assert_array_equal(air.wind_at(point, 11.0), [3.0, -4.0, 0.0])


def test_drifting_thermal_moves_with_the_wind():
    wind = MeanWind(north=2.0, east=-1.0)
    thermal = drifting(AllenThermal(x=10.0, y=20.0), wind)
    assert (thermal.drift_north, thermal.drift_east) == (2.0, -1.0)
    air = Air((thermal, wind))
    t = 40.0
    moved_centre = [10.0 + 2.0 * t, 20.0 - 1.0 * t, 300.0]
    at_centre = air.wind_at(moved_centre, t)
    assert at_centre[:2] == pytest.approx([2.0, -1.0])
    assert at_centre[2] == pytest.approx(Air((AllenThermal(),)).wind_at([0.0, 0.0, 300.0])[2], rel=1e-12)
    with pytest.raises(TypeError, match="drift"):
        drifting(MeanWind(), wind)


def test_components_are_hashable_values_with_unique_kinds():
    air = Air((BellThermal(), DrydenTurbulence(seed=2)))
    assert hash(air) == hash(Air((BellThermal(), DrydenTurbulence(seed=2))))
    assert DrydenTurbulence(intensity="moderate") == DrydenTurbulence()
    assert set(COMPONENT_TYPES) == {"bell_thermal", "gedeon_thermal", "allen_thermal", "mean_wind", "dryden"}
    for kind, cls in COMPONENT_TYPES.items():
        component = cls()
        assert component.kind == kind
        assert len(component.parameter_names()) == len(component.parameters())

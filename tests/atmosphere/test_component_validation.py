"""Bad parameters fail at construction with one line that names the field and its allowed range."""

import math

import pytest

from soarbench.atmosphere import AllenThermal, BellThermal, DrydenTurbulence, GedeonThermal, MeanWind

CASES = [
    (lambda: BellThermal(radius=-3.0), "bell_thermal.radius", "> 0 m"),
    (lambda: BellThermal(w_max=math.nan), "bell_thermal.w_max", ">= 0 m/s"),
    (lambda: BellThermal(w_max=-1.0), "bell_thermal.w_max", ">= 0 m/s"),
    (lambda: BellThermal(x="north"), "bell_thermal.x", "finite"),
    (lambda: GedeonThermal(radius=0.0), "gedeon_thermal.radius", "> 0 m"),
    (lambda: GedeonThermal(drift_east=math.inf), "gedeon_thermal.drift_east", "finite"),
    (lambda: AllenThermal(z_i=-100.0), "allen_thermal.z_i", "> 0 m"),
    (lambda: AllenThermal(w_star=math.nan), "allen_thermal.w_star", ">= 0 m/s"),
    (lambda: AllenThermal(shape_r1_r2=0.3), "allen_thermal.shape_r1_r2", "0.14, 0.25"),
    (lambda: AllenThermal(area_per_thermal=1000.0), "allen_thermal.area_per_thermal", "m^2"),
    (lambda: AllenThermal(environment_sink=1), "allen_thermal.environment_sink", "True or False"),
    (lambda: MeanWind(north=math.inf), "mean_wind.north", "finite"),
    (lambda: DrydenTurbulence(intensity="extreme"), "dryden.intensity", "'light', 'moderate', 'severe'"),
    (lambda: DrydenTurbulence(intensity=3), "dryden.intensity", "'light'"),
    (lambda: DrydenTurbulence(intensity="light", w20=10.0), "dryden.w20", "not both"),
    (lambda: DrydenTurbulence(w20=-2.0), "dryden.w20", "> 0 m/s"),
    (lambda: DrydenTurbulence(seed=-1), "dryden.seed", ">= 0"),
    (lambda: DrydenTurbulence(seed=1.5), "dryden.seed", "integer"),
    (lambda: DrydenTurbulence(n_modes=2), "dryden.n_modes", "[4, 1000]"),
    (lambda: DrydenTurbulence(reference_altitude=500.0), "dryden.reference_altitude", "304.8"),
    (lambda: DrydenTurbulence(reference_airspeed=0.0), "dryden.reference_airspeed", "m/s"),
]


@pytest.mark.parametrize(("build", "field", "allowed"), CASES, ids=[c[1] for c in CASES])
def test_bad_value_names_field_and_range(build, field, allowed):
    with pytest.raises(ValueError) as error:
        build()
    message = str(error.value)
    assert message.startswith(field), message
    assert allowed in message, message
    assert "\n" not in message


def test_good_values_pass():
    BellThermal(w_max=0.0, radius=1e-3)
    AllenThermal(shape_r1_r2=0.8, environment_sink=True, area_per_thermal=5e5)
    DrydenTurbulence(intensity="Severe", seed=2**40, reference_altitude=10 * 0.3048, n_modes=4)
    DrydenTurbulence(intensity=None, w20=12.0)

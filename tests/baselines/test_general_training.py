"""The training distribution of td3-general and sac-general (baselines/td3/general_training.py): the shipped file is
the generator's output, every scenario lies in the stated ranges, and none is a scenario of a built-in suite."""

from __future__ import annotations

import math
from collections import Counter

from soarbench.atmosphere import AllenThermal, BellThermal, DrydenTurbulence, GedeonThermal
from soarbench.baselines.td3 import general_training as gt
from soarbench.suites import list_suites, load_suite

SUITE = load_suite(str(gt.TRAINING_FILE))


def test_the_shipped_file_is_what_the_generator_writes():
    assert gt.TRAINING_FILE.read_text(encoding="utf-8") == gt.training_suite_text()
    assert len(SUITE.scenarios) == gt.SCENARIOS


def test_no_training_scenario_is_one_of_a_built_in_suite():
    training = {scenario.digest() for scenario in SUITE.scenarios}
    tested = {scenario.digest() for name in list_suites() for scenario in load_suite(name).scenarios}
    assert len(training) == gt.SCENARIOS and not training & tested


def inside(value: float, bounds: tuple[float, float], slack: float = 0.051) -> bool:
    return bounds[0] - slack <= value <= bounds[1] + slack  # the file rounds to 0.1


def test_every_scenario_lies_in_the_stated_ranges():
    kinds, turbulence = Counter(), Counter()
    for scenario in SUITE.scenarios:
        thermal, *rest = scenario.air.components
        start = scenario.start
        assert inside(math.hypot(start.x - thermal.x, start.y - thermal.y), gt.START_DISTANCE, 0.1)
        assert inside(start.h, gt.START_HEIGHT, 0.5) and inside(start.airspeed, gt.START_AIRSPEED)
        assert scenario.horizon == gt.HORIZON_S
        if isinstance(thermal, BellThermal):
            kinds["bell"] += 1
            assert inside(thermal.w_max, gt.BELL_W_MAX) and inside(thermal.radius, gt.BELL_RADIUS)
        elif isinstance(thermal, GedeonThermal):
            kinds["gedeon"] += 1
            assert inside(thermal.w_max, gt.GEDEON_W_MAX) and inside(thermal.radius, gt.GEDEON_RADIUS)
        else:
            assert isinstance(thermal, AllenThermal)
            kinds["allen"] += 1
            assert inside(thermal.w_star, gt.ALLEN_W_STAR) and inside(thermal.z_i, gt.ALLEN_Z_I, 0.5)
        assert len(rest) <= 1 and all(isinstance(c, DrydenTurbulence) for c in rest)
        turbulence[str(getattr(rest[0].intensity, "name", rest[0].intensity)).lower() if rest else "none"] += 1
    # the shares, within four binomial standard deviations of 400 draws
    for counts, shares in ((kinds, gt.KINDS), (turbulence, gt.TURBULENCE)):
        for name, share in shares:
            assert abs(counts[name] / gt.SCENARIOS - share) < 4 * math.sqrt(share * (1 - share) / gt.SCENARIOS), name

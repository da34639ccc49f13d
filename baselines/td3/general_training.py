"""The randomised training distribution of ``td3-general`` and ``sac-general`` (``policies/general-training.toml``).

Beyond the paper's brief training on one flight [P], an agent trained on many: each scenario draws its thermal kind
(bell, Gedeon, Allen), strength and radius, the glider's start (distance and bearing from the thermal, heading,
height, airspeed) and the turbulence (none, Dryden light or moderate) from the ranges below; the suite-sampling env
(``soarbench train sb3 --suite FILE``) flies one of them per episode. Every range is a choice of soarbench [C], set to
cover the paper's and the general suite's scenarios without copying one: the file is checked disjoint, by scenario
digest, from every built-in suite (``tests/baselines/test_general_training.py``), so the general suite stays out of
sample for these agents. No mean wind (the issue asks for none; a drifting thermal is a test condition only).

``python -m soarbench.baselines.td3.general_training`` writes the file again (same seed: the same bytes).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from soarbench.baselines.td3.controllers import POLICY_DIR

TRAINING_FILE = POLICY_DIR / "general-training.toml"
SCENARIOS = 400  # scenarios in the file [C]: each is flown about 1.5 times in 60 000 steps of 100 s episodes
SEED = 20261224  # the generator's seed [C]
KINDS = (("bell", 0.5), ("gedeon", 0.25), ("allen", 0.25))  # thermal kind and its share [C]
BELL_W_MAX = (2.0, 8.0)  # m/s: the paper's training thermal is 8 m/s, the general suite's 2-6 [C]
BELL_RADIUS = (40.0, 120.0)  # m [C]
GEDEON_W_MAX = (3.0, 7.0)  # m/s [C]
GEDEON_RADIUS = (40.0, 100.0)  # m [C]
ALLEN_W_STAR = (2.0, 4.0)  # m/s, convective velocity scale [C]
ALLEN_Z_I = (800.0, 1500.0)  # m, convective layer depth [C]
START_DISTANCE = (0.0, 150.0)  # m from the thermal's centre [C]
START_HEIGHT = (80.0, 200.0)  # m [C]: above the 20 m floor [P] with room to search
START_AIRSPEED = (7.0, 12.0)  # m/s [C]: from near minimum sink (7.3 m/s) to a fast cruise
TURBULENCE = (("none", 0.65), ("light", 0.25), ("moderate", 0.10))  # Dryden intensity and its share [C]
HORIZON_S = 100  # the paper's episode [P]


def _pick(rng: np.random.Generator, shares: tuple[tuple[str, float], ...]) -> str:
    names, weights = zip(*shares, strict=True)
    return str(rng.choice(names, p=np.asarray(weights) / sum(weights)))


def _uniform(rng: np.random.Generator, bounds: tuple[float, float], digits: int = 1) -> float:
    return round(float(rng.uniform(*bounds)), digits)


def _scenario(rng: np.random.Generator, index: int) -> str:
    """One ``[[scenario]]`` table of the file."""
    kind = _pick(rng, KINDS)
    if kind == "bell":
        air = f'kind = "bell_thermal"\nw_max = {_uniform(rng, BELL_W_MAX)}\nradius = {_uniform(rng, BELL_RADIUS)}\n'
    elif kind == "gedeon":
        air = (f'kind = "gedeon_thermal"\nw_max = {_uniform(rng, GEDEON_W_MAX)}\n'
               f'radius = {_uniform(rng, GEDEON_RADIUS)}\n')
    else:
        air = f'kind = "allen_thermal"\nw_star = {_uniform(rng, ALLEN_W_STAR)}\nz_i = {_uniform(rng, ALLEN_Z_I, 0)}\n'
    distance = float(rng.uniform(*START_DISTANCE))
    bearing = float(rng.uniform(0.0, 2.0 * math.pi))
    x, y = round(distance * math.cos(bearing), 1), round(distance * math.sin(bearing), 1)
    heading = _uniform(rng, (0.0, 360.0), 0)
    height, airspeed = _uniform(rng, START_HEIGHT, 0), _uniform(rng, START_AIRSPEED)
    turbulence = _pick(rng, TURBULENCE)
    name = f"train-{index:03d}-{kind}" + ("" if turbulence == "none" else f"-dryden-{turbulence}")
    text = (f'\n[[scenario]]\nname = "{name}"\nx = {x}\ny = {y}\nh = {height}\nairspeed = {airspeed}\n'
            f"heading_deg = {heading}\nhorizon = {HORIZON_S}\nseeds = [{index}]\n\n[[scenario.air]]\n{air}")
    if turbulence != "none":
        text += f'\n[[scenario.air]]\nkind = "dryden"\nintensity = "{turbulence}"\n'
    return text


def training_suite_text(count: int = SCENARIOS, seed: int = SEED) -> str:
    """The whole file: a header saying how it was made, then ``count`` scenarios drawn with ``seed``."""
    rng = np.random.default_rng(seed)
    head = (f"# The randomised training distribution of td3-general and sac-general: {count} scenarios drawn with"
            f" seed {seed}\n# by `python -m soarbench.baselines.td3.general_training` (its docstring has the ranges,"
            " all [C]).\n# Checked disjoint, by scenario digest, from every built-in suite.\n\n"
            '[suite]\nname = "general-training"\n'
            'description = "Randomised thermals, starts and turbulence: the training flights of td3-general and'
            ' sac-general"\n')
    return head + "".join(_scenario(rng, index) for index in range(count))


def main(argv: list[str] | None = None) -> None:
    """Write the training file (default: the shipped one) ``argv[0]``."""
    out = Path(argv[0]) if argv else TRAINING_FILE
    out.write_text(training_suite_text(), encoding="utf-8")
    print(f"{SCENARIOS} scenarios -> {out}")


if __name__ == "__main__":
    main(sys.argv[1:])

"""Physical ranges: the one place a number's allowed range is checked and stated.

:func:`check_number` is the range check every other one calls (the atmosphere components'
``check_real``, the suite loader's numbers); :data:`SCENARIO`, :data:`AIR` and :data:`AIRFRAME` are the
physical ranges of every suite-file field (the README's suite-file key table states the same). A value
outside them is refused with one line naming the field and its range: a suite that flies to NaN
energy, a glider 10^12 m up or a wing of 5e-324 m is not a scenario.

The ranges are generous bounds of the physically meaningful, not of the paper: a model glider,
thermals of the convective boundary layer, winds a glider can fly in.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from typing import NamedTuple


class Range(NamedTuple):
    low: float | None
    high: float | None
    unit: str = ""
    low_open: bool = False


def is_real(value: object) -> bool:
    """True for a finite real number (bool excluded: ``True`` as a radius is a bug, not 1 m)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def rule(low: float | None, high: float | None, unit: str = "", low_open: bool = False) -> str:
    """The allowed range as words: ``in [5, 2000] m``, ``> 0 m/s``, ``<= 20 m/s``."""
    unit_text = f" {unit}" if unit else ""
    if low is not None and high is not None:
        return f"in {'(' if low_open else '['}{low:g}, {high:g}]{unit_text}"
    if low is not None:
        return f"{'>' if low_open else '>='} {low:g}{unit_text}"
    if high is not None:
        return f"<= {high:g}{unit_text}"
    return f"(in {unit})" if unit else ""


def within(value: object, low: float | None = None, high: float | None = None, low_open: bool = False) -> bool:
    """Whether ``value`` is a finite real number in the range."""
    if not is_real(value):
        return False
    number = float(value)  # type: ignore[arg-type]
    if low is not None and not (number > low if low_open else number >= low):
        return False
    return high is None or number <= high


def check_number(label: str, value: object, unit: str = "", *, low: float | None = None,
                 high: float | None = None, low_open: bool = False,
                 show: Callable[[object], str] = repr) -> float:
    """``value`` as a float, or ``ValueError``: one line naming ``label`` and the allowed range."""
    if not within(value, low, high, low_open):
        requirement = f"must be a finite number {rule(low, high, unit, low_open)}".rstrip()
        raise ValueError(f"{label} {requirement}, got {show(value)}")
    return float(value)  # type: ignore[arg-type]


def check_integer(label: str, value: object, low: int) -> int:
    """``value`` as an int, or ``ValueError``: one line naming ``label`` (a CLI option's or a field's) and
    the lowest value allowed (bool excluded: ``--seeds True`` is a bug, not 1)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{label} must be an integer >= {low}, got {value!r}")
    return value


def check_range(label: str, value: object, bounds: Range, show: Callable[[object], str] = repr) -> float:
    return check_number(label, value, bounds.unit, low=bounds.low, high=bounds.high, low_open=bounds.low_open,
                        show=show)


DISTANCE_M = 100_000.0  # |x|, |y| of a start or a thermal: 100 km around the origin
CEILING_M = 10_000.0  # altitude: 10 km (the troposphere a glider soars in)
SPEED_M_S = 100.0  # airspeed and its limits
UPDRAFT_M_S = 20.0  # |w| of a thermal's core (the strongest convective updrafts)
WIND_M_S = 50.0  # mean wind and thermal drift
SEED_MAX = 2**63 - 1  # a seed is stored as SQLite's signed 64-bit INTEGER

# scenario fields of a suite file (start, limits); heading/roll/pitch, horizon and seeds have their own rules
SCENARIO: dict[str, Range] = {
    "x": Range(-DISTANCE_M, DISTANCE_M, "m"),
    "y": Range(-DISTANCE_M, DISTANCE_M, "m"),
    "h": Range(0.0, CEILING_M, "m", low_open=True),
    "airspeed": Range(0.0, SPEED_M_S, "m/s", low_open=True),
    "min_altitude": Range(-1000.0, CEILING_M, "m"),
    "min_airspeed": Range(0.0, SPEED_M_S, "m/s", low_open=True),
    "max_airspeed": Range(0.0, SPEED_M_S, "m/s", low_open=True),
}

# fields of the air components, by field name (whichever component has it); the components' own
# checks (sign, order) come first
AIR: dict[str, Range] = {
    "w_max": Range(-UPDRAFT_M_S, UPDRAFT_M_S, "m/s"),
    "w_star": Range(0.0, UPDRAFT_M_S, "m/s"),
    "radius": Range(5.0, 2000.0, "m"),
    "x": Range(-DISTANCE_M, DISTANCE_M, "m"),
    "y": Range(-DISTANCE_M, DISTANCE_M, "m"),
    "z_i": Range(10.0, CEILING_M, "m"),
    "area_per_thermal": Range(0.0, 1e10, "m^2", low_open=True),
    "drift_north": Range(-WIND_M_S, WIND_M_S, "m/s"),
    "drift_east": Range(-WIND_M_S, WIND_M_S, "m/s"),
    "north": Range(-WIND_M_S, WIND_M_S, "m/s"),
    "east": Range(-WIND_M_S, WIND_M_S, "m/s"),
    "w20": Range(0.0, WIND_M_S, "m/s"),
    "reference_altitude": Range(0.0, CEILING_M, "m", low_open=True),
    "reference_airspeed": Range(0.0, SPEED_M_S, "m/s", low_open=True),
}
AIR_OTHER = Range(-1e6, 1e6)  # any other number of a component: a finite, sane magnitude

# airframe overrides: sizes of a model glider to a full-size sailplane; coefficients within +-1000
AIRFRAME: dict[str, Range] = {
    "mass": Range(0.05, 1000.0, "kg"),
    "span": Range(0.1, 50.0, "m"),
    "wing_area": Range(0.005, 50.0, "m^2"),
    "chord": Range(0.01, 10.0, "m"),
    "Jx": Range(0.0, 1e5, "kg m^2", low_open=True),
    "Jy": Range(0.0, 1e5, "kg m^2", low_open=True),
    "Jz": Range(0.0, 1e5, "kg m^2", low_open=True),
    "Jxz": Range(-1e5, 1e5, "kg m^2"),
    "wing_incidence": Range(-math.pi / 4, math.pi / 4, "rad"),
    "elevator_max": Range(0.0, math.pi / 2, "rad", low_open=True),
    "aileron_max": Range(0.0, math.pi / 2, "rad", low_open=True),
    "rudder_max": Range(0.0, math.pi / 2, "rad", low_open=True),
}
AIRFRAME_OTHER = Range(-1000.0, 1000.0)  # aerodynamic coefficients and angles (rad)


def air_range(name: str) -> Range:
    return AIR.get(name, AIR_OTHER)


def airframe_range(name: str) -> Range:
    return AIRFRAME.get(name, AIRFRAME_OTHER)

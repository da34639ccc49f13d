"""Mean (steady, uniform) horizontal wind, and the convention that thermals drift with it."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar, TypeVar

import casadi as ca

from soarbench.atmosphere._common import check_real
from soarbench.atmosphere.base import AirComponent, Symbolic

_FIELDS = ("north", "east")

ThermalT = TypeVar("ThermalT", bound=AirComponent)


@dataclass(frozen=True)
class MeanWind(AirComponent):
    """Constant horizontal wind, the same everywhere and at all times [C].

    Not in the paper's experiments; soarbench adds it to test drift compensation. A mean wind alone
    changes only the ground track: the energy the reward counts uses the airspeed.

    Attributes:
        north: wind component towards north (m/s), i.e. air moving north.
        east: wind component towards east (m/s).
    """

    kind: ClassVar[str] = "mean_wind"

    north: float = 0.0
    east: float = 0.0

    def __post_init__(self) -> None:
        self.validate()

    def parameters(self) -> tuple[float, ...]:
        return (float(self.north), float(self.east))

    def parameter_names(self) -> tuple[str, ...]:
        return _FIELDS

    def validate(self) -> None:
        for name in _FIELDS:
            check_real(self.kind, name, getattr(self, name), "m/s")

    def wind(self, params: Symbolic, position: Symbolic, t: Symbolic) -> Symbolic:
        return ca.vertcat(params[0], params[1], 0)


def drifting(thermal: ThermalT, mean_wind: MeanWind) -> ThermalT:
    """A copy of ``thermal`` whose centre moves with ``mean_wind``: drift = wind [C].

    The convention of soarbench for thermals in a mean wind: a thermal is a column of rising air
    carried by the wind, so its centre drifts at the wind velocity (no lean with height, no lag
    of the thermal behind the wind). Combine the two in the air yourself, e.g.
    ``Air((drifting(BellThermal(), wind), wind))``; without the ``MeanWind`` component the centre
    drifts but the glider feels no wind.

    Args:
        thermal: any thermal with ``drift_north`` and ``drift_east`` fields.
        mean_wind: the wind it drifts with.

    Raises:
        TypeError: ``thermal`` has no drift fields.
    """
    names: set[str] = {f.name for f in dataclasses.fields(thermal)} if dataclasses.is_dataclass(thermal) else set()
    if not {"drift_north", "drift_east"} <= names:
        raise TypeError(f"{type(thermal).__name__} has no drift_north/drift_east fields to drift with "
                        "the wind")
    # a dataclass (checked above), which the type variable does not say
    return dataclasses.replace(thermal,  # type: ignore[type-var]
                               drift_north=float(mean_wind.north), drift_east=float(mean_wind.east))

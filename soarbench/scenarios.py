"""Scenarios: frozen, hashable descriptions of one flight to be flown.

A :class:`Scenario` is a value: airframe, air (thermals, turbulence, wind with their parameters),
start state, horizon, episode limits and seed. The environment, the harness and the optimal-control
references all take one, and its :meth:`Scenario.digest` names it in every stored result.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any

from soarbench.atmosphere.base import Air, AirComponent
from soarbench.model.airframe import DEFAULT_AIRFRAME, Airframe


@dataclass(frozen=True)
class StartState:
    """Where and how the glider starts (world frame x north, y east, h up; SI, angles in rad).

    Defaults are the paper's: h0 = 100 m, V0 = 8 m/s airspeed, theta = phi = psi = 0 [P];
    the training start (-50, -50) m [I].
    """

    x: float = -50.0
    y: float = -50.0
    h: float = 100.0
    airspeed: float = 8.0
    heading: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0

    def validate(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value):
                raise ValueError(f"start.{f.name} must be a finite number, got {value!r}")
        if self.h <= 0:
            raise ValueError(f"start.h must be > 0 m, got {self.h!r}")
        if self.airspeed <= 0:
            raise ValueError(f"start.airspeed must be > 0 m/s, got {self.airspeed!r}")


@dataclass(frozen=True)
class Scenario:
    """One flight to be flown: air, start, horizon, limits, airframe and seed.

    Episode limits are the paper's [P]: the episode ends when h < ``min_altitude`` (20 m), or the
    airspeed leaves [``min_airspeed``, ``max_airspeed``] = [5, 30] m/s; it is truncated at
    ``horizon`` = 100 s; there is no upper altitude limit.
    """

    name: str
    air: Air = field(default_factory=Air)
    start: StartState = field(default_factory=StartState)
    horizon: float = 100.0  # s [P]
    min_altitude: float = 20.0  # m [P]
    min_airspeed: float = 5.0  # m/s [P]
    max_airspeed: float = 30.0  # m/s [P]
    airframe: Airframe = DEFAULT_AIRFRAME
    seed: int = 0
    tags: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "tags", tuple(self.tags))
        self.start.validate()
        for name in ("horizon", "min_altitude", "min_airspeed", "max_airspeed"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"scenario.{name} must be a finite number, got {value!r}")
        if self.horizon <= 0 or self.horizon != int(self.horizon):
            raise ValueError(f"scenario.horizon must be a positive whole number of seconds, got {self.horizon!r}")
        if not 0 < self.min_airspeed < self.max_airspeed:
            raise ValueError(
                f"scenario.min_airspeed must be in (0, max_airspeed={self.max_airspeed}) m/s, "
                f"got {self.min_airspeed!r}"
            )
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"scenario.seed must be a non-negative integer, got {self.seed!r}")

    @property
    def steps(self) -> int:
        """Number of 1 s agent steps in a full episode."""
        return int(self.horizon)

    def with_seed(self, seed: int) -> Scenario:
        """The same scenario with every seeded component (turbulence) drawn from ``seed``."""
        components = tuple(
            dataclasses.replace(c, seed=seed) if _has_field(c, "seed") else c for c in self.air.components
        )
        return dataclasses.replace(self, air=Air(components), seed=seed)

    def mirrored(self) -> Scenario:
        """The mirror image y -> -y: start, heading, roll and every air component mirrored."""
        start = dataclasses.replace(
            self.start, y=-self.start.y, heading=-self.start.heading, roll=-self.start.roll
        )
        air = Air(tuple(c.mirrored() for c in self.air.components))
        return dataclasses.replace(self, name=f"{self.name}-mirrored", air=air, start=start)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready) that describes the scenario completely."""
        return {
            "name": self.name,
            "air": [component_to_dict(c) for c in self.air.components],
            "start": dataclasses.asdict(self.start),
            "horizon": self.horizon,
            "min_altitude": self.min_altitude,
            "min_airspeed": self.min_airspeed,
            "max_airspeed": self.max_airspeed,
            "airframe": self.airframe.as_dict(),
            "seed": self.seed,
            "tags": list(self.tags),
        }

    def digest(self) -> str:
        """Stable content hash (hex, 16 chars) of everything that changes the flight (not name/tags)."""
        data = self.to_dict()
        data.pop("name")
        data.pop("tags")
        canonical = json.dumps(data, sort_keys=True, separators=(",", ":"), default=_json_default)
        return hashlib.sha256(canonical.encode()).hexdigest()[:16]


def _has_field(obj: Any, name: str) -> bool:
    return dataclasses.is_dataclass(obj) and any(f.name == name for f in dataclasses.fields(obj))


def _json_default(value: Any) -> Any:
    if hasattr(value, "value"):  # enums
        return value.value
    raise TypeError(f"cannot serialise {value!r}")


def component_to_dict(component: AirComponent) -> dict[str, Any]:
    data = {"kind": component.kind}
    for f in dataclasses.fields(component):
        value = getattr(component, f.name)
        data[f.name] = value.value if hasattr(value, "value") else value
    return data

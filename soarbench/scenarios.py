"""Scenarios: frozen, hashable descriptions of the flights to be flown.

A :class:`Scenario` is a value: airframe, air (thermals, turbulence, wind with their parameters),
start state, horizon, episode limits and seed. The environment, the harness and the optimal-control
references all take one, and its :meth:`Scenario.digest` names it in every stored result.
:meth:`Scenario.to_dict` and :func:`scenario_from_dict` (also :meth:`Scenario.from_dict`) convert it
to and from plain JSON-ready data, losslessly.

Scenarios are flown in suites: :class:`soarbench.suite.Suite`, read from TOML files by
:func:`soarbench.suite_file.parse_suite` (the file format); the built-in suites and
:func:`~soarbench.suites.load_suite` are :mod:`soarbench.suites`.

Tags: [P] stated by the source paper, [I] inferred from it, [C] a choice of soarbench (``docs/spec.md``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from soarbench.atmosphere.base import Air, AirComponent
from soarbench.model.airframe import DEFAULT_AIRFRAME, MODEL_VERSION, Airframe
from soarbench.scenario_checks import (
    Where,
    air_from_data,
    airframe_from_data,
    check_keys,
    checked_number,
    checked_string,
    checked_table,
    construct_checked,
    show_value,
)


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

    ``name``, ``tags`` and ``description`` (free text, e.g. the paper's finding for a paper
    scenario) label the scenario; they do not change the flight and are left out of :meth:`digest`.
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
    description: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "tags", tuple(self.tags))
        self.start.validate()
        for name in ("horizon", "min_altitude", "min_airspeed", "max_airspeed"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"scenario.{name} must be a finite number, got {value!r}")
        if self.horizon <= 0 or self.horizon != int(self.horizon):
            raise ValueError(
                f"scenario.horizon must be a positive whole number of seconds, got {self.horizon!r}"
            )
        if not 0 < self.min_airspeed < self.max_airspeed:
            raise ValueError(
                f"scenario.min_airspeed must be in (0, max_airspeed={self.max_airspeed}) m/s, "
                f"got {self.min_airspeed!r}"
            )
        if not isinstance(self.seed, int) or not 0 <= self.seed <= 2**63 - 1:
            raise ValueError(f"scenario.seed must be an integer in [0, 2**63 - 1], got {self.seed!r}")
        if not isinstance(self.description, str):
            raise ValueError(f"scenario.description must be a string, got {self.description!r}")

    @property
    def steps(self) -> int:
        """Number of 1 s agent steps in a full episode."""
        return int(self.horizon)

    @property
    def seeded(self) -> bool:
        """Whether the seed changes the flight: some air component (turbulence) is drawn from it."""
        return any(_has_field(c, "seed") for c in self.air.components)

    def with_seed(self, seed: int) -> Scenario:
        """The same scenario with every seeded component (turbulence) drawn from ``seed``."""
        components = tuple(
            # every air component is a dataclass (AirComponent's contract), which the type does not say
            dataclasses.replace(c, seed=seed) if _has_field(c, "seed") else c  # type: ignore[type-var]
            for c in self.air.components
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
        """Plain data (JSON-ready) that describes the scenario completely; inverse: :meth:`from_dict`."""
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
            "description": self.description,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Scenario:
        """The scenario that :meth:`to_dict` describes (see :func:`scenario_from_dict`)."""
        return scenario_from_dict(data)

    def digest(self) -> str:
        """Stable content hash (hex, 16 chars) of everything that changes the flight.

        Not hashed: ``name``, ``tags`` and ``description``.
        """
        data = self.to_dict()
        for label in _LABEL_KEYS:
            data.pop(label)
        # the plant's equations are part of the flight: a new model version never reuses a stored row
        data["model_version"] = MODEL_VERSION
        # -0.0 and 0.0 are the same flight (a mirrored heading of 0 is -0.0): hash them alike
        canonical = json.dumps(_positive_zeros(data), sort_keys=True, separators=(",", ":"), default=_json_default)
        return hashlib.sha256(canonical.encode()).hexdigest()[:16]


_LABEL_KEYS = ("name", "tags", "description")


def _positive_zeros(value: Any) -> Any:
    """``value`` with every -0.0 (in nested dicts and lists) replaced by 0.0."""
    if isinstance(value, float):
        return 0.0 if value == 0.0 else value
    if isinstance(value, dict):
        return {k: _positive_zeros(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_positive_zeros(v) for v in value]
    return value


def _has_field(obj: Any, name: str) -> bool:
    return dataclasses.is_dataclass(obj) and any(f.name == name for f in dataclasses.fields(obj))


def _json_default(value: Any) -> Any:
    if hasattr(value, "value"):  # enums
        return value.value
    raise TypeError(f"cannot serialise {value!r}")


def component_to_dict(component: AirComponent) -> dict[str, Any]:
    data = {"kind": component.kind}
    for f in dataclasses.fields(component):  # type: ignore[arg-type]
        value = getattr(component, f.name)
        data[f.name] = value.value if hasattr(value, "value") else value
    return data


_DICT_KEYS = ("name", "air", "start", "horizon", "min_altitude", "min_airspeed", "max_airspeed",
              "airframe", "seed", "tags", "description")
_START_FIELDS = tuple(f.name for f in dataclasses.fields(StartState))


def scenario_from_dict(data: Mapping[str, Any]) -> Scenario:
    """The scenario described by ``data`` in :meth:`Scenario.to_dict`'s form (its exact inverse).

    ``from_dict(s.to_dict()) == s`` and the digest is unchanged (values are taken as given, not
    converted). Only ``name`` is required; a missing key takes the :class:`Scenario` default,
    missing airframe fields the default airframe's.

    Raises:
        SuiteError: one line naming the scenario and the field, for any unknown key or bad value.
    """
    where = Where(None, "scenario")
    if not isinstance(data, Mapping):
        raise where.error(f"must be a mapping, got {show_value(data)}")
    name = data.get("name")
    if not isinstance(name, str):
        raise where.error(f"name must be a string, got {show_value(name)}")
    where = Where(None, f"scenario {name!r}")
    check_keys(data, _DICT_KEYS, where)
    kwargs: dict[str, Any] = {"name": name}
    if "air" in data:
        kwargs["air"] = air_from_data(data["air"], where, from_file=False)
    if "start" in data:
        start = checked_table(data["start"], where, "start")
        check_keys(start, _START_FIELDS, where, "start")
        for key, value in start.items():
            checked_number(value, where, f"start.{key}", "")
        kwargs["start"] = construct_checked(StartState, dict(start), where)
    for key in ("horizon", "min_altitude", "min_airspeed", "max_airspeed"):
        if key in data:
            kwargs[key] = checked_number(data[key], where, key, "", keep_int=True)
    if "airframe" in data:
        kwargs["airframe"] = airframe_from_data(data["airframe"], where, from_file=False)
    if "seed" in data:
        seed = data["seed"]
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise where.error(f"seed must be a non-negative integer, got {show_value(seed)}")
        kwargs["seed"] = seed
    if "tags" in data:
        tags = data["tags"]
        if not isinstance(tags, list | tuple) or not all(isinstance(t, str) for t in tags):
            raise where.error(f"tags must be a list of strings, got {show_value(tags)}")
        kwargs["tags"] = tuple(tags)
    if "description" in data:
        kwargs["description"] = checked_string(data["description"], where, "description")
    return construct_checked(Scenario, kwargs, where)

"""Scenarios and scenario suites: frozen, hashable descriptions of the flights to be flown.

A :class:`Scenario` is a value: airframe, air (thermals, turbulence, wind with their parameters),
start state, horizon, episode limits and seed. The environment, the harness and the optimal-control
references all take one, and its :meth:`Scenario.digest` names it in every stored result.
:meth:`Scenario.to_dict` and :func:`scenario_from_dict` (also :meth:`Scenario.from_dict`) convert it
to and from plain JSON-ready data, losslessly.

A :class:`Suite` is a named, ordered set of scenarios, each with the seeds it is flown with. Suites
are TOML files: the built-in ones ship in the package :mod:`soarbench.suites` (``paper``, the source
paper's Tables 2-6, and ``general``, soarbench's own benchmark), whose :func:`load_suite` (re-exported
here, as is :func:`list_suites`) takes either a built-in name or the path of a user's file.

Suite file format
-----------------

TOML (read with the standard library's ``tomllib``); every key is checked, and an unknown key is an
error (with a "did you mean" hint), so a typo cannot pass silently::

    [suite]
    name = "my-suite"                  # required: letters, digits, and _ . + -
    description = "what it is for"     # optional

    [suite.defaults]                   # optional: any scenario key except name; a scenario's own
    h = 100.0                          # value replaces the default (lists are not merged)
    horizon = 100

    [suite.sub_suites]                 # optional: sub-suite name -> description
    "my-suite-strong" = "strong thermals only"

    [[scenario]]                       # one table per scenario, in order
    name = "strong-near"               # required, unique in the file
    tags = ["easy", "benchmarking"]    # optional list of names
    description = "free text"          # optional
    sub_suite = "my-suite-strong"      # optional: must be declared in [suite.sub_suites]
    x = -50.0                          # start north (m)       } missing start fields take
    y = -50.0                          # start east (m)        } StartState's defaults: the
    h = 100.0                          # start altitude (m)    } paper's (-50, -50) m, 100 m,
    airspeed = 8.0                     # start airspeed (m/s)  } 8 m/s, wings level, heading +x
    heading_deg = 0.0                  # degrees in the file (0 = +x = north, 90 = east) ...
    roll_deg = 0.0                     # ... radians in the Scenario (roll > 0: right wing down)
    pitch_deg = 0.0
    horizon = 100                      # s, a positive whole number
    min_altitude = 20.0                # episode limits (defaults: the paper's 20 m, 5 and 30 m/s)
    min_airspeed = 5.0
    max_airspeed = 30.0
    seeds = [0, 1, 2]                  # the seeds to fly it with ... or n_seeds = 3 (= 0, 1, 2);
                                       # neither: [0]

    [[scenario.air]]                   # the air: components, summed, in order (none: still air)
    kind = "bell_thermal"              # a built-in kind or a plug-in's (soarbench.atmosphere.registry)
    w_max = 6.0                        # that component's fields (see its class), SI units
    radius = 80.0

    [[scenario.air]]
    kind = "mean_wind"
    north = 3.0

    [[scenario.air]]
    kind = "bell_thermal"
    x = 200.0
    drifting = true                    # move with the scenario's one mean_wind (any component with

    [[scenario.air]]                   # drift_north/drift_east: thermals, and Dryden's frozen field)
    kind = "dryden"                    # seeded components (turbulence) take their seed from the
    intensity = "light"                # scenario's seeds, never from a `seed` key
    drifting = true                    # Taylor's frozen turbulence moves with the air [C]

    [scenario.airframe]                # optional: fields overriding the default EasyGlider 4;
    name = "heavier-easyglider"        # `name` is required once anything else changes
    mass = 1.2

Numbers: integers are accepted where a float is expected and become floats (``radius = 50`` and
``radius = 50.0`` give the same scenario and digest); booleans are never numbers; NaN and inf are
rejected. Seeds are non-negative integers, without repeats; ``n_seeds`` is at most 10000.

Every problem raises :class:`SuiteError` (a ``ValueError``) with one line naming the file, the
scenario and the field, and what is allowed, e.g.
``general.toml: scenario 'wide-weak' air[0].radius must be a finite number > 0 m, got -5.0``.

Loaded suites: ``Suite.entries`` is a tuple of :class:`SuiteEntry`, a named tuple
``(scenario, seeds)`` (so ``for scenario, seeds in suite.entries`` works); each entry's scenario
carries ``seed = seeds[0]``, and :meth:`SuiteEntry.flights` gives the scenario once per seed
(:meth:`Scenario.with_seed`). ``Suite.scenarios`` is the tuple of the entries' scenarios,
``Suite.sub_suites`` a tuple of :class:`SubSuite` ``(name, description, scenario_names)``.

Names: :func:`load_suite` reads a string that is a built-in name (``paper``, ``paper-t3``, ...) as
the built-in suite, anything else as a file path; ``load_suite(path, sub_suite=...)`` selects a
sub-suite of a user's file, :meth:`Suite.with_tag` the scenarios with a tag. Scenarios of identical
physics (e.g. ``t2-start-sw``, ``t3-x0-m50`` and ``t4-wmax-8`` of the paper suite) share one digest.

Tags: [P] stated by the source paper, [I] inferred from it, [C] a choice of soarbench (``docs/spec.md``).
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import numbers
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple

from soarbench import ranges
from soarbench.atmosphere import ComponentLoadError, MeanWind, component_class, component_kinds, drifting
from soarbench.atmosphere.base import Air, AirComponent
from soarbench.model.airframe import DEFAULT_AIRFRAME, MODEL_VERSION, Airframe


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


# --------------------------------------------------------------------------------------------------
# errors and value checks shared by the suite loader and scenario_from_dict


class SuiteError(ValueError):
    """A suite file or scenario description is invalid; the message is one line.

    It names the file (when there is one), the scenario and the field, and says what is allowed.
    """

    def __init__(self, message: str) -> None:
        super().__init__(message.replace("\r", "\\r").replace("\n", "\\n"))


_NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,99}")
_NAME_RULE = "a name of 1-100 letters, digits and _ . + - (starting with a letter or digit)"
MAX_SEEDS = 10_000


def _show(value: object) -> str:
    """``repr`` for messages: floats without numpy's wrapper, long values cut short."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool | numbers.Integral):
        text = repr(float(value))
    elif isinstance(value, bool):
        text = "true" if value else "false"
    else:
        text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


class _Where:
    """Prefix of error messages: the source file (or none) and the scope inside it."""

    def __init__(self, source: str | None, scope: str) -> None:
        self.source = source
        self.scope = scope

    def error(self, what: str) -> SuiteError:
        """``what`` starts with the field path, e.g. ``"h must be > 0 m, got -1.0"``."""
        head = f"{self.source}: " if self.source else ""
        scope = f"{self.scope} " if self.scope else ""
        return SuiteError(f"{head}{scope}{what}")

    def within(self, scope: str) -> _Where:
        return _Where(self.source, scope)


def _is_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _number(value: object, where: _Where, name: str, unit: str, *, low: float | None = None,
            high: float | None = None, low_open: bool = False, keep_int: bool = False) -> float:
    """A finite number within the bounds (as float unless ``keep_int``), or a SuiteError.

    The check is :func:`soarbench.ranges.check_number`, the one range check of soarbench.
    """
    try:
        ranges.check_number(name, value, unit, low=low, high=high, low_open=low_open, show=_show)
    except ValueError as error:
        raise where.error(str(error)) from None
    return value if keep_int else float(value)  # type: ignore[arg-type,return-value]  # check_number: a real


def _physical(value: object, where: _Where, name: str, bounds: ranges.Range, keep_int: bool = False) -> float:
    """A number within its physical range (:mod:`soarbench.ranges`), or a SuiteError."""
    return _number(value, where, name, bounds.unit, low=bounds.low, high=bounds.high, low_open=bounds.low_open,
                   keep_int=keep_int)


def _string(value: object, where: _Where, name: str) -> str:
    if not isinstance(value, str):
        raise where.error(f"{name} must be a string, got {_show(value)}")
    return value


def _name(value: object, where: _Where, name: str) -> str:
    if not (isinstance(value, str) and _NAME_PATTERN.fullmatch(value)):
        raise where.error(f"{name} must be {_NAME_RULE}, got {_show(value)}")
    return value


def _table(value: object, where: _Where, name: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise where.error(f"{name} must be a table, got {_show(value)}")
    return value


def _check_keys(table: Mapping[str, Any], allowed: Sequence[str], where: _Where, path: str = "") -> None:
    """Raise for the first key not in ``allowed``, with a "did you mean" hint and the allowed keys."""
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), list(allowed), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            owner = f"{path} has" if path else ("has" if where.scope else "top level has")
            raise where.error(f"{owner} unknown key {_show(key)}{hint}; "
                              f"allowed: {', '.join(sorted(allowed))}")


def _seed_list(value: object, where: _Where, name: str) -> tuple[int, ...]:
    if not isinstance(value, list | tuple) or not value:
        raise where.error(f"{name} must be a non-empty list of non-negative integers, got {_show(value)}")
    if len(value) > MAX_SEEDS:
        raise where.error(f"{name} must hold at most {MAX_SEEDS} seeds, got {len(value)}")
    seen: set[int] = set()
    for i, seed in enumerate(value):
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise where.error(f"{name}[{i}] must be a non-negative integer, got {_show(seed)}")
        if seed > ranges.SEED_MAX:
            raise where.error(f"{name}[{i}] must be < 2**63 (a seed is stored as a 64-bit integer), got {seed}")
        if seed in seen:
            raise where.error(f"{name}[{i}] repeats seed {seed}; each seed may appear once")
        seen.add(seed)
    return tuple(value)


# --------------------------------------------------------------------------------------------------
# air components and airframes


def _field_kind(annotation: object) -> str:
    """'bool', 'int', 'float' or '' (anything else) from a dataclass field's (string) annotation."""
    text = annotation if isinstance(annotation, str) else getattr(annotation, "__name__", repr(annotation))
    parts = {part.strip() for part in text.split("|")} - {"None"}
    if parts == {"bool"}:
        return "bool"
    if parts == {"int"}:
        return "int"
    if parts == {"float"}:
        return "float"
    return ""


def _rewrite_component_message(message: str, kind: str, path: str) -> str:
    """``bell_thermal.radius must ...`` -> ``air[0].radius must ...``."""
    if message.startswith(f"{kind}."):
        return f"{path}.{message[len(kind) + 1:]}"
    return f"{path} ({kind}): {message}"


def _component(data: object, where: _Where, path: str, *, from_file: bool) -> tuple[AirComponent, bool]:
    """One air component from a table; returns it and whether it asked to drift with the wind.

    ``from_file``: suite-file rules (integers become floats for float fields, no ``seed`` key,
    ``drifting`` allowed); otherwise :meth:`Scenario.to_dict`'s (values as given, ``seed`` allowed).
    """
    table = _table(data, where, path)
    cls = _component_class(table, where, path)
    kind = table["kind"]
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    _check_keys(table, _component_keys(table, fields, where, path, from_file=from_file), where, path)
    values, wants_drift = _component_values(table, fields, where, path, from_file=from_file)
    try:  # the component's own checks come first: their messages give the allowed range
        component = cls(**values)
    except (ValueError, TypeError) as exc:
        raise where.error(_rewrite_component_message(str(exc), kind, path)) from None
    for key, value in values.items():  # a net for float fields a component does not check itself
        optional = value is None and "None" in str(fields[key].type)
        if _field_kind(fields[key].type) == "float" and not optional and not _is_number(value):
            raise where.error(f"{path}.{key} must be a finite number, got {_show(value)}")
        if from_file and _is_number(value) and _field_kind(fields[key].type) in ("float", "int", ""):
            _physical(value, where, f"{path}.{key}", ranges.air_range(key), keep_int=True)  # physical range
    return component, wants_drift


def _component_class(table: Mapping[str, Any], where: _Where, path: str) -> type[AirComponent]:
    """The class of the table's ``kind``: a built-in kind or a plug-in of the entry-point group soarbench.air."""
    if "kind" not in table:
        raise where.error(f"{path}.kind is missing; known kinds: {', '.join(component_kinds())}")
    kind = table["kind"]
    try:
        cls = component_class(kind) if isinstance(kind, str) else None
    except KeyError:
        cls = None
    except ComponentLoadError as exc:
        raise where.error(f"{path}.kind: {exc}") from None
    if cls is None:
        raise where.error(f"{path}.kind must be one of {', '.join(component_kinds())}, got {_show(kind)}")
    return cls


def _component_keys(table: Mapping[str, Any], fields: dict[str, dataclasses.Field[Any]], where: _Where, path: str,
                    *, from_file: bool) -> list[str]:
    """The keys a component's table may hold: ``kind`` and its fields; in a suite file not ``seed`` (refused
    with its reason when present) and, for a component that can drift, ``drifting``."""
    allowed = ["kind", *fields]
    if from_file:
        if "seed" in fields:
            allowed.remove("seed")
            if "seed" in table:
                raise where.error(f"{path}.seed is not allowed in a suite file: a component's seed comes "
                                  "from the scenario's `seeds` or `n_seeds`")
        if {"drift_north", "drift_east"} <= set(fields):
            allowed.append("drifting")
    return allowed


def _component_values(table: Mapping[str, Any], fields: dict[str, dataclasses.Field[Any]], where: _Where, path: str,
                      *, from_file: bool) -> tuple[dict[str, Any], bool]:
    """(the constructor's arguments from the table, each of the type its field declares; whether the table
    asks to drift with the wind)."""
    wants_drift = False
    values: dict[str, Any] = {}
    for key, value in table.items():
        if key == "kind":
            continue
        if key == "drifting":
            if not isinstance(value, bool):
                raise where.error(f"{path}.drifting must be true or false, got {_show(value)}")
            wants_drift = value
            continue
        field_kind = _field_kind(fields[key].type)
        if field_kind == "bool" and not isinstance(value, bool):
            raise where.error(f"{path}.{key} must be true or false, got {_show(value)}")
        if field_kind == "int" and (not isinstance(value, int) or isinstance(value, bool)):
            raise where.error(f"{path}.{key} must be an integer, got {_show(value)}")
        if field_kind == "float" and from_file and _is_number(value):
            value = float(value)
        values[key] = value
    if wants_drift and ({"drift_north", "drift_east"} & set(values)):
        raise where.error(f"{path}.drifting: give drifting = true or drift_north/drift_east, not both")
    return values, wants_drift


def _air(data: object, where: _Where, *, from_file: bool) -> Air:
    if not isinstance(data, list | tuple):
        raise where.error(f"air must be a list of component tables, got {_show(data)}")
    built = [_component(item, where, f"air[{i}]", from_file=from_file) for i, item in enumerate(data)]
    if any(wants for _, wants in built):
        winds = [c for c, _ in built if isinstance(c, MeanWind)]
        if len(winds) != 1:
            first = next(i for i, (_, wants) in enumerate(built) if wants)
            raise where.error(f"air[{first}].drifting needs exactly one mean_wind component in the "
                              f"scenario's air, found {len(winds)}")
        components = tuple(drifting(c, winds[0]) if wants else c for c, wants in built)
    else:
        components = tuple(c for c, _ in built)
    try:
        return Air(components)
    except (ValueError, TypeError) as exc:  # components validate on construction; kept as a net
        raise where.error(f"air: {exc}") from None


_AIRFRAME_FIELDS = {f.name: f for f in dataclasses.fields(Airframe)}


def _airframe(data: object, where: _Where, *, from_file: bool) -> Airframe:
    """An airframe: the default's fields, overridden by the table's."""
    table = _table(data, where, "airframe")
    _check_keys(table, list(_AIRFRAME_FIELDS), where, "airframe")
    values: dict[str, Any] = {}
    for key, value in table.items():
        if key in ("name", "source"):
            values[key] = _string(value, where, f"airframe.{key}")
        else:
            value = _number(value, where, f"airframe.{key}", "", keep_int=not from_file)
            if from_file:
                _physical(value, where, f"airframe.{key}", ranges.airframe_range(key))
            values[key] = value
    changed = {k for k, v in values.items()
               if k not in ("name", "source") and v != getattr(DEFAULT_AIRFRAME, k)}
    if from_file and changed and values.get("name", DEFAULT_AIRFRAME.name) == DEFAULT_AIRFRAME.name:
        raise where.error(f"airframe.name must be given (and differ from {DEFAULT_AIRFRAME.name!r}) when "
                          f"the airframe changes ({', '.join(sorted(changed))})")
    try:
        airframe = dataclasses.replace(DEFAULT_AIRFRAME, **values)
    except (ValueError, TypeError) as exc:
        raise where.error(str(exc)) from None
    return DEFAULT_AIRFRAME if airframe == DEFAULT_AIRFRAME else airframe


# --------------------------------------------------------------------------------------------------
# scenario <-> plain data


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
    where = _Where(None, "scenario")
    if not isinstance(data, Mapping):
        raise where.error(f"must be a mapping, got {_show(data)}")
    name = data.get("name")
    if not isinstance(name, str):
        raise where.error(f"name must be a string, got {_show(name)}")
    where = _Where(None, f"scenario {name!r}")
    _check_keys(data, _DICT_KEYS, where)
    kwargs: dict[str, Any] = {"name": name}
    if "air" in data:
        kwargs["air"] = _air(data["air"], where, from_file=False)
    if "start" in data:
        start = _table(data["start"], where, "start")
        _check_keys(start, _START_FIELDS, where, "start")
        for key, value in start.items():
            _number(value, where, f"start.{key}", "")
        kwargs["start"] = _construct(StartState, dict(start), where)
    for key in ("horizon", "min_altitude", "min_airspeed", "max_airspeed"):
        if key in data:
            kwargs[key] = _number(data[key], where, key, "", keep_int=True)
    if "airframe" in data:
        kwargs["airframe"] = _airframe(data["airframe"], where, from_file=False)
    if "seed" in data:
        seed = data["seed"]
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise where.error(f"seed must be a non-negative integer, got {_show(seed)}")
        kwargs["seed"] = seed
    if "tags" in data:
        tags = data["tags"]
        if not isinstance(tags, list | tuple) or not all(isinstance(t, str) for t in tags):
            raise where.error(f"tags must be a list of strings, got {_show(tags)}")
        kwargs["tags"] = tuple(tags)
    if "description" in data:
        kwargs["description"] = _string(data["description"], where, "description")
    return _construct(Scenario, kwargs, where)


def _construct(cls: type, kwargs: dict[str, Any], where: _Where) -> Any:
    """``cls(**kwargs)``, its ValueError ("start.h must ...", "scenario.horizon must ...") as a SuiteError."""
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as exc:
        message = str(exc)
        if message.startswith("scenario."):
            message = message[len("scenario."):]
        raise where.error(message) from None


# --------------------------------------------------------------------------------------------------
# suites


class SuiteEntry(NamedTuple):
    """One scenario of a suite and the seeds it is flown with: ``scenario, seeds = entry``.

    Attributes:
        scenario: the scenario; in a :class:`Suite` it carries ``seed = seeds[0]``.
        seeds: non-empty tuple of distinct non-negative integers.
    """

    scenario: Scenario
    seeds: tuple[int, ...] = (0,)

    def flights(self) -> tuple[Scenario, ...]:
        """The scenario once per seed, each with :meth:`Scenario.with_seed` applied."""
        return tuple(self.scenario.with_seed(seed) for seed in self.seeds)


class SubSuite(NamedTuple):
    """A named part of a suite: its description and the names of its scenarios, in file order."""

    name: str
    description: str
    scenario_names: tuple[str, ...]


@dataclass(frozen=True)
class Suite:
    """A named, ordered set of scenarios with their seeds (built-in or loaded from a TOML file).

    Attributes:
        name: the suite's (or sub-suite's) name.
        description: what it is for.
        entries: the scenarios in file order, each with its seeds: a tuple of :class:`SuiteEntry`
            ``(scenario, seeds)``. Plain ``(scenario, seeds)`` pairs are accepted; on construction
            the seeds are checked and each scenario gets ``seed = seeds[0]``.
        sub_suites: the sub-suites declared, in file order (:class:`SubSuite`).
        source: where it was loaded from (built-in file name or path; "" if built in code).
    """

    name: str
    description: str = ""
    entries: tuple[SuiteEntry, ...] = ()
    sub_suites: tuple[SubSuite, ...] = ()
    source: str = ""

    def __post_init__(self) -> None:
        entries = []
        seen: set[str] = set()
        for entry in self.entries:
            if not (isinstance(entry, tuple) and len(entry) == 2 and isinstance(entry[0], Scenario)):
                raise SuiteError(f"suite {self.name!r}: each entry must be (scenario, seeds), "
                                 f"got {_show(entry)}")
            scenario, seeds = entry
            where = _Where(None, f"suite {self.name!r}: scenario {scenario.name!r}")
            seeds = _seed_list(list(seeds) if isinstance(seeds, Sequence) else seeds, where, "seeds")
            if scenario.name in seen:
                raise SuiteError(f"suite {self.name!r}: duplicate scenario name {scenario.name!r}")
            seen.add(scenario.name)
            entries.append(SuiteEntry(scenario.with_seed(seeds[0]), seeds))
        object.__setattr__(self, "entries", tuple(entries))
        subs = tuple(SubSuite(name, text, tuple(names)) for name, text, names in self.sub_suites)
        for sub in subs:
            missing = [n for n in sub.scenario_names if n not in seen]
            if missing:
                raise SuiteError(f"suite {self.name!r}: sub-suite {sub.name!r} names unknown scenario "
                                 f"{missing[0]!r}")
        object.__setattr__(self, "sub_suites", subs)

    @property
    def scenarios(self) -> tuple[Scenario, ...]:
        """The entries' scenarios (each with its first seed)."""
        return tuple(entry.scenario for entry in self.entries)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(entry.scenario.name for entry in self.entries)

    def __len__(self) -> int:
        return len(self.entries)

    def __contains__(self, name: object) -> bool:
        return name in self.names

    def __getitem__(self, name: str) -> SuiteEntry:
        """The entry of the scenario called ``name``."""
        for entry in self.entries:
            if entry.scenario.name == name:
                return entry
        raise KeyError(f"suite {self.name!r} has no scenario {name!r}")

    def seeds(self, name: str) -> tuple[int, ...]:
        """The seeds of the scenario called ``name``."""
        return self[name].seeds

    def flights(self) -> tuple[Scenario, ...]:
        """Every (scenario, seed) pair of the suite as a seeded scenario, in order."""
        return tuple(flight for entry in self.entries for flight in entry.flights())

    def with_tag(self, tag: str) -> Suite:
        """The entries whose scenario has ``tag``, as a suite named ``name[tag]`` (no sub-suites)."""
        entries = tuple(e for e in self.entries if tag in e.scenario.tags)
        return Suite(name=f"{self.name}[{tag}]", description=self.description, entries=entries,
                     source=self.source)

    def sub_suite(self, name: str) -> Suite:
        """The entries of sub-suite ``name``, as a suite of that name.

        Raises:
            SuiteError: no such sub-suite (the message lists the declared ones).
        """
        declared = {sub.name: sub for sub in self.sub_suites}
        if name not in declared:
            known = ", ".join(declared) or "none"
            raise SuiteError(f"{self.source or self.name}: no sub-suite {name!r}; declared: {known}")
        sub = declared[name]
        entries = tuple(e for e in self.entries if e.scenario.name in sub.scenario_names)
        return Suite(name=name, description=sub.description or self.description, entries=entries,
                     sub_suites=(sub,), source=self.source)

    def parts(self) -> tuple[Suite, ...]:
        """The suite as it is flown and stored: every scenario exactly once, under a suite name.

        A scenario of a sub-suite belongs to that sub-suite (so the paper suite is flown as
        ``paper-t2`` ... ``paper-t6``, each record naming its table); a scenario that joins no
        sub-suite belongs to the suite itself. Parts come in the order their first scenario has in
        the file. A suite without sub-suites is one part: itself.
        """
        # a selected sub-suite (load_suite("paper-t2")) declares itself: it is its own one part
        owner = {name: sub.name for sub in self.sub_suites if sub.name != self.name for name in sub.scenario_names}
        if not owner:
            return (self,)
        order = list(dict.fromkeys(owner.get(entry.scenario.name, self.name) for entry in self.entries))
        parts = []
        for part in order:
            if part != self.name:
                parts.append(self.sub_suite(part))
                continue
            rest = tuple(e for e in self.entries if e.scenario.name not in owner)
            parts.append(Suite(name=self.name, description=self.description, entries=rest, source=self.source))
        return tuple(parts)


_TOP_KEYS = ("suite", "scenario")
_SUITE_KEYS = ("name", "description", "defaults", "sub_suites")
_SCENARIO_KEYS = ("name", "description", "tags", "sub_suite", "x", "y", "h", "airspeed", "heading_deg",
                  "roll_deg", "pitch_deg", "horizon", "min_altitude", "min_airspeed", "max_airspeed",
                  "seeds", "n_seeds", "air", "airframe")
_DEFAULT_KEYS = tuple(k for k in _SCENARIO_KEYS if k != "name")
_START_KEYS = {"x": "x", "y": "y", "h": "h", "airspeed": "airspeed", "heading_deg": "heading",
               "roll_deg": "roll", "pitch_deg": "pitch"}

MAX_HORIZON = 86_400.0  # s: one day


def _parse_fields(table: Mapping[str, Any], where: _Where) -> dict[str, Any]:
    """Check and convert one scenario table (or the defaults) key by key; returns converted values.

    ``n_seeds = N`` arrives as ``seeds = (0, ..., N - 1)``; a key without a parser (refused by the
    caller's key check) is left out."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        parser = _FIELD_PARSERS.get(key)
        if parser is not None:
            out["seeds" if key == "n_seeds" else key] = parser(value, where, key)
    if "seeds" in table and "n_seeds" in table:
        raise where.error("seeds: give seeds or n_seeds, not both")
    return out


def _tags(value: object, where: _Where, key: str) -> tuple[str, ...]:
    if not isinstance(value, list):
        raise where.error(f"tags must be a list of names, got {_show(value)}")
    for i, tag in enumerate(value):
        _name(tag, where, f"tags[{i}]")
    return tuple(dict.fromkeys(value))


def _horizon(value: object, where: _Where, key: str) -> float:
    seconds = _number(value, where, key, "s", low=1.0, high=MAX_HORIZON)
    if seconds != int(seconds):
        raise where.error(f"horizon must be a whole number of seconds, got {_show(value)}")
    return seconds


def _n_seeds(value: object, where: _Where, key: str) -> tuple[int, ...]:
    if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= MAX_SEEDS:
        raise where.error(f"n_seeds must be an integer in [1, {MAX_SEEDS}], got {_show(value)}")
    return tuple(range(value))


def _in_physical_range(value: object, where: _Where, key: str) -> float:
    return _physical(value, where, key, ranges.SCENARIO[key])


def _heading(value: object, where: _Where, key: str) -> float:
    return _number(value, where, key, "deg", low=-360.0, high=360.0)


def _attitude(value: object, where: _Where, key: str) -> float:
    return _number(value, where, key, "deg", low=-89.0, high=89.0)


def _file_air(value: object, where: _Where, key: str) -> Air:
    return _air(value, where, from_file=True)


def _file_airframe(value: object, where: _Where, key: str) -> Airframe:
    return _airframe(value, where, from_file=True)


# how each key of a scenario table (or the defaults) is checked and converted
_FIELD_PARSERS: dict[str, Callable[[Any, _Where, str], Any]] = {
    "name": _name, "description": _string, "sub_suite": _name, "tags": _tags,
    **dict.fromkeys(("x", "y", "h", "airspeed", "min_altitude", "min_airspeed", "max_airspeed"), _in_physical_range),
    "heading_deg": _heading, "roll_deg": _attitude, "pitch_deg": _attitude, "horizon": _horizon,
    "seeds": _seed_list, "n_seeds": _n_seeds, "air": _file_air, "airframe": _file_airframe,
}


def _scenario_entry(defaults: Mapping[str, Any], own: dict[str, Any], where: _Where,
                    declared: Mapping[str, str]) -> tuple[SuiteEntry, str]:
    merged = {**defaults, **own}
    start = StartState()
    start_values = {}
    for key, attribute in _START_KEYS.items():
        if key in merged:
            value = merged[key]
            start_values[attribute] = math.radians(value) if key.endswith("_deg") else value
    start = dataclasses.replace(start, **start_values)
    kwargs: dict[str, Any] = {"name": merged["name"], "start": start}
    for key in ("air", "airframe", "description", "tags", "horizon", "min_altitude", "min_airspeed",
                "max_airspeed"):
        if key in merged:
            kwargs[key] = merged[key]
    limits = {k: kwargs.get(k, getattr(_DEFAULT_SCENARIO, k))
              for k in ("min_altitude", "min_airspeed", "max_airspeed")}
    if limits["min_airspeed"] >= limits["max_airspeed"]:
        raise where.error(f"min_airspeed must be < max_airspeed = {limits['max_airspeed']:g} m/s, "
                          f"got {limits['min_airspeed']:g}")
    if start.h < limits["min_altitude"]:
        raise where.error(f"h must be >= min_altitude = {limits['min_altitude']:g} m (else the episode "
                          f"ends at once), got {start.h:g}")
    if not limits["min_airspeed"] <= start.airspeed <= limits["max_airspeed"]:
        raise where.error(f"airspeed must be in [min_airspeed, max_airspeed] = [{limits['min_airspeed']:g}, "
                          f"{limits['max_airspeed']:g}] m/s (else the episode ends at once), "
                          f"got {start.airspeed:g}")
    sub_suite = merged.get("sub_suite", "")
    if sub_suite and sub_suite not in declared:
        known = ", ".join(declared) or "none; declare them in [suite.sub_suites]"
        raise where.error(f"sub_suite must be one of the sub-suites declared in [suite.sub_suites] "
                          f"({known}), got {sub_suite!r}")
    scenario = _construct(Scenario, kwargs, where)
    return SuiteEntry(scenario, merged.get("seeds", (0,))), sub_suite  # Suite sets seed = seeds[0]


_DEFAULT_SCENARIO = Scenario("default")


MAX_SUITE_BYTES = 1_000_000  # a suite file is at most 1 MB (the paper suite is 10 KB)
MAX_TOML_DEPTH = 16  # parts of one dotted key / [table.header], and nesting of arrays and inline tables


def _check_toml_depth(text: str, where: _Where) -> None:
    """Refuse, before parsing, a key of more than MAX_TOML_DEPTH parts or values nested deeper.

    The standard library's TOML parser is quadratic in the parts of a dotted key (100,000 parts in
    200 KB stalled the CLI for minutes) and recursive in nesting. A lexical scan: strings and comments
    are skipped; a '.' between two digits is a float's, any other '.' outside strings joins key parts.
    """
    depth = dots = 0
    line_number = 1
    index, length = 0, len(text)
    while index < length:
        char = text[index]
        if char == "\n":
            line_number += 1
            dots = 0
        elif char == "#":
            end = text.find("\n", index)
            index = length if end < 0 else end
            continue
        elif char in "\"'":
            triple = text.startswith(char * 3, index)
            quote = char * 3 if triple else char
            cursor = index + len(quote)
            while True:
                end = text.find(quote, cursor)
                if end < 0:
                    return  # unterminated: tomllib reports it
                if char == '"' and not triple and text.count("\\", cursor, end) and _escaped(text, end):
                    cursor = end + 1
                    continue
                if char == '"' and triple and _escaped(text, end):
                    cursor = end + 1
                    continue
                break
            line_number += text.count("\n", index, end)
            index = end + len(quote)
            continue
        elif char in "[{":
            depth += 1
            if depth > MAX_TOML_DEPTH:
                raise where.error(f"line {line_number}: arrays or tables nested more than {MAX_TOML_DEPTH} deep")
        elif char in "]}":
            depth = max(0, depth - 1)
        elif char == ".":
            float_dot = 0 < index < length - 1 and text[index - 1].isdigit() and text[index + 1].isdigit()
            if not float_dot:
                dots += 1
                if dots >= MAX_TOML_DEPTH:
                    raise where.error(f"line {line_number}: a key of more than {MAX_TOML_DEPTH} dotted parts")
        index += 1


def _escaped(text: str, position: int) -> bool:
    """Whether the character at ``position`` is escaped by an odd number of backslashes."""
    count = 0
    while position - count - 1 >= 0 and text[position - count - 1] == "\\":
        count += 1
    return count % 2 == 1


def parse_suite(text: str | bytes, source: str = "<string>") -> Suite:
    """A suite from the text of a suite file (format: module docstring); ``source`` names it in errors.

    Raises:
        SuiteError: one line, for any problem (syntax, unknown key, bad value, duplicate name).
    """
    where = _Where(source, "")
    document = _toml_document(text, where)
    _check_keys(document, _TOP_KEYS, where)
    if "suite" not in document:
        raise where.error('[suite] table is missing (it needs at least name = "...")')
    suite_table = _table(document["suite"], where, "suite")
    _check_keys(suite_table, _SUITE_KEYS, where, "suite")
    if "name" not in suite_table:
        raise where.error("suite.name is missing")
    name = _name(suite_table["name"], where, "suite.name")
    description = _string(suite_table.get("description", ""), where, "suite.description")

    declared: dict[str, str] = {}
    if "sub_suites" in suite_table:
        for key, value in _table(suite_table["sub_suites"], where, "suite.sub_suites").items():
            _name(key, where, "suite.sub_suites key")
            if key == name:
                raise where.error(f"suite.sub_suites.{key} must differ from the suite's own name")
            declared[key] = _string(value, where, f"suite.sub_suites.{key}")

    defaults: dict[str, Any] = {}
    if "defaults" in suite_table:
        table = _table(suite_table["defaults"], where, "suite.defaults")
        defaults_where = where.within("suite.defaults")
        _check_keys(table, _DEFAULT_KEYS, defaults_where)
        defaults = _parse_fields(table, defaults_where)

    entries, members = _scenario_entries(document.get("scenario"), defaults, declared, where)
    for sub, names in members.items():
        if not names:
            raise where.error(f"suite.sub_suites.{sub} has no scenario (set sub_suite = {sub!r} on some)")
    sub_suites = tuple(SubSuite(sub, declared[sub], tuple(names)) for sub, names in members.items())
    return Suite(name=name, description=description, entries=tuple(entries), sub_suites=sub_suites,
                 source=source)


def _toml_document(text: str | bytes, where: _Where) -> dict[str, Any]:
    """The TOML document of a suite file's text: UTF-8, at most MAX_SUITE_BYTES characters, nested at most
    MAX_TOML_DEPTH deep, valid TOML; else a SuiteError."""
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise where.error(f"not UTF-8 text (byte {exc.start})") from None
    if len(text) > MAX_SUITE_BYTES:
        raise where.error(f"the suite file is {len(text):,} characters, over the limit of {MAX_SUITE_BYTES:,}")
    _check_toml_depth(text, where)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise where.error(f"TOML syntax error: {exc}") from None
    except RecursionError:
        raise where.error("TOML syntax error: values nested too deeply") from None


def _scenario_entries(scenarios: object, defaults: Mapping[str, Any], declared: Mapping[str, str],
                      where: _Where) -> tuple[list[SuiteEntry], dict[str, list[str]]]:
    """(the entries of the ``[[scenario]]`` tables, in file order; each declared sub-suite's scenario names)."""
    if scenarios is None or scenarios == []:
        raise where.error("needs at least one [[scenario]] table")
    if not isinstance(scenarios, list):
        raise where.error(f"scenario must be an array of tables ([[scenario]]), got {_show(scenarios)}")
    entries: list[SuiteEntry] = []
    members: dict[str, list[str]] = {sub: [] for sub in declared}
    seen: dict[str, int] = {}
    for index, item in enumerate(scenarios, start=1):
        table = _table(item, where, f"scenario #{index}")  # e.g. scenario = [1, 2]
        scope = where.within(f"scenario #{index}")
        if "name" not in table:
            raise scope.error("name is missing")
        scenario_name = _name(table["name"], scope, "name")
        scope = where.within(f"scenario {scenario_name!r}")
        if scenario_name in seen:
            raise scope.error(f"name is a duplicate: scenario #{seen[scenario_name]} has the same name")
        seen[scenario_name] = index
        _check_keys(table, _SCENARIO_KEYS, scope)
        own = _parse_fields(table, scope)
        # n_seeds arrives as seeds: a scenario's seeds or n_seeds replaces the defaults' either
        entry, sub_suite = _scenario_entry(defaults, own, scope, declared)
        entries.append(entry)
        if sub_suite:
            members[sub_suite].append(scenario_name)
    return entries, members


# --------------------------------------------------------------------------------------------------
# built-in suites and loading: soarbench.suites, beside the TOML files; re-exported here


def __getattr__(name: str) -> Any:
    """``load_suite`` and ``list_suites`` from :mod:`soarbench.suites` (imported on first use: that
    package imports this module, so importing it here at the top would be circular)."""
    if name in _SUITE_FUNCTIONS:
        from soarbench import suites

        return getattr(suites, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


_SUITE_FUNCTIONS = ("list_suites", "load_suite")

if TYPE_CHECKING:
    from soarbench.suites import list_suites, load_suite  # noqa: F401

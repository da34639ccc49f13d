"""Checks of scenario descriptions in plain data, each problem a one-line :class:`SuiteError`.

A suite file's tables (:mod:`soarbench.suite_file`) and :meth:`Scenario.to_dict`'s dicts
(:func:`soarbench.scenarios.scenario_from_dict`) are read with the same checks: names, strings, tables,
keys (with a "did you mean" hint), numbers in their physical ranges (:mod:`soarbench.ranges`), seed
lists, air components and airframes. A :class:`SuiteError`'s line names the file (when there is one),
the scenario and the field, and says what is allowed.

Tags: [P] stated by the source paper, [I] inferred from it, [C] a choice of soarbench (``docs/spec.md``).
"""

from __future__ import annotations

import dataclasses
import difflib
import numbers
import re
from collections.abc import Mapping, Sequence
from typing import Any

from soarbench import ranges
from soarbench.atmosphere import ComponentLoadError, MeanWind, component_class, component_kinds, drifting
from soarbench.atmosphere.base import Air, AirComponent
from soarbench.model.airframe import DEFAULT_AIRFRAME, Airframe


class SuiteError(ValueError):
    """A suite file or scenario description is invalid; the message is one line.

    It names the file (when there is one), the scenario and the field, and says what is allowed.
    """

    def __init__(self, message: str) -> None:
        super().__init__(message.replace("\r", "\\r").replace("\n", "\\n"))


_NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,99}")
_NAME_RULE = "a name of 1-100 letters, digits and _ . + - (starting with a letter or digit)"
MAX_SEEDS = 10_000


def show_value(value: object) -> str:
    """``repr`` for messages: floats without numpy's wrapper, long values cut short."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool | numbers.Integral):
        text = repr(float(value))
    elif isinstance(value, bool):
        text = "true" if value else "false"
    else:
        text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


class Where:
    """Where a value was read, the prefix of its error messages: the source file (None: not read from a
    file) and the scope inside it (e.g. ``"scenario 'x'"``; "" for the top level). Every check of this
    module takes one and raises its :meth:`error`."""

    def __init__(self, source: str | None, scope: str) -> None:
        self.source = source
        self.scope = scope

    def error(self, what: str) -> SuiteError:
        """``what`` starts with the field path, e.g. ``"h must be > 0 m, got -1.0"``."""
        head = f"{self.source}: " if self.source else ""
        scope = f"{self.scope} " if self.scope else ""
        return SuiteError(f"{head}{scope}{what}")

    def within(self, scope: str) -> Where:
        """The same source, another scope."""
        return Where(self.source, scope)


def _is_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def checked_number(value: object, where: Where, name: str, unit: str, *, low: float | None = None,
                   high: float | None = None, low_open: bool = False, keep_int: bool = False) -> float:
    """A finite number within the bounds (as float unless ``keep_int``), or a SuiteError.

    The check is :func:`soarbench.ranges.check_number`, the one range check of soarbench.
    """
    try:
        ranges.check_number(name, value, unit, low=low, high=high, low_open=low_open, show=show_value)
    except ValueError as error:
        raise where.error(str(error)) from None
    return value if keep_int else float(value)  # type: ignore[arg-type,return-value]  # check_number: a real


def checked_physical(value: object, where: Where, name: str, bounds: ranges.Range, keep_int: bool = False) -> float:
    """A number within its physical range (:mod:`soarbench.ranges`), or a SuiteError."""
    return checked_number(value, where, name, bounds.unit, low=bounds.low, high=bounds.high,
                          low_open=bounds.low_open, keep_int=keep_int)


def checked_string(value: object, where: Where, name: str) -> str:
    """``value`` if it is a string, else a SuiteError for the field ``name``."""
    if not isinstance(value, str):
        raise where.error(f"{name} must be a string, got {show_value(value)}")
    return value


def checked_name(value: object, where: Where, name: str) -> str:
    """``value`` if it is a name (suite, sub-suite, scenario, tag): 1-100 letters, digits and _ . + -,
    starting with a letter or digit; else a SuiteError for the field ``name``."""
    if not (isinstance(value, str) and _NAME_PATTERN.fullmatch(value)):
        raise where.error(f"{name} must be {_NAME_RULE}, got {show_value(value)}")
    return value


def checked_table(value: object, where: Where, name: str) -> Mapping[str, Any]:
    """``value`` if it is a table (a mapping), else a SuiteError for the field ``name``."""
    if not isinstance(value, Mapping):
        raise where.error(f"{name} must be a table, got {show_value(value)}")
    return value


def check_keys(table: Mapping[str, Any], allowed: Sequence[str], where: Where, path: str = "") -> None:
    """Raise for the first key not in ``allowed``, with a "did you mean" hint and the allowed keys."""
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), list(allowed), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            owner = f"{path} has" if path else ("has" if where.scope else "top level has")
            raise where.error(f"{owner} unknown key {show_value(key)}{hint}; "
                              f"allowed: {', '.join(sorted(allowed))}")


def checked_seed_list(value: object, where: Where, name: str) -> tuple[int, ...]:
    """``value`` as a tuple of seeds: a non-empty list of at most :data:`MAX_SEEDS` distinct non-negative
    integers, each below 2**63; else a SuiteError for the field ``name``."""
    if not isinstance(value, list | tuple) or not value:
        raise where.error(f"{name} must be a non-empty list of non-negative integers, got {show_value(value)}")
    if len(value) > MAX_SEEDS:
        raise where.error(f"{name} must hold at most {MAX_SEEDS} seeds, got {len(value)}")
    seen: set[int] = set()
    for i, seed in enumerate(value):
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise where.error(f"{name}[{i}] must be a non-negative integer, got {show_value(seed)}")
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


def _component(data: object, where: Where, path: str, *, from_file: bool) -> tuple[AirComponent, bool]:
    """One air component from a table; returns it and whether it asked to drift with the wind.

    ``from_file``: suite-file rules (integers become floats for float fields, no ``seed`` key,
    ``drifting`` allowed); otherwise :meth:`Scenario.to_dict`'s (values as given, ``seed`` allowed).
    """
    table = checked_table(data, where, path)
    cls = _component_class(table, where, path)
    kind = table["kind"]
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    check_keys(table, _component_keys(table, fields, where, path, from_file=from_file), where, path)
    values, wants_drift = _component_values(table, fields, where, path, from_file=from_file)
    try:  # the component's own checks come first: their messages give the allowed range
        component = cls(**values)
    except (ValueError, TypeError) as exc:
        raise where.error(_rewrite_component_message(str(exc), kind, path)) from None
    for key, value in values.items():  # a net for float fields a component does not check itself
        optional = value is None and "None" in str(fields[key].type)
        if _field_kind(fields[key].type) == "float" and not optional and not _is_number(value):
            raise where.error(f"{path}.{key} must be a finite number, got {show_value(value)}")
        if from_file and _is_number(value) and _field_kind(fields[key].type) in ("float", "int", ""):
            checked_physical(value, where, f"{path}.{key}", ranges.air_range(key), keep_int=True)  # physical range
    return component, wants_drift


def _component_class(table: Mapping[str, Any], where: Where, path: str) -> type[AirComponent]:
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
        raise where.error(f"{path}.kind must be one of {', '.join(component_kinds())}, got {show_value(kind)}")
    return cls


def _component_keys(table: Mapping[str, Any], fields: dict[str, dataclasses.Field[Any]], where: Where, path: str,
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


def _component_values(table: Mapping[str, Any], fields: dict[str, dataclasses.Field[Any]], where: Where, path: str,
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
                raise where.error(f"{path}.drifting must be true or false, got {show_value(value)}")
            wants_drift = value
            continue
        field_kind = _field_kind(fields[key].type)
        if field_kind == "bool" and not isinstance(value, bool):
            raise where.error(f"{path}.{key} must be true or false, got {show_value(value)}")
        if field_kind == "int" and (not isinstance(value, int) or isinstance(value, bool)):
            raise where.error(f"{path}.{key} must be an integer, got {show_value(value)}")
        if field_kind == "float" and from_file and _is_number(value):
            value = float(value)
        values[key] = value
    if wants_drift and ({"drift_north", "drift_east"} & set(values)):
        raise where.error(f"{path}.drifting: give drifting = true or drift_north/drift_east, not both")
    return values, wants_drift


def air_from_data(data: object, where: Where, *, from_file: bool) -> Air:
    """The air of a list of component tables (each ``{"kind": ..., field: value}``), or a SuiteError.

    A component that asks for ``drifting`` drifts with the scenario's one ``mean_wind``. ``from_file``:
    suite-file rules (see the components' checks); otherwise :meth:`Scenario.to_dict`'s.
    """
    if not isinstance(data, list | tuple):
        raise where.error(f"air must be a list of component tables, got {show_value(data)}")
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


def airframe_from_data(data: object, where: Where, *, from_file: bool) -> Airframe:
    """An airframe: the default's fields, overridden by the table's."""
    table = checked_table(data, where, "airframe")
    check_keys(table, list(_AIRFRAME_FIELDS), where, "airframe")
    values: dict[str, Any] = {}
    for key, value in table.items():
        if key in ("name", "source"):
            values[key] = checked_string(value, where, f"airframe.{key}")
        else:
            value = checked_number(value, where, f"airframe.{key}", "", keep_int=not from_file)
            if from_file:
                checked_physical(value, where, f"airframe.{key}", ranges.airframe_range(key))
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


def construct_checked(cls: type, kwargs: dict[str, Any], where: Where) -> Any:
    """``cls(**kwargs)``, its ValueError ("start.h must ...", "scenario.horizon must ...") as a SuiteError."""
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as exc:
        message = str(exc)
        if message.startswith("scenario."):
            message = message[len("scenario."):]
        raise where.error(message) from None

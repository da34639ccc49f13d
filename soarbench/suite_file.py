"""The TOML suite file: its format, and :func:`parse_suite`, which checks one and gives its :class:`Suite`.

The built-in suites ship in the package :mod:`soarbench.suites` (``paper``, the source paper's
Tables 2-6, and ``general``, soarbench's own benchmark), whose :func:`~soarbench.suites.load_suite`
takes either a built-in name or the path of a user's file.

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

Every problem raises :class:`~soarbench.scenario_checks.SuiteError` (a ``ValueError``) with one line
naming the file, the scenario and the field, and what is allowed, e.g.
``general.toml: scenario 'wide-weak' air[0].radius must be a finite number > 0 m, got -5.0``.

Names: :func:`~soarbench.suites.load_suite` reads a string that is a built-in name (``paper``,
``paper-t3``, ...) as the built-in suite, anything else as a file path; ``load_suite(path,
sub_suite=...)`` selects a sub-suite of a user's file, :meth:`Suite.with_tag` the scenarios with a
tag. Scenarios of identical physics (e.g. ``t2-start-sw``, ``t3-x0-m50`` and ``t4-wmax-8`` of the
paper suite) share one digest.

Tags: [P] stated by the source paper, [I] inferred from it, [C] a choice of soarbench (``docs/spec.md``).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Callable, Mapping
from typing import Any

from soarbench import ranges
from soarbench.atmosphere.base import Air
from soarbench.model.airframe import Airframe
from soarbench.scenario_checks import (
    MAX_SEEDS,
    Where,
    air_from_data,
    airframe_from_data,
    check_keys,
    checked_name,
    checked_number,
    checked_physical,
    checked_seed_list,
    checked_string,
    checked_table,
    construct_checked,
    show_value,
)
from soarbench.scenarios import Scenario, StartState
from soarbench.suite import SubSuite, Suite, SuiteEntry

_TOP_KEYS = ("suite", "scenario")
_SUITE_KEYS = ("name", "description", "defaults", "sub_suites")
_SCENARIO_KEYS = ("name", "description", "tags", "sub_suite", "x", "y", "h", "airspeed", "heading_deg",
                  "roll_deg", "pitch_deg", "horizon", "min_altitude", "min_airspeed", "max_airspeed",
                  "seeds", "n_seeds", "air", "airframe")
_DEFAULT_KEYS = tuple(k for k in _SCENARIO_KEYS if k != "name")
_START_KEYS = {"x": "x", "y": "y", "h": "h", "airspeed": "airspeed", "heading_deg": "heading",
               "roll_deg": "roll", "pitch_deg": "pitch"}

MAX_HORIZON = 86_400.0  # s: one day


def _parse_fields(table: Mapping[str, Any], where: Where) -> dict[str, Any]:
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


def _tags(value: object, where: Where, key: str) -> tuple[str, ...]:
    if not isinstance(value, list):
        raise where.error(f"tags must be a list of names, got {show_value(value)}")
    for i, tag in enumerate(value):
        checked_name(tag, where, f"tags[{i}]")
    return tuple(dict.fromkeys(value))


def _horizon(value: object, where: Where, key: str) -> float:
    seconds = checked_number(value, where, key, "s", low=1.0, high=MAX_HORIZON)
    if seconds != int(seconds):
        raise where.error(f"horizon must be a whole number of seconds, got {show_value(value)}")
    return seconds


def _n_seeds(value: object, where: Where, key: str) -> tuple[int, ...]:
    if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= MAX_SEEDS:
        raise where.error(f"n_seeds must be an integer in [1, {MAX_SEEDS}], got {show_value(value)}")
    return tuple(range(value))


def _in_physical_range(value: object, where: Where, key: str) -> float:
    return checked_physical(value, where, key, ranges.SCENARIO[key])


def _heading(value: object, where: Where, key: str) -> float:
    return checked_number(value, where, key, "deg", low=-360.0, high=360.0)


def _attitude(value: object, where: Where, key: str) -> float:
    return checked_number(value, where, key, "deg", low=-89.0, high=89.0)


def _file_air(value: object, where: Where, key: str) -> Air:
    return air_from_data(value, where, from_file=True)


def _file_airframe(value: object, where: Where, key: str) -> Airframe:
    return airframe_from_data(value, where, from_file=True)


# how each key of a scenario table (or the defaults) is checked and converted
_FIELD_PARSERS: dict[str, Callable[[Any, Where, str], Any]] = {
    "name": checked_name, "description": checked_string, "sub_suite": checked_name, "tags": _tags,
    **dict.fromkeys(("x", "y", "h", "airspeed", "min_altitude", "min_airspeed", "max_airspeed"), _in_physical_range),
    "heading_deg": _heading, "roll_deg": _attitude, "pitch_deg": _attitude, "horizon": _horizon,
    "seeds": checked_seed_list, "n_seeds": _n_seeds, "air": _file_air, "airframe": _file_airframe,
}


def _scenario_entry(defaults: Mapping[str, Any], own: dict[str, Any], where: Where,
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
    scenario = construct_checked(Scenario, kwargs, where)
    return SuiteEntry(scenario, merged.get("seeds", (0,))), sub_suite  # Suite sets seed = seeds[0]


_DEFAULT_SCENARIO = Scenario("default")


MAX_SUITE_BYTES = 1_000_000  # a suite file is at most 1 MB (the paper suite is 10 KB)
MAX_TOML_DEPTH = 16  # parts of one dotted key / [table.header], and nesting of arrays and inline tables


def _check_toml_depth(text: str, where: Where) -> None:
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
    where = Where(source, "")
    document = _toml_document(text, where)
    check_keys(document, _TOP_KEYS, where)
    if "suite" not in document:
        raise where.error('[suite] table is missing (it needs at least name = "...")')
    suite_table = checked_table(document["suite"], where, "suite")
    check_keys(suite_table, _SUITE_KEYS, where, "suite")
    if "name" not in suite_table:
        raise where.error("suite.name is missing")
    name = checked_name(suite_table["name"], where, "suite.name")
    description = checked_string(suite_table.get("description", ""), where, "suite.description")

    declared: dict[str, str] = {}
    if "sub_suites" in suite_table:
        for key, value in checked_table(suite_table["sub_suites"], where, "suite.sub_suites").items():
            checked_name(key, where, "suite.sub_suites key")
            if key == name:
                raise where.error(f"suite.sub_suites.{key} must differ from the suite's own name")
            declared[key] = checked_string(value, where, f"suite.sub_suites.{key}")

    defaults: dict[str, Any] = {}
    if "defaults" in suite_table:
        table = checked_table(suite_table["defaults"], where, "suite.defaults")
        defaults_where = where.within("suite.defaults")
        check_keys(table, _DEFAULT_KEYS, defaults_where)
        defaults = _parse_fields(table, defaults_where)

    entries, members = _scenario_entries(document.get("scenario"), defaults, declared, where)
    for sub, names in members.items():
        if not names:
            raise where.error(f"suite.sub_suites.{sub} has no scenario (set sub_suite = {sub!r} on some)")
    sub_suites = tuple(SubSuite(sub, declared[sub], tuple(names)) for sub, names in members.items())
    return Suite(name=name, description=description, entries=tuple(entries), sub_suites=sub_suites,
                 source=source)


def _toml_document(text: str | bytes, where: Where) -> dict[str, Any]:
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
                      where: Where) -> tuple[list[SuiteEntry], dict[str, list[str]]]:
    """(the entries of the ``[[scenario]]`` tables, in file order; each declared sub-suite's scenario names)."""
    if scenarios is None or scenarios == []:
        raise where.error("needs at least one [[scenario]] table")
    if not isinstance(scenarios, list):
        raise where.error(f"scenario must be an array of tables ([[scenario]]), got {show_value(scenarios)}")
    entries: list[SuiteEntry] = []
    members: dict[str, list[str]] = {sub: [] for sub in declared}
    seen: dict[str, int] = {}
    for index, item in enumerate(scenarios, start=1):
        table = checked_table(item, where, f"scenario #{index}")  # e.g. scenario = [1, 2]
        scope = where.within(f"scenario #{index}")
        if "name" not in table:
            raise scope.error("name is missing")
        scenario_name = checked_name(table["name"], scope, "name")
        scope = where.within(f"scenario {scenario_name!r}")
        if scenario_name in seen:
            raise scope.error(f"name is a duplicate: scenario #{seen[scenario_name]} has the same name")
        seen[scenario_name] = index
        check_keys(table, _SCENARIO_KEYS, scope)
        own = _parse_fields(table, scope)
        # n_seeds arrives as seeds: a scenario's seeds or n_seeds replaces the defaults' either
        entry, sub_suite = _scenario_entry(defaults, own, scope, declared)
        entries.append(entry)
        if sub_suite:
            members[sub_suite].append(scenario_name)
    return entries, members

"""Scenario suites: the built-in files, loading and validation, round trips, digests, fuzzing."""

from __future__ import annotations

import dataclasses
import datetime
import json
import math
import re
import textwrap
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from soarbench.atmosphere import (
    COMPONENT_TYPES,
    Air,
    AllenThermal,
    BellThermal,
    DrydenTurbulence,
    GedeonThermal,
    MeanWind,
)
from soarbench.model.airframe import DEFAULT_AIRFRAME
from soarbench.scenarios import Scenario, StartState, scenario_from_dict
from soarbench.suites import Suite, SuiteEntry, SuiteError, list_suites, load_suite, parse_suite

DOC = Path(__file__).resolve().parents[1] / "README.md"  # its first TOML block: the example suite of "Write a suite"

# docs/spec.md section 1: what the paper found, per table
FINDINGS = {
    "paper-t2": "TD3 locates and circles the centre from all four; prefers clockwise",
    "paper-t3": "TD3 succeeds to -90, fails at -100 (flies away); gain at -40 lower than at -50/-70; "
                "optimised TD3 succeeds at -100, -500, -780",
    "paper-t4": "TD3 succeeds for w_max >= 4, fails at <= 2; optimised TD3 succeeds at 2",
    "paper-t5": "at (-50, -50) TD3 fails, optimised TD3 climbs; at (-60, -50) both fail",
    "paper-t6": "only optimised TD3 gains energy; TD3 dives (peak 19.2, final 15.4 m/s); optimised TD3 "
                "peak 14.5, final 7.8 m/s; fixed attitude in between",
}


def _starts(suite: Suite) -> list[tuple[float, float]]:
    return [(e.scenario.start.x, e.scenario.start.y) for e in suite.entries]


def _only(scenario: Scenario, cls: type):
    (component,) = scenario.air.components
    assert isinstance(component, cls), scenario.name
    return component


# ------------------------------------------------------------------------------------------ paper


def test_list_suites_names_builtins_and_sub_suites():
    assert list_suites() == ["general", "paper", "paper-t2", "paper-t3", "paper-t4", "paper-t5", "paper-t6"]


def test_paper_suite_is_the_union_of_its_sub_suites_and_every_scenario_is_the_papers_start():
    paper = load_suite("paper")
    parts = [load_suite(f"paper-t{i}") for i in range(2, 7)]
    assert [len(p) for p in parts] == [4, 7, 7, 2, 1]
    assert paper.entries == tuple(e for p in parts for e in p.entries)
    for sub in parts:
        (declared,) = sub.sub_suites
        assert declared.name == sub.name and declared.scenario_names == sub.names
        for entry in sub.entries:
            s = entry.scenario
            assert (s.start.h, s.start.airspeed, s.start.heading, s.start.roll, s.start.pitch) == (
                100.0, 8.0, 0.0, 0.0, 0.0)
            assert (s.horizon, s.min_altitude, s.min_airspeed, s.max_airspeed) == (100.0, 20.0, 5.0, 30.0)
            assert s.airframe == DEFAULT_AIRFRAME
            assert FINDINGS[sub.name] in s.description, s.name
            assert "paper" in s.tags and sub.name in s.tags


def test_paper_t2_four_starts_round_thermal():
    suite = load_suite("paper-t2")
    assert sorted(_starts(suite)) == [(-50.0, -50.0), (-50.0, 50.0), (50.0, -50.0), (50.0, 50.0)]
    for s in suite.scenarios:
        assert _only(s, BellThermal) == BellThermal(w_max=8.0, radius=50.0)


def test_paper_t3_start_sweep_including_fig_11():
    suite = load_suite("paper-t3")
    assert _starts(suite) == [(x0, -50.0) for x0 in (-40.0, -50.0, -70.0, -90.0, -100.0, -500.0, -780.0)]
    for s in suite.scenarios:
        assert _only(s, BellThermal) == BellThermal(w_max=8.0, radius=50.0)
    assert [s.start.x for s in suite.scenarios if "fig-11" in s.tags] == [-500.0, -780.0]


def test_paper_t4_w_max_sweep():
    suite = load_suite("paper-t4")
    assert set(_starts(suite)) == {(-50.0, -50.0)}
    thermals = [_only(s, BellThermal) for s in suite.scenarios]
    assert [t.w_max for t in thermals] == [2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
    assert {(t.radius, t.x, t.y) for t in thermals} == {(50.0, 0.0, 0.0)}


def test_paper_t5_gedeon_two_starts():
    suite = load_suite("paper-t5")
    assert _starts(suite) == [(-50.0, -50.0), (-60.0, -50.0)]
    for s in suite.scenarios:
        assert _only(s, GedeonThermal) == GedeonThermal(w_max=8.0, radius=50.0)


def test_paper_t6_dryden_only_twenty_seeds():
    (entry,) = load_suite("paper-t6").entries
    dryden = _only(entry.scenario, DrydenTurbulence)
    assert dryden.wind_speed_20ft == 15.0 and dryden.w20 is None
    assert (entry.scenario.start.x, entry.scenario.start.y) == (0.0, 0.0)
    assert "lost" in entry.scenario.description and "[C]" in entry.scenario.description
    assert len(entry.seeds) >= 20 and entry.seeds == tuple(range(20))
    flights = entry.flights()
    assert [f.seed for f in flights] == list(range(20))
    assert [f.air.components[0].seed for f in flights] == list(range(20))
    assert len({f.digest() for f in flights}) == 20


# ---------------------------------------------------------------------------------------- general


def test_general_suite_tags_and_coverage():
    suite = load_suite("general")
    assert 20 <= len(suite) <= 30
    for s in suite.scenarios:
        assert ("easy" in s.tags) != ("hard" in s.tags), s.name
        assert s.description
    assert 8 <= len(suite.with_tag("benchmarking")) <= 12
    assert suite.with_tag("benchmarking").name == "general[benchmarking]"
    components = [c for s in suite.scenarios for c in s.air.components]
    radial = [c for c in components if isinstance(c, BellThermal | GedeonThermal)]
    assert min(c.radius for c in radial) == 30.0 and max(c.radius for c in radial) == 120.0
    assert min(c.w_max for c in radial) == 1.0 and max(c.w_max for c in radial) == 6.0
    assert any(isinstance(c, AllenThermal) for c in components)
    kinds = [{type(c) for c in s.air.components} for s in suite.scenarios]
    assert any(DrydenTurbulence in k and (BellThermal in k or GedeonThermal in k) for k in kinds)
    thermal_types = (BellThermal, GedeonThermal, AllenThermal)
    assert any(sum(isinstance(c, thermal_types) for c in s.air.components) >= 2 for s in suite.scenarios)
    drifting = 0
    for s in suite.scenarios:
        winds = [c for c in s.air.components if isinstance(c, MeanWind)]
        for c in s.air.components:
            if winds and isinstance(c, thermal_types) and (c.drift_north, c.drift_east) == (
                    winds[0].north, winds[0].east):
                drifting += 1
    assert drifting >= 2
    # where turbulence blows in a mean wind with a drifting thermal, the frozen field moves with the air too
    for s in suite.scenarios:
        winds = [c for c in s.air.components if isinstance(c, MeanWind)]
        for c in s.air.components:
            if winds and isinstance(c, DrydenTurbulence):
                assert (c.drift_north, c.drift_east) == (winds[0].north, winds[0].east), s.name
    assert len({(s.start.x, s.start.y) for s in suite.scenarios}) >= 10
    assert len({s.start.heading for s in suite.scenarios}) >= 3
    # deterministic: a second load gives equal scenarios
    assert load_suite("general").scenarios == suite.scenarios


def test_every_builtin_flight_builds_and_keeps_the_seed():
    for name in ("paper", "general"):
        for entry in load_suite(name).entries:
            assert entry.scenario.seed == entry.seeds[0]
            for flight, seed in zip(entry.flights(), entry.seeds, strict=True):
                assert flight.seed == seed
                flight.air.parameter_vector()


# ---------------------------------------------------------------------------- round trip, digest


def _all_builtin_scenarios() -> list[Scenario]:
    scenarios = [s for name in ("paper", "general") for s in load_suite(name).scenarios]
    return scenarios + [s.mirrored() for s in scenarios] + [scenarios[-1].with_seed(7)]


def test_from_dict_inverts_to_dict_through_json():
    custom = Scenario("custom", air=Air((BellThermal(w_max=3, radius=40), DrydenTurbulence(w20=9.0, seed=3))),
                      start=StartState(x=1.0, y=2.0, heading=0.5), horizon=60.0,
                      airframe=dataclasses.replace(DEFAULT_AIRFRAME, name="heavy", mass=1.4),
                      seed=3, tags=("a", "b"), description="free text")
    for s in [*_all_builtin_scenarios(), custom, Scenario("bare")]:
        back = scenario_from_dict(s.to_dict())
        assert back == s and back.digest() == s.digest() and back.to_dict() == s.to_dict()
        via_json = Scenario.from_dict(json.loads(json.dumps(s.to_dict())))
        assert via_json == s and via_json.digest() == s.digest()
    assert scenario_from_dict(Scenario("bare").to_dict()).airframe is DEFAULT_AIRFRAME


def test_from_dict_rejects_unknown_keys_and_bad_values():
    data = Scenario("x", air=Air((BellThermal(),))).to_dict()
    hint = r"scenario 'x' has unknown key 'horizn' \(did you mean 'horizon'\?\)"
    with pytest.raises(SuiteError, match=hint):
        scenario_from_dict({**data, "horizn": 5})
    bad = json.loads(json.dumps(data))
    bad["air"][0]["radius"] = -1.0
    with pytest.raises(SuiteError, match=r"^scenario 'x' air\[0\]\.radius must be a finite number > 0 m"):
        scenario_from_dict(bad)
    bad = json.loads(json.dumps(data))
    bad["start"]["h"] = -3.0
    with pytest.raises(SuiteError, match=r"^scenario 'x' start\.h must be > 0 m"):
        scenario_from_dict(bad)


def test_digest_follows_physics_not_labels():
    base = load_suite("paper-t2").scenarios[0]
    same = [dataclasses.replace(base, name="other"), dataclasses.replace(base, tags=("x",)),
            dataclasses.replace(base, description="changed")]
    assert {s.digest() for s in same} == {base.digest()}
    changed = [
        dataclasses.replace(base, start=dataclasses.replace(base.start, x=base.start.x + 1.0)),
        dataclasses.replace(base, start=dataclasses.replace(base.start, heading=0.1)),
        dataclasses.replace(base, air=Air((BellThermal(w_max=8.0, radius=51.0),))),
        dataclasses.replace(base, air=Air((BellThermal(w_max=8.0, radius=50.0), MeanWind(north=1.0)))),
        dataclasses.replace(base, horizon=101.0),
        dataclasses.replace(base, min_altitude=10.0),
        dataclasses.replace(base, airframe=dataclasses.replace(DEFAULT_AIRFRAME, mass=1.1)),
        base.with_seed(1),
    ]
    digests = [s.digest() for s in changed]
    assert base.digest() not in digests and len(set(digests)) == len(digests)
    assert base.digest() == load_suite("paper-t2").scenarios[0].digest()  # stable across loads


def test_integer_and_float_values_give_the_same_scenario(tmp_path):
    text = _doc_example()
    as_ints = text.replace("radius = 120.0", "radius = 120").replace("h = 100.0", "h = 100")
    assert as_ints != text
    a, b = parse_suite(text, "a.toml"), parse_suite(as_ints, "b.toml")
    assert [s.digest() for s in a.scenarios] == [s.digest() for s in b.scenarios]


# ---------------------------------------------------------------------------------- user files


def _doc_example() -> str:
    blocks = re.findall(r"```toml\n(.*?)```", DOC.read_text(), flags=re.S)
    assert blocks, "README.md has no ```toml example"
    return blocks[0]


def test_documented_example_loads_by_path(tmp_path):
    path = tmp_path / "my-suite.toml"
    path.write_text(_doc_example())
    suite = load_suite(str(path))
    assert load_suite(path) == suite  # a Path works too
    assert suite.name == "my-suite" and suite.source == str(path)
    assert suite.names == ("wide-weak", "turbulent-drift")
    weak = suite["wide-weak"]
    assert weak.seeds == (0,)
    assert [tuple(sub) for sub in suite.sub_suites] == [
        ("my-suite-calm", "still air around the thermal", ("wide-weak",))]
    assert weak.scenario.start == StartState(x=-80.0, y=0.0, h=100.0, airspeed=8.0)
    assert weak.scenario.air == Air((BellThermal(w_max=2.0, radius=120.0),))
    drift = suite["turbulent-drift"]
    assert drift.seeds == (0, 1, 2, 3, 4)
    wind, thermal, turbulence = drift.scenario.air.components
    assert wind == MeanWind(east=3.0)
    assert (thermal.drift_north, thermal.drift_east) == (0.0, 3.0)
    assert turbulence.intensity == "light"
    calm = load_suite(path, sub_suite="my-suite-calm")
    assert calm.name == "my-suite-calm" and calm.names == ("wide-weak",)
    assert calm.description == "still air around the thermal"


def test_module_docstring_example_is_a_valid_suite():
    import textwrap

    import soarbench.suite_file as module

    example = module.__doc__.split("cannot pass silently::\n", 1)[1].split("\nNumbers:", 1)[0]
    suite = parse_suite(textwrap.dedent(example), "docstring.toml")
    (entry,) = suite.entries
    assert entry.seeds == (0, 1, 2) and entry.scenario.airframe.mass == 1.2
    assert entry.scenario.air.components[2].drift_north == 3.0


def test_heading_in_degrees_becomes_radians():
    text = _doc_example().replace("heading_deg = 0.0", "heading_deg = 90.0")
    assert parse_suite(text)["wide-weak"].scenario.start.heading == pytest.approx(math.pi / 2)


def _error(text: str, name: str = "bad.toml") -> str:
    with pytest.raises(SuiteError) as info:
        parse_suite(text, name)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{name}: "), message
    return message


def test_negative_radius_message_names_file_scenario_and_field():
    text = _doc_example().replace("radius = 120.0", "radius = -5.0")
    assert _error(text, "general.toml") == (
        "general.toml: scenario 'wide-weak' air[0].radius must be a finite number > 0 m, got -5.0")


@pytest.mark.parametrize(("old", "new", "expected"), [
    ("heading_deg = 0.0", "heading = 0.0", "scenario 'wide-weak' has unknown key 'heading' (did you mean "
                                           "'heading_deg'?)"),
    ("radius = 120.0", "radious = 120.0", "air[0] has unknown key 'radious' (did you mean 'radius'?)"),
    ('kind = "bell_thermal"\nw_max = 2.0', 'kind = "bell"\nw_max = 2.0',
     "air[0].kind must be one of " + ", ".join(sorted(COMPONENT_TYPES)) + ", got 'bell'"),
    ("n_seeds = 5", "seeds = [1, -2]",
     "scenario 'turbulent-drift' seeds[1] must be a non-negative integer, got -2"),
    ("n_seeds = 5", "seeds = [1, 1]", "seeds[1] repeats seed 1"),
    ("n_seeds = 5", "seeds = [1.5]", "seeds[0] must be a non-negative integer, got 1.5"),
    ("n_seeds = 5", "seeds = []", "seeds must be a non-empty list"),
    ("n_seeds = 5", "n_seeds = 0", "n_seeds must be an integer in [1, 10000], got 0"),
    ("n_seeds = 5", "n_seeds = 5\nseeds = [0]", "give seeds or n_seeds, not both"),
    ('name = "turbulent-drift"', 'name = "wide-weak"',
     "scenario 'wide-weak' name is a duplicate: scenario #1"),
    ("x = -80.0", "x = nan", "scenario 'wide-weak' x must be a finite number in [-100000, 100000] m, got nan"),
    ("w_max = 2.0", "w_max = inf", "air[0].w_max must be a finite number >= 0 m/s, got inf"),
    ("w_max = 2.0", "w_max = true", "air[0].w_max must be a finite number >= 0 m/s, got True"),
    ("y = 0.0", 'y = "east"', "scenario 'wide-weak' y must be a finite number in [-100000, 100000] m, got 'east'"),
    ("h = 100.0", "h = -1.0", "suite.defaults h must be a finite number in (0, 10000] m, got -1.0"),
    ("h = 100.0", "h = 10.0", "scenario 'wide-weak' h must be >= min_altitude = 20 m"),
    ("airspeed = 8.0", "airspeed = 4.0", "airspeed must be in [min_airspeed, max_airspeed] = [5, 30] m/s"),
    ("horizon = 100", "horizon = 10.5", "horizon must be a whole number of seconds, got 10.5"),
    ('tags = ["easy"]', 'tags = "easy"', "tags must be a list of names, got 'easy'"),
    ('tags = ["easy"]', 'tags = ["has space"]', "tags[0] must be a name"),
    ('sub_suite = "my-suite-calm"', 'sub_suite = "my-suite-clam"', "sub_suite must be one of the sub-suites"),
    ('intensity = "light"', 'intensity = "light"\nseed = 3', "air[2].seed is not allowed in a suite file"),
    ('intensity = "light"', 'intensity = "gusty"', "air[2].intensity must be one of 'light', 'moderate'"),
    ('east = 3.0', 'east = 3.0\n[[scenario.air]]\nkind = "mean_wind"',
     "air[2].drifting needs exactly one mean_wind component"),
    ("drifting = true", "drifting = true\ndrift_east = 1.0",
     "give drifting = true or drift_north/drift_east"),
    ("drifting = true", "drifting = 1", "air[1].drifting must be true or false, got 1"),
    ("[suite.defaults]", "[suite.default]", "suite has unknown key 'default' (did you mean 'defaults'?)"),
    ("[[scenario.air]]\nkind = \"bell_thermal\"\nw_max = 2.0",
     "[scenario.airframe]\nmass = 2.0\n[[scenario.air]]\nkind = \"bell_thermal\"\nw_max = 2.0",
     "airframe.name must be given"),
    ("[[scenario.air]]\nkind = \"bell_thermal\"\nw_max = 2.0",
     "[scenario.airframe]\nname = \"x\"\nmass = -2.0\n[[scenario.air]]\nkind = \"bell_thermal\"\nw_max = 2.0",
     "scenario 'wide-weak' airframe.mass must be a finite number in [0.05, 1000] kg, got -2.0"),
    ("w_max = 2.0", "w_max = 2.0\nw_max = 3.0", "TOML syntax error"),
    ('"my-suite-calm" = "still air around the thermal"',
     '"my-suite-calm" = "still air around the thermal"\n"unused" = ""',
     "suite.sub_suites.unused has no scenario"),
])
def test_bad_file_raises_one_line(old, new, expected):
    text = _doc_example()
    assert old in text, old
    message = _error(text.replace(old, new, 1))
    assert expected in message, message


def test_syntax_error_reports_the_line():
    message = _error('[suite]\nname = "x"\n\n[[scenario]]\nname = \n')
    assert re.search(r"TOML syntax error: .*line 5", message), message


@pytest.mark.parametrize(("text", "expected"), [
    ("", "[suite] table is missing"),
    ('[suite]\nname = "x"\n', "needs at least one [[scenario]] table"),
    ('[suite]\nname = "x"\n[scenario]\nname = "a"\n', "scenario must be an array of tables"),
    ('scenario = [1]\n[suite]\nname = "x"\n', "scenario #1 must be a table, got 1"),
    ('[suite]\nname = "x"\n[[scenario]]\nx = 1.0\n', "scenario #1 name is missing"),
    ('[suite]\nname = "x"\n[[scenario]]\nname = "a"\n[[scenario.air]]\nw_max = 1.0\n',
     "air[0].kind is missing"),
    ('[suite]\nname = "has space"\n[[scenario]]\nname = "a"\n', "suite.name must be a name"),
    ('foo = 1\n[suite]\nname = "x"\n[[scenario]]\nname = "a"\n', "top level has unknown key 'foo'"),
])
def test_structural_errors(text, expected):
    message = _error(text)
    assert expected in message, message


def test_missing_file_and_unknown_sub_suite(tmp_path):
    with pytest.raises(SuiteError, match="no such suite file, and not a built-in suite .*paper-t2"):
        load_suite(str(tmp_path / "nope.toml"))
    with pytest.raises(SuiteError, match="no sub-suite 'paper-t9'; declared: paper-t2"):
        load_suite("paper", sub_suite="paper-t9")
    with pytest.raises(SuiteError, match="not UTF-8"):
        parse_suite(b"\xff\xfe[suite]", "x.toml")


def test_suite_built_in_code_checks_its_entries():
    s = Scenario("a", air=Air((DrydenTurbulence(),)))
    suite = Suite("x", entries=[(s, [4, 2]), SuiteEntry(Scenario("b"))])
    assert suite.entries[0] == SuiteEntry(s.with_seed(4), (4, 2)) and suite.entries[0].scenario.seed == 4
    assert [f.air.components[0].seed for f in suite.entries[0].flights()] == [4, 2]
    assert [(scenario.name, seeds) for scenario, seeds in suite.entries] == [("a", (4, 2)), ("b", (0,))]
    with pytest.raises(SuiteError, match="seeds\\[0\\] must be a non-negative integer"):
        Suite("x", entries=[(s, (-1,))])
    with pytest.raises(SuiteError, match="duplicate scenario name 'a'"):
        Suite("x", entries=(SuiteEntry(s), SuiteEntry(s)))
    with pytest.raises(SuiteError, match="sub-suite 'p' names unknown scenario 'zz'"):
        Suite("x", entries=[(s, [0])], sub_suites=[("p", "", ("zz",))])
    with pytest.raises(KeyError):
        load_suite("paper")["missing"]


# ------------------------------------------------------------------------------------- fuzzing


def _toml_string(text: str) -> str:
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, datetime.date):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_string(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


def _toml_document(document: dict) -> str:
    return "\n".join(f"{_toml_string(k)} = {_toml_value(v)}" for k, v in document.items()) + "\n"


KNOWN_KEYS = sorted({"suite", "scenario", "name", "description", "defaults", "sub_suites", "tags",
                     "sub_suite", "x", "y", "h", "airspeed", "heading_deg", "roll_deg", "pitch_deg",
                     "horizon", "min_altitude", "min_airspeed", "max_airspeed", "seeds", "n_seeds", "air",
                     "airframe", "kind", "drifting", "mass", "seed", "intensity", "w20", "mirror_east"}
                    | {f.name for cls in COMPONENT_TYPES.values() for f in dataclasses.fields(cls)})
INTERESTING = [-5.0, 0.0, -1, 0, 1, 20, 1e308, -1e-300, 2**63 - 1, "bell_thermal", "gedeon_thermal",
               "allen_thermal", "mean_wind", "dryden", "moderate", "light", "my-suite-calm", "x", "", True,
               # extreme magnitudes and values at or just past a range's bound (each must be kept or refused)
               1e6, -1e6, 1e12, 1e300, -1e300, 5e-324, -5e-324, 2**63, 2**64, 100_001, 10_001.0, 20.5, 2001.0,
               4.9, 0.09]

scalars = st.one_of(
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=8),
    st.dates(),
    st.sampled_from(INTERESTING),
)
keys = st.one_of(st.sampled_from(KNOWN_KEYS), st.text(min_size=1, max_size=6))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.dictionaries(keys, inner, max_size=3)), max_leaves=8)


def _assert_suite_or_one_line_error(path: Path, content: str | bytes) -> None:
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_bytes(content.encode("utf-8", errors="surrogatepass"))
    try:
        suite = load_suite(path)
    except SuiteError as exc:
        message = str(exc)
        assert "\n" not in message and "\r" not in message, message
        assert message.startswith(f"{path}: "), message
        return
    assert isinstance(suite, Suite) and len(suite) >= 1
    for entry in suite.entries:
        assert isinstance(entry.scenario, Scenario) and entry.seeds
        assert scenario_from_dict(entry.scenario.to_dict()) == entry.scenario
        entry.scenario.digest()
        _assert_physical(entry)


def _assert_physical(entry) -> None:
    """A loaded scenario lies within the physical ranges a suite file is checked against (soarbench.ranges)."""
    scenario = entry.scenario
    start = scenario.start
    assert abs(start.x) <= 1e5 and abs(start.y) <= 1e5 and 0 < start.h <= 1e4 and 0 < start.airspeed <= 100
    assert -1000 <= scenario.min_altitude <= 1e4 and 0 < scenario.min_airspeed < scenario.max_airspeed <= 100
    assert all(0 <= seed < 2**63 for seed in entry.seeds)
    for component in scenario.air.components:
        fields = {f.name: getattr(component, f.name) for f in dataclasses.fields(component)}
        if "w_max" in fields:
            assert abs(fields["w_max"]) <= 20
        if "radius" in fields:
            assert 5 <= fields["radius"] <= 2000
        for name in ("x", "y"):
            if name in fields:
                assert abs(fields[name]) <= 1e5
        for name, value in fields.items():
            if isinstance(value, float):
                assert math.isfinite(value) and abs(value) <= 1e10, (name, value)
    airframe = scenario.airframe
    assert 0.1 <= airframe.span <= 50 and 0.05 <= airframe.mass <= 1000 and 0.005 <= airframe.wing_area <= 50


def _mutate(document, data) -> None:
    """One random edit somewhere in the parsed document: replace, delete or add a key/element."""
    node = document
    for _ in range(data.draw(st.integers(0, 4), label="depth")):
        children = list(node.items()) if isinstance(node, dict) else list(enumerate(node))
        children = [(k, v) for k, v in children if isinstance(v, dict | list) and v != []]
        if not children:
            break
        _, node = data.draw(st.sampled_from(children), label="into")
    op = data.draw(st.sampled_from(["replace", "delete", "add"]), label="op")
    if isinstance(node, dict):
        if op == "add" or not node:
            node[data.draw(keys, label="key")] = data.draw(values, label="value")
            return
        key = data.draw(st.sampled_from(sorted(node)), label="key")
        if op == "delete":
            del node[key]
        else:
            node[key] = data.draw(values, label="value")
    elif isinstance(node, list):
        if op == "add" or not node:
            node.append(data.draw(values, label="value"))
            return
        index = data.draw(st.integers(0, len(node) - 1), label="index")
        if op == "delete":
            del node[index]
        else:
            node[index] = data.draw(values, label="value")


FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.mark.slow
@FUZZ
@given(data=st.data())
def test_fuzz_mutated_example(tmp_path_factory, data):
    document = tomllib.loads(_doc_example())
    for _ in range(data.draw(st.integers(1, 3), label="edits")):
        _mutate(document, data)
    path = tmp_path_factory.getbasetemp() / "mutated.toml"
    _assert_suite_or_one_line_error(path, _toml_document(document))


HEADERS = ["[suite]", "[suite.defaults]", "[suite.sub_suites]", "[[scenario]]", "[[scenario.air]]",
           "[scenario.airframe]", "[[scenario.airframe]]", "[[suite.defaults.air]]",
           "[suite.defaults.airframe]", "[scenario]", "[[suite]]"]
LITERALS = ["1", "-5.0", "0", "nan", "-inf", "inf", "1e400", "true", '"bell_thermal"', '"dryden"',
            '"mean_wind"', '"allen_thermal"', '"gedeon_thermal"', '"moderate"', '"a"', '""', "[0, 1]", "[-1]",
            "[]", "[1, 1]", "{a = 1}", "1979-05-27", "07:32:00", '"x\\ny"', "[[1]]", "'lit'", '"""multi"""',
            "0x10", "1_000"]
lines = st.one_of(
    st.sampled_from(HEADERS),
    st.builds(lambda k, v: f"{k} = {v}", st.sampled_from(KNOWN_KEYS),
              st.one_of(st.sampled_from(LITERALS), scalars.map(_toml_value))),
    st.text(max_size=20),
)


@FUZZ
@given(head=st.booleans(), body=st.lists(lines, max_size=25))
def test_fuzz_toml_ish_text(tmp_path_factory, head, body):
    prefix = ['[suite]', 'name = "fuzz"', "[[scenario]]", 'name = "a"'] if head else []
    path = tmp_path_factory.getbasetemp() / "toml-ish.toml"
    _assert_suite_or_one_line_error(path, "\n".join(prefix + body) + "\n")


@FUZZ
@given(content=st.one_of(st.binary(max_size=200), st.text(max_size=200)))
def test_fuzz_arbitrary_bytes_and_text(tmp_path_factory, content):
    _assert_suite_or_one_line_error(tmp_path_factory.getbasetemp() / "random.toml", content)


def test_parts_cover_every_scenario_once_under_a_findable_name(tmp_path):
    """A scenario in no sub-suite belongs to the suite itself, not to nothing."""
    path = tmp_path / "my-suite.toml"
    path.write_text(_doc_example())
    suite = load_suite(path)
    parts = suite.parts()
    assert [(part.name, part.names) for part in parts] == [("my-suite-calm", ("wide-weak",)),
                                                           ("my-suite", ("turbulent-drift",))]
    assert parts[1].seeds("turbulent-drift") == (0, 1, 2, 3, 4)
    paper = load_suite("paper")
    assert [part.name for part in paper.parts()] == [sub.name for sub in paper.sub_suites]
    assert sum(len(part) for part in paper.parts()) == len(paper)
    general = load_suite("general")
    assert general.parts() == (general,)
    calm = load_suite(path, sub_suite="my-suite-calm")
    assert calm.parts() == (calm,)
    table = load_suite("paper-t2")
    assert table.parts() == (table,) and len(table) == 4


def test_a_drifting_dryden_field_moves_with_the_mean_wind_and_a_ground_fixed_one_stays(tmp_path):
    """Taylor's frozen turbulence: with ``drifting = true`` the gust met at (x, t) is the one that was at
    x - W t at time 0 (W the mean wind); without it the field stays over the ground."""
    import numpy as np

    from soarbench.atmosphere import DrydenTurbulence

    def dryden(drifting: str) -> DrydenTurbulence:
        path = tmp_path / f"d{len(drifting)}.toml"
        path.write_text(textwrap.dedent(f"""
            [suite]
            name = "drift"
            [[scenario]]
            name = "a"
            n_seeds = 2
            [[scenario.air]]
            kind = "mean_wind"
            north = 3.0
            east = -1.0
            [[scenario.air]]
            kind = "dryden"
            {drifting}
        """))
        [turbulence] = [c for c in load_suite(path).entries[0].scenario.with_seed(1).air.components
                        if isinstance(c, DrydenTurbulence)]
        return turbulence

    start = np.array([[-50.0, -50.0, 100.0], [10.0, 20.0, 80.0]])
    t = 7.0
    moved = start + np.array([3.0, -1.0, 0.0]) * t
    drifting, fixed = dryden("drifting = true"), dryden("")
    assert np.allclose(drifting.sample(moved, t), drifting.sample(start, 0.0), rtol=0, atol=1e-12)
    assert np.array_equal(fixed.sample(start, t), fixed.sample(start, 0.0))
    assert not np.allclose(fixed.sample(moved, t), fixed.sample(start, 0.0), atol=1e-3)

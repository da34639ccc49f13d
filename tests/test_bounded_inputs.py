"""Hostile options, suite files and damaged stores get one line and exit 2.

Each case gets one ``error:`` line naming the field, exit code 2, and nothing already written changes:
no traceback, no signal, no silent default, no stall.
"""

import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from soarbench.harness.store import ResultStore
from tests.report import fixtures as fx

REPO = Path(__file__).resolve().parents[1]


def soarbench(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "soarbench.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=600)


def assert_one_line(result, *words):
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2, result.stderr[-2000:]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr[-2000:]
    for word in words:
        assert word in lines[0], lines[0]


RUN = ("run", "--suite", "paper-t5", "--fidelity", "pointmass")


@pytest.mark.parametrize("args, words", [
    (("-j", "99999999999999999999999", "--controller", "wings-level"), ("--jobs", "1024")),
    (("--time-budget", "1e300", "--controller", "wings-level"), ("--time-budget", "3600")),
    (("--time-budget", "nan", "--controller", "wings-level"), ("--time-budget",)),
    (("--time-budget", "0", "--controller", "wings-level"), ("--time-budget",)),
    (("--controller", "os:system"), ("os:system", "class")),
    (("--controller", "os:wait"), ("os:wait",)),
    (("--controller", "time:sleep"), ("time:sleep",)),
    (("--controller", "os:abort"), ("os:abort",)),
    (("--controller", "os:fork"), ("os:fork",)),
])
def test_bad_run_options_are_one_line_and_create_no_store(tmp_path, args, words):
    result = soarbench(*RUN, *args, "--results", str(tmp_path / "r.sqlite"))
    assert_one_line(result, *words)
    assert not (tmp_path / "r.sqlite").exists()


def test_an_empty_results_path_is_refused(tmp_path):
    assert_one_line(soarbench(*RUN, "--controller", "wings-level", "--results", "", cwd=tmp_path), "--results")
    assert_one_line(soarbench("results", "", cwd=tmp_path), "results store")
    assert not list(tmp_path.iterdir())  # no ./results.sqlite written silently


@pytest.mark.slow
def test_an_oversized_suite_file_and_a_deep_key_are_refused_before_parsing(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text('[suite]\nname = "big"\n' + "# padding\n" * 120_000)
    assert_one_line(soarbench(*RUN[:1], "--suite", str(big), "--controller", "wings-level",
                              "--results", str(tmp_path / "r")), "big.toml", "1,000,000")
    deep = tmp_path / "deep.toml"  # 200 KB, one dotted key of 100,000 parts: minutes in tomllib
    deep.write_text("a" + ".b" * 100_000 + " = 1\n")
    assert_one_line(soarbench(*RUN[:1], "--suite", str(deep), "--controller", "wings-level",
                              "--results", str(tmp_path / "r")), "deep.toml", "dotted parts")
    nested = tmp_path / "nested.toml"
    nested.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    assert_one_line(soarbench(*RUN[:1], "--suite", str(nested), "--controller", "wings-level",
                              "--results", str(tmp_path / "r")), "nested.toml", "nested")


@pytest.fixture
def store_path(tmp_path):
    path = tmp_path / "results.sqlite"
    scene = fx.scenario("t2-start", (fx.BellThermal(),))
    records = fx._standard("paper-t2", scene, {"td3": ("circle", 1.0)}, seeds=tuple(range(30)))  # many pages
    with ResultStore(path) as store:
        store.write(records)
    return path


def _damage(path: Path) -> None:
    data = bytearray(path.read_bytes())
    page = 4096
    # pages of the second half (the episode and trajectory rows), not the schema and meta pages at the start
    for start in range(len(data) // page // 2 * page, len(data), 2 * page):
        data[start:start + page] = bytes((i * 37) % 256 for i in range(min(page, len(data) - start)))
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("command", ["results", "results --json", "report", "export", "run"])
def test_a_damaged_store_is_one_line_everywhere_and_never_written(store_path, tmp_path, command):
    _damage(store_path)
    before = store_path.read_bytes()
    extra = {"report": ("--out", str(tmp_path / "out")), "export": ("--out", str(tmp_path / "e.csv"))}
    if command == "run":
        result = soarbench(*RUN, "--controller", "wings-level", "--results", str(store_path))
    else:
        name, *flags = command.split()
        result = soarbench(name, str(store_path), *flags, *extra.get(name, ()))
    assert_one_line(result, str(store_path))
    assert store_path.read_bytes() == before


def test_a_bad_metrics_row_is_one_line(store_path):
    with sqlite3.connect(store_path) as conn:
        conn.execute("UPDATE episodes SET metrics_json = '{not json' WHERE id = 1")
    assert_one_line(soarbench("results", str(store_path)), "episode row 1")
    assert_one_line(soarbench("results", str(store_path), "--json"), "episode row 1")


SUITE_HEAD = '[suite]\nname = "s"\n[[scenario]]\nname = "a"\n'
THERMAL = '[[scenario.air]]\nkind = "bell_thermal"\n'


@pytest.mark.parametrize("body, words", [
    (THERMAL + "w_max = 1e6", ("air[0].w_max", "[-20, 20] m/s")),
    (THERMAL + "radius = 1e300", ("air[0].radius", "[5, 2000] m")),
    (THERMAL + "radius = 5e-324", ("air[0].radius", "[5, 2000] m")),
    (THERMAL + "x = 1e300", ("air[0].x", "[-100000, 100000] m")),
    ("h = 1e12", ("h", "(0, 10000] m")),
    ("x = 1e300", ("x", "[-100000, 100000] m")),
    ("min_altitude = -1e300", ("min_altitude", "[-1000, 10000] m")),
    ("max_airspeed = 1e300", ("max_airspeed", "(0, 100] m/s")),
    ("seeds = [9223372036854775808]", ("seeds[0]", "2**63")),
    ('[scenario.airframe]\nname = "tiny"\nspan = 5e-324', ("airframe.span", "[0.1, 50] m")),
])
def test_physically_meaningless_suites_are_refused_naming_the_field_and_its_range(body, words):
    """Each value is refused before flying (it would give NaN energy, a bogus ok row or a failed store write)."""
    from soarbench.suites import SuiteError, parse_suite

    with pytest.raises(SuiteError) as info:
        parse_suite(SUITE_HEAD + body + "\n", source="s.toml")
    message = str(info.value)
    assert "\n" not in message and message.startswith("s.toml: scenario 'a' ")
    for word in words:
        assert word in message, message


@pytest.mark.parametrize("value", [0, -3, True, 2.0, "4", None])
def test_a_count_option_refuses_what_is_not_an_integer_at_least_its_lowest(value):
    from soarbench.ranges import check_integer

    with pytest.raises(ValueError, match=r"^--seeds must be an integer >= 1, got "):
        check_integer("--seeds", value, 1)
    assert check_integer("--seeds", 1, 1) == 1 and check_integer("--seed", 0, 0) == 0

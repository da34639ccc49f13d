"""``soarbench report`` and ``soarbench export-igc``: happy paths and one-line errors with exit code 2."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from soarbench.cli import app
from soarbench.harness.store import ResultStore
from soarbench.report import build_report
from tests.report import fixtures as fx

# fail() prints through rich, which wraps at the terminal width (80 columns when not a terminal);
# a wide terminal keeps each message on the one line it is written as.
RUNNER = CliRunner(env={"COLUMNS": "1000"})


@pytest.fixture(scope="module")
def store_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("results") / "results.sqlite"
    scene = fx.scenario("t2-start", (fx.BellThermal(),))
    records = fx._standard("paper-t2", scene, {"td3": ("circle", 1.0)})
    with ResultStore(path) as store:
        store.write(records)
    return path


def test_report_command_writes_the_report(store_path, tmp_path):
    result = RUNNER.invoke(app, ["report", str(store_path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "out" / "index.html").is_file() and (tmp_path / "out" / "report.md").is_file()
    assert "3 episodes" in result.output


def test_report_command_bad_results_path(tmp_path):
    result = RUNNER.invoke(app, ["report", str(tmp_path / "missing.sqlite"), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2
    assert result.stderr.strip().count("\n") == 0
    assert "does not exist" in result.stderr and "Traceback" not in result.output
    not_a_store = tmp_path / "junk.sqlite"
    not_a_store.write_text("not sqlite")
    result = RUNNER.invoke(app, ["report", str(not_a_store), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and result.stderr.strip().count("\n") == 0


def test_build_report_reads_the_store_read_only(store_path, tmp_path):
    before = store_path.read_bytes()
    files = build_report(store_path, tmp_path / "out", load_controllers=False)
    assert files.index_html.is_file() and files.figures
    assert store_path.read_bytes() == before
    with pytest.raises(ValueError, match="does not exist"):
        build_report(tmp_path / "nothing.sqlite", tmp_path / "o")


def test_export_igc_command(store_path, tmp_path):
    out = tmp_path / "flight.igc"
    result = RUNNER.invoke(app, ["export-igc", str(store_path), "--episode", "paper-t2/t2-start/td3/0",
                                 "--out", str(out), "--lat", "47.5", "--lon", "-122.3"])
    assert result.exit_code == 0, result.output
    lines = out.read_text(encoding="ascii").splitlines()
    assert sum(line.startswith("B") for line in lines) == 101
    first = next(line for line in lines if line.startswith("B"))
    # B HHMMSS DDMMmmm N DDDMMmmm W: 50 m south-west of 47.5 N, 122.3 W
    assert first.startswith("B120000") and first[7:9] == "47" and first[14] == "N"
    assert first[15:18] == "122" and first[23] == "W"


@pytest.mark.parametrize("episode, expected", [
    ("paper-t2/t2-start/td3/7", "paper-t2/t2-start/td3/0"),
    ("paper-t9/nothing/td3/0", "stored: paper-t2/t2-start/optimal-interface/0, paper-t2/t2-start/td3/0"),
    ("paper-t2/td3/0", "must be SUITE/SCENARIO/CONTROLLER/SEED"),
    ("paper-t2/t2-start/td3/zero", "seed must be an integer"),
])
def test_export_igc_unknown_episode_names_what_exists(store_path, tmp_path, episode, expected):
    result = RUNNER.invoke(app, ["export-igc", str(store_path), "--episode", episode,
                                 "--out", str(tmp_path / "x.igc")])
    assert result.exit_code == 2
    assert result.stderr.strip().count("\n") == 0
    assert expected in result.stderr
    assert not (tmp_path / "x.igc").exists()

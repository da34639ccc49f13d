"""Trained agents as populations: one leaderboard entry over the training seeds, and every paper check per seed."""

from __future__ import annotations

import pytest

from soarbench.report import paper, write_report
from tests.report import fixtures as fx


def _population_records():
    """paper-t2's four starts; seeds 0-3 of td3 circle there, seed 4 flies away (fails)."""
    bell = (fx.BellThermal(w_max=8.0, radius=50.0),)
    records = []
    for x, y in ((-50.0, -50.0), (-50.0, 50.0), (50.0, -50.0), (50.0, 50.0)):
        scene = fx.scenario(f"t2-start-{x:+.0f}-{y:+.0f}", bell, x, y)
        outcomes = {f"td3@{s}": ("circle", 1.0 + 0.1 * s) for s in range(4)}
        outcomes.update({"td3@4": ("away", -0.6), "td3": ("circle", 1.3)})
        outcomes.update({f"optimised-td3@{s}": ("circle", 1.2) for s in range(5)})
        records += fx._standard("paper-t2", scene, outcomes)
    return records


def test_every_paper_check_is_stated_per_seed_with_the_rule():
    findings = paper.population_findings(_population_records())
    per_start = [f for f in findings if f.table == "t2" and f.where != "table"]
    assert len(per_start) == 4
    for finding in per_start:  # td3 succeeds at each start for seeds 0-3, not for seed 4
        assert dict(finding.per_seed) == {0: True, 1: True, 2: True, 3: True, 4: False}
        assert finding.held == 4 and finding.verdict == "reproduces"
    assert paper.PopulationFinding("t2", "x", "c", ((0, True), (1, False), (2, True), (3, False), (4, False))
                                   ).verdict == "mixed"
    assert paper.PopulationFinding("t2", "x", "c", ((0, True), (1, False), (2, False), (3, False), (4, False))
                                   ).verdict == "does not reproduce"
    assert paper.PopulationFinding("t2", "x", "c", ((0, True), (1, None))).verdict == "n/a"


def test_the_leaderboard_ranks_the_population_as_one_entry_with_an_interval(tmp_path):
    report = write_report(_population_records(), tmp_path, load_controllers=False).report_md.read_text()
    board = report.split("\n## Leaderboard", 1)[1].split("\n## ", 1)[0]
    assert "td3@all (5 training seeds)" in board and "optimised-td3@all (5 training seeds)" in board
    row = next(line for line in board.splitlines() if "td3@all (5 training seeds)" in line
               and "optimised" not in line)
    assert "(1 seed)" not in row  # the seeds' spread gives the interval its width on a deterministic scenario
    assert "| td3@3 |" not in board  # members are listed apart, not ranked
    assert "Over the training seeds" in report and "holds for" in report


@pytest.mark.slow
def test_the_first_ranking_is_out_of_sample_when_a_trained_agent_flew_its_training_scenario(tmp_path):
    bell = (fx.BellThermal(w_max=8.0, radius=50.0),)
    records = []
    for name, (x, y) in (("sw", (-50.0, -50.0)), ("far", (-80.0, 0.0))):  # sw: td3's training start
        records += fx._standard("my-suite", fx.scenario(f"start-{name}", bell, x, y),
                                {"td3": ("circle", 1.0), "ardusoar": ("circle", 0.9)})
    report = write_report(records, tmp_path, load_controllers=False).report_md.read_text()
    board = report.split("\n## Leaderboard", 1)[1].split("\n## ", 1)[0]
    oos, full = board.split("Out of sample, sixdof: the 1 of 2 scenarios", 1)[1].split("Leaderboard, sixdof: all", 1)
    assert "| 1 | td3 | " in oos and "| 1 / 1 |" in oos  # ranked on the one scenario nobody trained on
    assert "| 1 | td3 § | " in full and "§ 1 of 2 runs on a scenario it was trained on" in full

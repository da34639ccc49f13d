"""The committed paper report (reports/paper/): no normalised score above 1 unless flagged, its turbulent
rows are what the code flies now, and its figures folder holds only the figures it shows."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from soarbench.harness.records import Status
from soarbench.harness.runner import EpisodeTask, run_episode
from soarbench.report.analysis import BEATS_REFERENCE_TOLERANCE, REFERENCE_NAMES
from soarbench.suites import load_suite

REPORT = Path(__file__).resolve().parents[2] / "reports" / "paper" / "report.md"


def _table_after(markdown: str, caption_start: str) -> list[dict[str, str]]:
    """The Markdown table that follows the line starting with ``caption_start``, as rows of cells."""
    lines = markdown.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(caption_start))
    table: list[str] = []
    for line in lines[start + 1:]:
        if line.startswith("|"):
            table.append(line)
        elif table:
            break
    header = [cell.strip() for cell in table[0].strip("|").split("|")]
    return [dict(zip(header, (cell.strip() for cell in row.strip("|").split("|")), strict=True))
            for row in table[2:]]


def test_no_score_above_one_unless_the_report_flags_a_beaten_reference():
    markdown = REPORT.read_text()
    beaten = int(re.search(r"(\d+) beaten references", markdown).group(1))
    summary = _table_after(markdown, "*Every suite x controller x fidelity")
    column = next(name for name in summary[0] if name.startswith("S: IQM"))
    scores = {}  # (suite, controller, fidelity) -> the S point estimate
    for row in summary:
        if match := re.match(r"-?\d+\.\d+", row[column]):
            scores[(row["suite"], row["controller"], row["fidelity"])] = float(match.group(0))
    assert scores, "the committed report has no S"
    flagged = set(re.findall(r"reference beaten: ([^ ]+) / .*?: (\S+) scores S", markdown))
    assert len(re.findall(r"^- reference beaten:", markdown, flags=re.MULTILINE)) == beaten
    for (suite, controller, _), score in scores.items():
        if controller.rstrip(" †") in REFERENCE_NAMES or score <= 1 + BEATS_REFERENCE_TOLERANCE:
            continue
        # a summary row above 1 must be one the report flags: a beaten (so wrong) reference
        assert (suite, controller.rstrip(" †‡")) in flagged, (suite, controller, score)
    # and no score is blown up by a tiny span (S is not defined below MIN_SCORE_SPAN)
    assert min(scores.values()) > -10.0


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["wings-level", "fixed-attitude"])
def test_the_committed_paper_t6_rows_are_what_the_code_flies_now(controller):
    # Through paper-t6's gusts a 1e-9 rad change of one command can move the energy by tens of J/kg
    # (seed 0: optimal/shipped.py), so any change to the flight loop (plant, runner, action round trip) shows
    # in these means: re-flying all 20 seeds must give the committed figure to its printed digit, or
    # the report must be regenerated with the change (README, "make paper").
    summary = _table_after(REPORT.read_text(), "*Every suite x controller x fidelity")
    row = next(r for r in summary if (r["suite"], r["controller"], r["fidelity"]) == ("paper-t6", controller, "sixdof"))
    committed = float(row["mean raw ΔE at end (J/kg)"])
    suite = load_suite("paper-t6")
    scenario, = suite.scenarios
    gains = []
    for seed in suite.seeds(scenario.name):
        record = run_episode(EpisodeTask(suite.name, scenario, controller, seed, "sixdof"))
        assert record.status in (Status.OK, Status.TERMINATED), record.message
        gains.append(record.metrics["energy_gain_J_per_kg"])
    assert len(gains) == 20
    assert float(np.mean(gains)) == pytest.approx(committed, abs=0.05 + 1e-9)


def test_the_committed_report_ships_only_the_figures_it_shows():
    # write_report leaves files it did not write alone, so a figure of an earlier report would linger
    markdown, html = REPORT.read_text(encoding="utf-8"), (REPORT.parent / "index.html").read_text(encoding="utf-8")
    figures = sorted(p.name for p in (REPORT.parent / "figures").iterdir())
    assert figures, "no figures"
    assert [name for name in figures if name not in markdown or name not in html] == []

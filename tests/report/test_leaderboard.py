"""The leaderboard: per fidelity, sorted by S, references apart, no S last;
and intervals of zero width written as "(1 seed)"."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from soarbench.report import stats as st
from soarbench.report import write_report
from tests.report import fixtures as fx
from tests.report.test_report import _html_tables, _markdown_tables, _read

BELL = (fx.BellThermal(w_max=8.0, radius=50.0),)


def _ranked_records(seeds=(0, 1)):
    records = []
    for name, (x, y) in (("a", (-50.0, -50.0)), ("b", (50.0, 50.0))):
        scene = fx.scenario(f"lb-{name}", BELL, x, y)
        # "zeta" and "alpha" fly the same: a tie, broken by name. The scenario is deterministic, so the
        # controllers' seeds differ only where a controller draws from its seed: here each seed climbs a little
        # more (a distinct flight), while the references fly the same flight on every seed (copies: counted once)
        for seed in seeds:
            more = 0.05 * seed
            records += fx._standard("mine", scene, {"zeta": ("circle", 1.2 + more), "alpha": ("circle", 1.2 + more),
                                                    "mid": ("circle", 0.5 + more), "mpc": ("circle", 2.0 + more)},
                                    seeds=(seed,))
        start = (scene.start.x, scene.start.y)
        for seed in seeds:
            records.append(fx.record("mine", scene, "optimal-airframe", fx.flight(start, "circle", climb=2.8),
                                     seed=seed, captured=1.0, privileged=True))
    records = [dataclasses.replace(r, privileged=True) if r.controller == "mpc" else r for r in records]
    # a controller flown only where no reference flew: it has no S
    lonely = fx.scenario("lb-lonely", BELL, -80.0, 0.0)
    records.append(fx.record("mine", lonely, "lonely", fx.flight((-80.0, 0.0), "circle", climb=1.0)))
    # the same flights on the point mass, where "mid" does best
    for r in list(records):
        if r.scenario_name == "lb-a" and r.seed == 0:
            if r.controller == "mid":
                r = dataclasses.replace(r, metrics={**r.metrics, "energy_gain_J_per_kg": 4000.0})
            records.append(dataclasses.replace(r, fidelity="pointmass"))
    return records


def _expected_scores(records, controller, fidelity):
    energy = {(r.controller, r.scenario_digest, r.seed): r.metrics["energy_gain_J_per_kg"]
              for r in records if r.fidelity == fidelity}
    scores = []
    for r in records:
        if r.controller == controller and r.fidelity == fidelity:
            e_ref = energy[("wings-level", r.scenario_digest, r.seed)]
            e_opt = energy[("optimal-interface", r.scenario_digest, r.seed)]
            scores.append((r.metrics["energy_gain_J_per_kg"] - e_ref) / (e_opt - e_ref))
    return scores


@pytest.mark.slow
def test_leaderboard_ranks_by_score_per_fidelity_with_references_apart(tmp_path):
    records = _ranked_records()
    write_report(records, tmp_path, load_controllers=False)
    page, markdown = _read(tmp_path)
    tables = dict(_html_tables(page))
    header, *rows = tables["leaderboard"]
    assert header == ["rank", "controller", "S: IQM [95 % CI]", "runs / scenarios",
                      "mean regret E_opt − E (J/kg)", "note"]
    # sorted by S; tie alpha = zeta by name; mpc is privileged (it reads the true air): above every competitor,
    # but listed apart and never ranked; the references after it; the controller without S last
    assert [(row[0], row[1]) for row in rows] == [
        ("1", "alpha"), ("1", "zeta"), ("3", "mid"), ("4", "wings-level"), ("priv.", "mpc †"),
        ("ref.", "optimal-interface †"), ("ref.", "optimal-airframe †"), ("—", "lonely")]
    by_name = {row[1]: row for row in rows}
    mid = _expected_scores(records, "mid", "sixdof")
    assert by_name["mid"][2].startswith(f"{st.iqm(mid):.2f} [")
    assert by_name["mid"][3] == "4 / 2"
    e_opt = {(r.scenario_digest, r.seed): r.metrics["energy_gain_J_per_kg"] for r in records
             if r.controller == "optimal-interface" and r.fidelity == "sixdof"}
    regret = [e_opt[(r.scenario_digest, r.seed)] - r.metrics["energy_gain_J_per_kg"] for r in records
              if r.controller == "mid" and r.fidelity == "sixdof"]
    assert by_name["mid"][4] == f"{np.mean(regret):.1f} (n = 4)"
    assert by_name["lonely"][2] == "S not defined"
    assert by_name["lonely"][5].startswith("S not defined: no flown wings-level record (E_ref)")
    assert "not ranked" in by_name["optimal-airframe †"][5] and "not ranked" in by_name["mpc †"][5]
    # the mpc's S is shown all the same, above the best competitor's
    assert float(by_name["mpc †"][2].split()[0]) > float(by_name["alpha"][2].split()[0])
    # the point mass has its own board, where mid leads: the fidelities are never pooled
    _, *point_rows = tables["leaderboard-pointmass"]
    assert point_rows[0][1] == "mid"
    assert {row[1] for row in point_rows} >= {"alpha", "zeta", "mid", "wings-level"}
    # near the top: before the summary, in both renderings, and the same table in both
    assert page.index('id="leaderboard"') < page.index('id="summary"')
    assert markdown.index("## Leaderboard") < markdown.index("## Summary")
    assert [header, *rows] in _markdown_tables(markdown)


@pytest.mark.slow
def test_zero_width_intervals_say_one_seed(tmp_path):
    records = _ranked_records(seeds=(0,))
    write_report(records, tmp_path, load_controllers=False)
    page, markdown = _read(tmp_path)
    tables = dict(_html_tables(page))
    mid = {row[1]: row for row in tables["leaderboard"][1:]}["mid"]
    assert re.fullmatch(r"-?\d+\.\d\d \(1 seed\)", mid[2]), mid[2]
    summary_header, *summary = tables["summary"]
    column = summary_header.index("S: IQM [95 % CI]")
    assert all("(1 seed)" in row[column] for row in summary if row[1] == "mid")
    # nowhere is a zero-width interval printed as if it were certain
    for text in (page, markdown):
        assert not re.search(r"\\?\[(-?\d+\.\d+), \1\\?\]", text)
    # with two seeds per scenario the interval is printed
    write_report(_ranked_records(seeds=(0, 1)), tmp_path / "two", load_controllers=False)
    two = dict(_html_tables(_read(tmp_path / "two")[0]))
    assert {row[1]: row for row in two["leaderboard"][1:]}["mid"][2].count("[") == 1


@pytest.mark.slow
def test_a_users_own_suite_shows_no_empty_paper_sections(tmp_path):
    files = write_report(_ranked_records(), tmp_path, load_controllers=False)
    page, markdown = _read(tmp_path)
    ids = [table_id for table_id, _ in _html_tables(page)]
    assert not [table_id for table_id in ids if table_id.startswith("paper")]
    assert 'id="paper"' not in page and "Tables 2–6" not in page and "Tables 2–6" not in markdown
    assert "no records of suite" not in page + markdown
    assert not [line for line in files.problems if "paper's Table" in line]
    assert "leaderboard" in ids and 'id="suites"' in page  # the user's suite is there, with its figures
    # one paper suite among the records brings its own table back, and only its own:
    # Tables 3-6 of suites never flown are neither shown nor listed as missing
    paper_t2 = [r for r in fx.paper_records() if r.suite == "paper-t2"]
    files = write_report(_ranked_records() + paper_t2, tmp_path / "with-paper", load_controllers=False)
    page, markdown = _read(tmp_path / "with-paper")
    tables = dict(_html_tables(page))
    assert "paper-t2" in tables and not [t for t in tables if re.fullmatch(r"paper-t[3-6].*", t)]
    assert [row[1] for row in tables["paper-verdicts"][1:]] == ["paper-t2"]
    for suite in ("paper-t3", "paper-t4", "paper-t5", "paper-t6"):
        assert suite not in page + markdown
        assert not [line for line in files.problems if suite in line]

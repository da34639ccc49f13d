"""The report of a user's own small run: only the sections its records have data
for, the privileged apart from the ranking, a ranking by ΔE without references, copies of a deterministic
flight counted once, each reference drawn in its own style, and in-sample rows marked."""

from __future__ import annotations

import dataclasses
import re

import pytest

from soarbench.env import training_scenario
from soarbench.report import figures as fg
from soarbench.report import write_report
from tests.report import fixtures as fx
from tests.report.test_report import _html_tables, _read

BELL = (fx.BellThermal(w_max=8.0, radius=50.0),)


def _user_run(seeds=(0,), references=True):
    """wings-level, ardusoar and the privileged tuned fixed attitude on a user's suite (like paper-t2's starts)."""
    records = []
    for name, (x, y) in (("ne", (50.0, 50.0)), ("sw", (-50.0, 50.0))):
        scene = fx.scenario(f"start-{name}", BELL, x, y)
        outcomes = {"ardusoar": ("circle", 1.0), "fixed-attitude-tuned": ("circle", 1.6)}
        for r in fx._standard("my-suite", scene, outcomes, seeds=seeds):
            if r.controller == "fixed-attitude-tuned":
                r = dataclasses.replace(r, privileged=True)
            if references or r.controller != "optimal-interface":
                records.append(r)
    return records


def _rows(page, table="leaderboard"):
    return [(row[0], row[1]) for row in dict(_html_tables(page))[table][1:]]


def test_a_users_run_has_no_td3_curves_and_no_paper_tables(tmp_path):
    files = write_report(_user_run(), tmp_path, load_controllers=False)  # the shipped learning curves by default
    page, markdown = _read(tmp_path)
    assert 'id="learning"' not in page and "Learning curves" not in markdown
    assert not re.search(r"paper-t\d", page + markdown + "\n".join(files.problems))


def test_privileged_controllers_are_listed_apart_never_ranked(tmp_path):
    write_report(_user_run(), tmp_path, load_controllers=False)
    rows = _rows(_read(tmp_path)[0])
    # the tuned fixed attitude reads the true air: it scores highest, and is not #1
    assert rows[0] == ("1", "ardusoar")
    assert ("priv.", "fixed-attitude-tuned †") in rows
    assert [rank for rank, _ in rows if rank.isdigit()] == ["1", "2"]  # ardusoar, wings-level


def test_without_references_the_leaderboard_ranks_by_scored_energy(tmp_path):
    write_report(_user_run(references=False), tmp_path, load_controllers=False)
    page, markdown = _read(tmp_path)
    header = dict(_html_tables(page))["leaderboard"][0]
    assert header[2] == "mean ΔE scored (J/kg) [95 % CI]"
    assert "this table ranks by the mean scored energy gain ΔE" in page
    assert _rows(page)[:2] == [("1", "ardusoar"), ("2", "wings-level")]
    assert ("priv.", "fixed-attitude-tuned †") in _rows(page)


@pytest.mark.slow
def test_three_seeds_of_a_deterministic_scenario_count_once(tmp_path):
    records = _user_run(seeds=(0, 1, 2))
    write_report(records, tmp_path, load_controllers=False)
    page, markdown = _read(tmp_path)
    tables = dict(_html_tables(page))
    leaderboard = {row[1]: row for row in tables["leaderboard"][1:]}
    assert leaderboard["ardusoar"][2].endswith("(1 seed)") and leaderboard["ardusoar"][3] == "2 / 2"
    header, *summary = tables["summary"]
    ardusoar = dict(zip(header, next(row for row in summary if row[1] == "ardusoar"), strict=True))
    assert ardusoar["episodes"] == "2" and ardusoar["mean ΔE scored (J/kg) [95 % CI]"].endswith("(1 seed)")
    assert "count once" in page or "counts once" in page
    assert not re.search(r"\[(-?\d+\.\d+), \1\]", page)
    # a seeded scenario (turbulence): its seeds are different flights, and keep their interval
    turbulent = fx.scenario("gusty", (*BELL, fx.DrydenTurbulence(intensity="light")), -50.0, 50.0)
    seeded = []
    for seed in (0, 1, 2):
        # one digest for all seeds, as soarbench run stores them (the suite entry's scenario)
        for r in fx._standard("my-suite", turbulent, {"ardusoar": ("circle", 1.0 + 0.1 * seed)},
                              seeds=(seed,)):
            seeded.append(r)
    write_report(seeded, tmp_path / "seeded", load_controllers=False)
    rows = {row[1]: row for row in dict(_html_tables(_read(tmp_path / "seeded")[0]))["leaderboard"][1:]}
    assert "[" in rows["ardusoar"][2] and rows["ardusoar"][3] == "3 / 1"


def test_each_reference_has_its_own_style_in_every_figure():
    records = _user_run()
    start = (50.0, 50.0)
    styles = {}
    for name in ("optimal-interface", "optimal-airframe", "steady-circling"):
        record = fx.record("my-suite", fx.scenario("start-ne", BELL, *start), name, fx.flight(start, "circle"),
                           privileged=True)
        styles[name] = fg.trace_style(fg.Trace(name, record, True, "#000000"))
    pairs = {(style["color"], str(style["linestyle"])) for style in styles.values()}
    assert len(pairs) == 3
    assert len({style["color"] for style in styles.values()}) == 3
    assert len({str(style["linestyle"]) for style in styles.values()}) == 3
    plain = {fg.controller_style(i)[0] for i in range(len(fg.PALETTE))}
    assert not plain & {style["color"] for style in styles.values()}  # never a controller's colour
    assert fg.reference_legend(list(styles)).count(",") == 2
    assert records  # the same function draws the trajectories and the profiles (trace_style)


@pytest.mark.parametrize("controller", ["td3", "optimised-td3"])
def test_a_trained_controller_on_its_training_scenario_is_marked_in_sample(tmp_path, controller):
    trained = training_scenario()
    assert fx.scenario("t2-start-sw", BELL, -50.0, -50.0).digest() == trained.digest()
    records = []
    # (50, 50) would be in-sample too: the selected agent was chosen on Table 2's four starts
    for name, (x, y) in (("sw", (-50.0, -50.0)), ("far", (-80.0, 0.0))):
        records += fx._standard("my-suite", fx.scenario(f"start-{name}", BELL, x, y),
                                {controller: ("circle", 1.0), "ardusoar": ("circle", 0.9)})
    write_report(records, tmp_path, load_controllers=False)
    page, _ = _read(tmp_path)
    tables = dict(_html_tables(page))
    labels = {row[1] for row in tables["summary"][1:]}
    assert f"{controller} §" in labels and "ardusoar" in labels and "ardusoar §" not in labels
    row = next(row for row in tables["leaderboard"][1:] if row[1].startswith(controller))
    assert "§ 1 of 2 runs on a scenario it was trained on" in row[5]
    assert "§ in-sample" in page

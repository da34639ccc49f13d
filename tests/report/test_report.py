"""The comparison report: content, the paper rules, determinism, escaping, failures and missing data."""

from __future__ import annotations

import dataclasses
import html
import random
import re
import struct
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from soarbench.harness.records import Status
from soarbench.report import PAPER_FINDINGS, write_report
from soarbench.report import paper as paper_rules
from tests.report import fixtures as fx
from tests.report.fixtures import POLICY_PLUGINS, TITLE

PAPER_TABLE_IDS = [f"paper-t{n}" for n in range(2, 7)]


class _Tables(HTMLParser):
    """Every <table id=...> of a page as (id, rows of cell texts), in page order."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: list[tuple[str, list[list[str]]]] = []
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        if tag == "table":
            self.tables.append((dict(attrs).get("id", ""), []))
        elif tag == "tr" and self.tables:
            self.tables[-1][1].append([])
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self.tables[-1][1][-1].append("".join(self._cell))
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _unmarked(label: str) -> str:
    """A summary label without the in-sample mark (§), which rows of the TD3 training scenario carry."""
    return label.removesuffix(" §")


def _html_tables(text: str) -> list[tuple[str, list[list[str]]]]:
    parser = _Tables()
    parser.feed(text)
    return parser.tables


def _markdown_tables(text: str) -> list[list[list[str]]]:
    """Pipe tables of the Markdown as rows of unescaped cell texts (the separator row dropped)."""
    tables, current = [], None
    for line in text.splitlines():
        if line.startswith("|"):
            if current is None:
                current = []
                tables.append(current)
            if re.fullmatch(r"\|(---\|)+", line):
                continue
            cells = re.split(r"(?<!\\)\|", line.strip()[1:-1])
            current.append([html.unescape(re.sub(r"\\(.)", r"\1", c.strip())) for c in cells])
        else:
            current = None
    return tables


def _read(out: Path) -> tuple[str, str]:
    return (out / "index.html").read_text(encoding="utf-8"), (out / "report.md").read_text(encoding="utf-8")


def test_html_and_markdown_hold_the_same_tables_and_figures(rendered):
    out, files = rendered
    page, markdown = _read(out)
    tables = _html_tables(page)
    ids = [table_id for table_id, _ in tables]
    for table_id in ["summary", "scores-all", "paper-verdicts", *PAPER_TABLE_IDS, "packages", "scenarios"]:
        assert table_id in ids
    assert [rows for _, rows in tables] == _markdown_tables(markdown)
    images = re.findall(r'<img src="([^"]+)"', page)
    assert images == re.findall(r"!\[(?:\\.|[^\]\\])*\]\((figures/[^)]+)\)", markdown)
    assert sorted(images) == sorted(f"figures/{path.name}" for path in files.figures)
    assert all((out / image).is_file() for image in images)


def test_page_is_offline_and_script_free(rendered):
    page, markdown = _read(rendered[0])
    assert "<script" not in page and "<link" not in page and "@import" not in page
    assert not re.search(r"(src|href)=\"(https?:)?//", page)
    assert "http://" not in page and "https://" not in page
    assert "http://" not in markdown and "https://" not in markdown
    assert 'font-family: "DejaVu Sans"' in page  # the inline CSS itself is not entity-escaped


def test_summary_numbers_privilege_marks_and_paper_verdicts(rendered, report_records):
    page, _ = _read(rendered[0])
    tables = dict(_html_tables(page))
    summary = tables["summary"]
    header = summary[0]
    # the fixtures' paper-t2 start (-50, -50) is the TD3 training scenario: td3's rows there are in-sample (§)
    rows = {(row[0], _unmarked(row[1])): dict(zip(header, row, strict=True)) for row in summary[1:]}
    assert {row[1] for row in summary[1:] if row[0] == "paper-t2" and "td3" in row[1]} == {"td3 §", "optimised-td3 §"}
    td3_t2 = [r.metrics["energy_gain_J_per_kg"] for r in report_records
              if r.suite == "paper-t2" and r.controller == "td3"]
    # every td3 flight of the fixtures survives the horizon: scored and raw gains are the same
    # one seed per scenario: the zero-width interval is written as such, not as certainty
    assert rows[("paper-t2", "td3")]["mean ΔE scored (J/kg) [95 % CI]"] == f"{np.mean(td3_t2):.1f} (1 seed)"
    assert rows[("paper-t2", "td3")]["mean raw ΔE at end (J/kg)"] == f"{np.mean(td3_t2):.1f}"
    e_opt = {r.scenario_digest: r.metrics["energy_gain_J_per_kg"] for r in report_records
             if r.suite == "paper-t2" and r.controller == "optimal-interface"}
    regret = [e_opt[r.scenario_digest] - r.metrics["energy_gain_J_per_kg"] for r in report_records
              if r.suite == "paper-t2" and r.controller == "td3"]
    assert rows[("paper-t2", "td3")]["mean regret E_opt − E (J/kg)"].startswith(f"{np.mean(regret):.1f} (n = ")
    assert ("paper-t2", "optimal-interface †") in rows  # privileged: marked
    assert ("paper-t2", "td3 †") not in rows
    assert rows[("paper-t2", "wings-level")]["S: IQM [95 % CI]"].startswith("0.00 (1 seed)")
    assert rows[("paper-t2", "optimal-interface †")]["S: IQM [95 % CI]"].startswith("1.00")
    assert rows[("general", "crashy")]["controller errors"] == "1"
    assert "† privileged" in page
    verdicts = tables["paper-verdicts"]
    assert [(row[2], row[4]) for row in verdicts[1:]] == [("sixdof", "yes")] * 5
    for key, finding in PAPER_FINDINGS.items():
        assert finding.finding in page and finding.source.split(",")[0] in page
        assert f"paper-{key}" in tables


def test_png_files_carry_no_metadata(rendered):
    for path in rendered[1].figures:
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        chunks, offset = [], 8
        while offset < len(data):
            length, kind = struct.unpack(">I4s", data[offset:offset + 8])
            chunks.append(kind)
            offset += 12 + length
        assert not {b"tEXt", b"zTXt", b"iTXt", b"tIME"} & set(chunks), (path.name, chunks)
        assert b"matplotlib" not in data


@pytest.mark.slow
def test_same_records_give_byte_identical_files(rendered, report_records, tmp_path):
    out, _ = rendered
    shuffled = list(report_records)
    random.Random(7).shuffle(shuffled)  # the order of the input must not matter
    write_report(shuffled, tmp_path, title=TITLE, load_controllers=POLICY_PLUGINS,
                 learning_curves=fx.LEARNING_CURVES)
    first = {p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    second = {p.relative_to(tmp_path): p.read_bytes() for p in sorted(tmp_path.rglob("*")) if p.is_file()}
    assert sorted(first) == sorted(second)
    different = [str(name) for name in first if first[name] != second[name]]
    assert not different


def _tables(records):
    return {table.finding.table: table for table in paper_rules.paper_tables(records)}


def test_paper_rules_detect_each_departure():
    records = fx.paper_records()
    verdicts = {key: t.verdict.value for key, t in _tables(records).items()}
    assert verdicts == dict.fromkeys(PAPER_FINDINGS, "yes")

    # t2: td3 misses the thermal from one start
    broken = [dataclasses.replace(r, metrics={**r.metrics, "captured": 0.0})
              if r.suite == "paper-t2" and r.controller == "td3" and r.scenario_name.endswith("+50-+50")
              else r for r in records]
    table = _tables(broken)["t2"]
    assert table.verdict.value == "no"
    assert [row.verdict.value for row in table.rows].count("no") == 1

    # t2: td3 circles anticlockwise everywhere -> the clockwise preference fails
    anticlockwise = []
    for r in records:
        if r.suite == "paper-t2" and r.controller == "td3":
            start = (r.scenario["start"]["x"], r.scenario["start"]["y"])
            r = dataclasses.replace(r, trajectory=fx.flight(start, "circle", climb=1.2, clockwise=False))
        anticlockwise.append(r)
    table = _tables(anticlockwise)["t2"]
    assert [row.verdict.value for row in table.rows] == ["yes"] * 4
    assert dict(table.table_checks)["td3 circles clockwise at most starts"].value == "no"
    assert table.verdict.value == "no"

    # t3: td3 gains more at -40 than at -50 -> the table check fails, the rows still pass
    closer = [dataclasses.replace(r, metrics={**r.metrics, "energy_gain_J_per_kg": 5000.0})
              if r.suite == "paper-t3" and r.controller == "td3" and r.scenario_name == "t3-x0-40" else r
              for r in records]
    table = _tables(closer)["t3"]
    assert table.verdict.value == "no" and all(row.verdict.value == "yes" for row in table.rows)

    # t6: the fixed attitude dives hardest -> the airspeed order fails
    diving = [dataclasses.replace(r, trajectory=fx.flight((-50.0, -50.0), "away", climb=-0.3,
                                                           airspeed=(8.0, 25.0, 9.0)))
              if r.suite == "paper-t6" and r.controller == "fixed-attitude" else r for r in records]
    assert _tables(diving)["t6"].verdict.value == "no"


def test_paper_rules_say_na_when_a_controller_is_missing():
    records = [r for r in fx.paper_records() if r.controller != "optimised-td3"]
    tables = _tables(records)
    assert tables["t2"].verdict.value == "yes"  # needs only td3
    for key in ("t3", "t4", "t5", "t6"):
        assert tables[key].verdict.value == "n/a", key
        assert "optimised-td3 is not in the results" in tables[key].verdict.detail
    rows = {row.scenario_name: row for row in tables["t3"].rows}
    assert rows["t3-x0-40"].verdict.value == "yes"
    assert rows["t3-x0-100"].verdict.value == "n/a"
    # a failing check still says "no" even when another controller is missing
    failing = [dataclasses.replace(r, metrics={**r.metrics, "captured": 1.0, "energy_gain_J_per_kg": 10.0})
               if r.suite == "paper-t3" and r.controller == "td3" and r.scenario_name == "t3-x0-100" else r
               for r in records]
    assert {row.scenario_name: row for row in _tables(failing)["t3"].rows}["t3-x0-100"].verdict.value == "no"
    assert _tables([])["t2"].verdict.value == "n/a"


def _failure_records():
    """paper-t2 with a td3 controller error and an optimal-interface solver failure; paper-t3 without
    any wings-level record."""
    bell = (fx.BellThermal(w_max=8.0, radius=50.0),)
    records = []
    scene_a = fx.scenario("t2-a", bell, -50.0, -50.0)
    scene_b = fx.scenario("t2-b", bell, 50.0, 50.0)
    records += fx._standard("paper-t2", scene_a, {"td3": ("circle", 1.2)})
    for r in fx._standard("paper-t2", scene_b, {"td3": ("circle", 1.2)}):
        if r.controller == "td3":
            r = dataclasses.replace(r, status=Status.CONTROLLER_ERROR, end_reason=None,
                                    message="ValueError: act() returned a non-finite command [nan, 0.0]")
        elif r.controller == "optimal-interface":
            r = dataclasses.replace(r, status=Status.SOLVER_FAILURE, end_reason=None,
                                    message="IPOPT: Maximum_Iterations_Exceeded")
        records.append(r)
    scene_c = fx.scenario("t3-c", bell, -40.0, -50.0)
    records += [r for r in fx._standard("paper-t3", scene_c, {"td3": ("circle", 0.8)})
                if r.controller != "wings-level"]
    return records


def test_failed_episodes_and_missing_references_render_marked(tmp_path):
    files = write_report(_failure_records(), tmp_path, load_controllers=False)
    page, markdown = _read(tmp_path)
    problems = "\n".join(files.problems)
    assert ("controller error: paper-t2 / t2-b / td3 / sixdof / seed 0: ValueError: act() returned a non-finite"
            in problems)
    assert ("solver failure: paper-t2 / t2-b / optimal-interface / sixdof / seed 0: IPOPT:"
            " Maximum_Iterations_Exceeded" in problems)
    assert ("paper-t2 (sixdof): S not computed for 1 of 4 flown episodes: no flown optimal-interface record"
            in problems)
    assert ("paper-t3 (sixdof): S not computed for 2 of 2 flown episodes: no flown wings-level record (E_ref)"
            in problems)
    for suite in ("paper-t4", "paper-t5", "paper-t6"):  # suites the records do not hold need nothing
        assert suite not in problems and suite not in page
    tables = dict(_html_tables(page))
    summary = {(row[0], _unmarked(row[1])): row for row in tables["summary"][1:]}
    header = tables["summary"][0]
    td3 = dict(zip(header, summary[("paper-t2", "td3")], strict=True))
    assert td3["controller errors"] == "1" and td3["episodes"] == "2" and td3["flown"] == "1"
    optimal = dict(zip(header, summary[("paper-t2", "optimal-interface †")], strict=True))
    assert optimal["solver failures"] == "1"
    t3_td3 = dict(zip(header, summary[("paper-t3", "td3")], strict=True))
    assert t3_td3["S: IQM [95 % CI]"] == "—"
    t2_rows = {row[0]: row for row in tables["paper-t2"][1:]}
    assert t2_rows["t2-b"][-1] == "n/a: td3 flew no episode here (errors only)"
    assert "no flown episode (1 failed)" in t2_rows["t2-b"][2]
    assert "paper-t6" not in tables
    assert 'class="warn"' in page and 'class="na"' in page
    assert "Missing or failed" in markdown and "IPOPT: Maximum\\_Iterations\\_Exceeded" in markdown


def test_records_without_trajectories_still_render(tmp_path):
    records = [dataclasses.replace(r, trajectory={}) for r in _failure_records()]
    files = write_report(records, tmp_path, load_controllers=False)
    assert not [p for p in files.figures if "trajectories" in p.name]
    assert any("carry no trajectory" in line for line in files.problems)
    assert "no trajectories in the records" in (tmp_path / "index.html").read_text(encoding="utf-8")


def test_names_from_plug_ins_are_escaped(tmp_path):
    evil = "<script>alert(1)</script>"
    scene = fx.scenario("<img src=x onerror=alert(2)>", (fx.BellThermal(),))
    start = (scene.start.x, scene.start.y)
    records = [
        fx.record("general", scene, evil, fx.flight(start, "circle"), captured=1.0),
        fx.record("general", scene, "bad|name*_[x](y)", fx.flight(start, "away")),
        fx.record("general", scene, "crash", fx.flight(start, "away", seconds=3),
                  status=Status.CONTROLLER_ERROR,
                  message="</td></tr></table><b onmouseover=alert(3)>bold</b>"),
    ]
    files = write_report(records, tmp_path, title="<i>title</i>", load_controllers=False)
    page, markdown = _read(tmp_path)
    for raw in (evil, "<img src=x", "<b onmouseover", "<i>title</i>"):
        assert raw not in page and raw not in markdown
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "&lt;img src=x onerror=alert(2)&gt;" in page
    assert "&lt;b onmouseover=alert(3)&gt;bold&lt;/b&gt;" in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in markdown
    # Markdown table structure survives a "|" in a name
    assert "bad\\|name\\*\\_\\[x\\](y)" in markdown
    summary = dict(_html_tables(page))["summary"]
    assert len({len(row) for row in summary}) == 1
    assert [len(t[0]) for t in _markdown_tables(markdown) if t[0][0] == "suite"][0] == len(summary[0])
    assert all(re.fullmatch(r"[a-z0-9-]+\.png", path.name) for path in files.figures)


def test_policy_maps_drawn_for_tau_w_controllers_and_failures_reported(rendered):
    out, files = rendered
    page, _ = _read(out)
    assert any(p.name.startswith("policy-tests-report-fixtures-toytaupolicy") for p in files.figures)
    assert "tests.report.fixtures:DoesNotExist: ControllerNotFound" in page
    assert "Not a function of [τ, w] (no policy_map):" in page  # wings-level has no map
    assert "Not loaded (not selected):" in page


@pytest.mark.slow
def test_fidelities_are_never_pooled(tmp_path):
    """Point-mass and 6-DOF flights are separate summary rows and separate paper-table verdicts."""
    sixdof = [r for r in fx.paper_records() if r.suite == "paper-t2"]
    # the same flights on the point mass, where td3 falls out of the sky (as the shipped td3 does)
    pointmass = []
    for r in sixdof:
        if r.controller == "td3":
            start = (r.scenario["start"]["x"], r.scenario["start"]["y"])
            r = dataclasses.replace(r, trajectory=fx.flight(start, "away", climb=-2.0, seconds=8),
                                    status=Status.TERMINATED, end_reason="airspeed below minimum",
                                    metrics={**r.metrics, "captured": 0.0, "energy_gain_J_per_kg": -300.0})
        pointmass.append(dataclasses.replace(r, fidelity="pointmass"))
    tables = paper_rules.paper_tables(sixdof + pointmass)
    t2 = {t.fidelity: t for t in tables if t.finding.table == "t2"}
    assert sorted(t2) == ["pointmass", "sixdof"]
    assert t2["sixdof"].verdict.value == "yes" and t2["pointmass"].verdict.value == "no"
    write_report(sixdof + pointmass, tmp_path, load_controllers=False)
    page, markdown = _read(tmp_path)
    tables_html = dict(_html_tables(page))
    header, *rows = tables_html["summary"]
    td3 = [dict(zip(header, row, strict=True)) for row in rows if _unmarked(row[1]) == "td3"]
    assert sorted(row["fidelity"] for row in td3) == ["pointmass", "sixdof"]
    assert {row["fidelity"]: row["survived"] for row in td3} == {"sixdof": "4/4 (100 %)",
                                                                 "pointmass": "0/4 (0 %)"}
    verdicts = [row for row in tables_html["paper-verdicts"][1:] if row[1] == "paper-t2"]
    assert [(row[2], row[4].split(":")[0]) for row in verdicts] == [("sixdof", "yes"), ("pointmass", "no")]
    assert "paper-t2" in tables_html and "paper-t2-pointmass" in tables_html
    scores_header, *score_rows = tables_html["scores-all"]
    assert scores_header[:2] == ["controller", "fidelity"]
    assert [row[1] for row in score_rows if row[0] == "td3"] == ["sixdof", "pointmass"]
    assert "Table 2: round thermal" in markdown and "(pointmass)" in markdown


@pytest.mark.slow
def test_flights_off_the_trained_fidelity_are_marked(tmp_path):
    """The report marks a controller flown on a plant it was not trained for."""
    records = []
    for r in fx.paper_records():
        if r.suite != "paper-t2":
            continue
        records.append(r)
        if r.controller == "td3":
            records.append(dataclasses.replace(r, fidelity="pointmass",
                                               metrics={**r.metrics, "off_training_fidelity": 1.0}))
    files = write_report(records, tmp_path, load_controllers=False)
    page, _ = _read(tmp_path)
    tables = dict(_html_tables(page))
    labels = {(_unmarked(row[1]), row[2]) for row in tables["summary"][1:]}
    assert ("td3 ‡", "pointmass") in labels and ("td3", "sixdof") in labels
    assert any(row[0] == "td3 ‡" for row in tables["scores-all"][1:]) is False  # no E_opt on the point mass
    assert "td3 ‡" in tables["paper-t2-pointmass"][0] and "td3" in tables["paper-t2"][0]
    assert "off training fidelity: td3 flew 4 episodes on pointmass" in "\n".join(files.problems)
    assert "‡ flown on a fidelity (plant) the controller was not trained for" in page

"""The trajectory figures: one per scenario and fidelity, the lowest seed of every controller, and the
section of the suites that are not the paper's."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from soarbench.harness.records import EpisodeRecord
from soarbench.report import analysis as an
from soarbench.report import figures as fg
from soarbench.report import paper
from soarbench.report.context import SIXDOF, Context, fidelity_order, ordered_ids
from soarbench.report.document import FigureRef, Paragraph, Section
from soarbench.report.formatting import section_id, seed_ranges

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def _traces(context: Context, records: Sequence[EpisodeRecord]) -> tuple[list[fg.Trace], list[int]]:
    """One trace per controller: its lowest seed with a trajectory; and the seeds drawn."""
    traces, seeds = [], []
    ids = ordered_ids(context, records)
    members = an.population_members(ids)  # the seeds' agents: tables only
    for cid in (cid for cid in ids if cid not in members):
        candidates = [r for r in records if an.controller_id(r) == cid
                      and an.column(r, "x") is not None and an.column(r, "y") is not None]
        if not candidates:
            continue
        record = min(candidates, key=lambda r: (int(r.seed), r.fidelity))
        traces.append(fg.Trace(context.label(cid), record, an.is_reference(cid[0]),
                               *context.colours.get(cid, fg.controller_style(0))))
        seeds.append(int(record.seed))
    return traces, seeds


def scenario_figure(context: Context, suite: str, digest: str, records: Sequence[EpisodeRecord],
                     paper_figures: str = "") -> FigureRef | Paragraph:
    first = records[0]
    traces, seeds = _traces(context, records)
    where = f"{suite} / {first.scenario_name} / {first.fidelity}"
    if not traces:
        return Paragraph(f"{where}: no trajectories in the records, so no figure (build the report with"
                         " the trajectories loaded).", lead="No figure:")
    seed_text = f"seed {seed_ranges(seeds)}"
    thermal = an.first_thermal(first.scenario) is not None
    title = f"{where} ({seed_text})"
    drawn = fg.reference_legend([t.record.controller for t in traces if t.reference])
    references = f" References: {drawn}." if drawn else ""
    if thermal:
        start_h = (first.scenario.get("start") or {}).get("h", "?")
        caption = (f"{where}: top view over the updraft at t = 0 s and h = {start_h} m, with altitude and"
                   f" energy gain against time; the lowest seed of each controller ({seed_text}).{references}"
                   f" Dotted grey: {an.REFERENCE_CONTROLLER}.")

        def build() -> Figure:
            return fg.scenario_figure(title, first.scenario, traces)
    else:
        caption = (f"{where}: altitude, airspeed and energy gain against time; the lowest seed of each"
                   f" controller ({seed_text}).{references}")

        def build() -> Figure:
            return fg.timeseries_figure(title, traces)
    if paper_figures:
        caption += f" As the paper's {paper_figures}."
    # a 6-DOF figure's identity leaves the fidelity out: its file name does not depend on other fidelities
    identity = (suite, digest, first.scenario_name) if first.fidelity == SIXDOF else (
        suite, digest, first.fidelity, first.scenario_name)
    return context.figure("trajectories", identity, where, caption, build)


def other_suites_section(context: Context) -> Section | None:
    paper_suites = {f.suite for f in paper.PAPER_FINDINGS.values()}
    suites = sorted({r.suite for r in context.records} - paper_suites)
    if not suites:
        return None
    section = Section("suites", "Other suites: trajectories", [
        Paragraph("One figure per scenario and fidelity: the lowest seed of every controller that has a"
                  " trajectory.")])
    for suite in suites:
        suite_records = [r for r in context.records if r.suite == suite]
        blocks: list = []
        digests = sorted({(r.scenario_name, r.scenario_digest, fidelity_order(r.fidelity)) for r in suite_records})
        for _name, digest, (_, fidelity) in digests:
            scenario_records = [r for r in suite_records if r.scenario_digest == digest and r.fidelity == fidelity]
            blocks.append(scenario_figure(context, suite, digest, scenario_records))
        section.children.append(Section(section_id("suite", suite), suite, blocks))
    return section

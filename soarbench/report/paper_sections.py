"""The paper's Tables 2-6 as report sections: soarbench's numbers beside each finding and its verdict,
and the findings checked over every training seed."""

from __future__ import annotations

from soarbench.report import analysis as an
from soarbench.report import paper
from soarbench.report.context import OFF_FIDELITY_MARK, SIXDOF, Context
from soarbench.report.document import Bullets, Cell, Paragraph, Section, Table, cell
from soarbench.report.formatting import fmt, slug
from soarbench.report.trajectories import scenario_figure


def _paper_cell(result: paper.Outcome | None, airspeeds: bool) -> Cell:
    if result is None:
        return cell("—", "na")
    if result.n_flown == 0:
        return cell(f"no flown episode ({result.n_failed} failed)", "warn")
    parts = [f"ΔE {fmt(result.mean_energy)} J/kg"]
    if airspeeds:
        parts.append(f"V peak {fmt(result.peak_airspeed)}, end {fmt(result.final_airspeed)} m/s")
    else:
        parts.append(f"captured {result.n_captured}/{result.n_flown}")
        turns = [f"{result.cw} cw" if result.cw else "", f"{result.ccw} ccw" if result.ccw else ""]
        if any(turns):
            parts.append(", ".join(t for t in turns if t))
    if result.n_failed:
        parts.append(f"{result.n_failed} failed")
    return cell("; ".join(parts), "warn" if result.n_failed else "")


def paper_section(context: Context) -> Section:
    section = Section("paper", "The paper's Tables 2–6", [
        Paragraph("The source paper (Aerospace 10(10):895, 2023) lost the J/kg numbers of its tables in text"
                  " extraction; its qualitative findings survive (docs/spec.md section 1). Each table below"
                  " shows soarbench's numbers per scenario and controller (mean over the seeds) next to that"
                  " finding and a verdict computed by the stated rule."),
        Paragraph("a controller succeeds on a scenario when more than half of its flown seeds are captured"
                  " and gain energy; it gains energy when its mean scored energy gain is > 0 J/kg. A verdict is"
                  " \"n/a\" when a controller it needs is missing or flew nothing, and \"—\" where the paper"
                  " states nothing for that scenario.", lead="Rules:"),
    ])
    overview = []
    # only the paper suites the records hold: a table of a suite never flown says nothing (fidelity "")
    for table in [t for t in paper.paper_tables(context.records, context.roles) if t.fidelity]:
        finding = table.finding
        # the sixdof (the paper's plant) table keeps the plain id; another fidelity's gets a suffix
        suffix = "" if table.fidelity in (SIXDOF, "") else f"-{slug(table.fidelity)}"
        fidelity_text = table.fidelity or "—"
        # the training seeds' agents (name@N) are judged together below ("Over the training seeds")
        members = an.population_members(table.controllers)
        shown = [cid for cid in table.controllers if cid not in members]
        header = ["scenario", "parameter", *(context.label(cid, fidelity=table.fidelity) for cid in shown),
                  "paper expects", "reproduces?"]
        rows = []
        for row in table.rows:
            rows.append((cell(row.scenario_name), cell(row.parameter),
                         *(_paper_cell(row.by_controller.get(cid), table.airspeeds) for cid in shown),
                         cell("; ".join(row.checks) or "not stated"),
                         cell(row.verdict.text, row.verdict.style)))
        blocks: list = [
            Paragraph(finding.finding, lead="Paper's finding:"),
            Paragraph(f"{finding.scenario}. {finding.source}.", lead="Scenario and source:"),
            Paragraph(f"{fidelity_text} (only this plant's flights; another fidelity has its own table).",
                      lead="Fidelity:"),
            Paragraph(finding.rule, lead="Rule:"),
            Paragraph(table.verdict.text, lead="Reproduces?"),
        ]
        if table.table_checks:
            blocks.append(Bullets(tuple(f"{label}: {verdict.text}" for label, verdict in table.table_checks)))
        blocks += [Paragraph(note, lead="Note:") for note in table.notes]
        untrained = [context.labels[cid] for cid in table.controllers if (cid, table.fidelity) in context.off_fidelity]
        if untrained:
            blocks.append(Paragraph(f"{', '.join(untrained)} flew {table.fidelity} without being trained for it"
                                    f" ({OFF_FIDELITY_MARK}): the verdict measures the transfer to this plant.",
                                    lead="Note:"))
        if rows:
            blocks.append(Table(f"paper-{finding.table}{suffix}", tuple(header), tuple(rows),
                                caption=f"Table {finding.number} ({finding.suite}, {fidelity_text}): scored energy"
                                        " gain (J/kg) and outcome per scenario, mean over seeds."))
        else:
            blocks.append(Table(f"paper-{finding.table}{suffix}", ("scenario", "paper expects", "reproduces?"),
                                ((cell(f"no records of suite {finding.suite}", "na"), cell(finding.finding),
                                  cell(table.verdict.text, "na")),),
                                caption=f"Table {finding.number} ({finding.suite}): no results."))
            context.problems.append(f"{finding.suite}: no records, so the paper's Table {finding.number}"
                                    " is n/a")
        for row in table.rows:
            scenario_records = [r for r in context.records
                                if r.suite == finding.suite and r.scenario_digest == row.scenario_digest
                                and r.fidelity == table.fidelity]
            blocks.append(scenario_figure(context, finding.suite, row.scenario_digest, scenario_records,
                                           finding.figures))
        title = f"Table {finding.number}: {finding.scenario}" + (f" ({table.fidelity})" if table.fidelity else "")
        section.children.append(Section(f"paper-{finding.table}{suffix}-section", title, blocks))
        overview.append((cell(f"Table {finding.number}"), cell(finding.suite), cell(fidelity_text),
                         cell(finding.finding), cell(table.verdict.text, table.verdict.style)))
    section.blocks.insert(0, Table("paper-verdicts", ("table", "suite", "fidelity", "paper's finding",
                                                      "reproduces?"),
                                   tuple(overview), caption="Overview of the paper's tables whose suites the"
                                                            " records hold, one row per fidelity flown."))
    population = _population_section(context)
    if population is not None:
        section.children.insert(0, population)
    return section


def _population_section(context: Context) -> Section | None:
    """Every check of Tables 2-6 over the training seeds (td3@N, optimised-td3@N), "holds for k/n"."""
    seeds = paper.population_seeds(context.records)
    if len(seeds) < 2:
        return None
    findings = paper.population_findings(context.records)
    mark = {True: "Y", False: "n", None: "?"}
    rows = tuple((cell(f"Table {item.table[1:]}"), cell(item.where), cell(item.check),
                  *(cell(mark[value]) for _, value in item.per_seed),
                  cell(f"{item.held}/{len(item.per_seed)}", "num"),
                  cell(item.verdict, {"reproduces": "yes", "does not reproduce": "no"}.get(item.verdict, "na")))
                 for item in findings)
    header = ("table", "where", "check", *(f"s{seed}" for seed in seeds), "holds for", "verdict")
    return Section("paper-population", "Over the training seeds", [
        Paragraph(paper.POPULATION_RULE + ". Y: holds for that seed, n: does not, ?: cannot be checked (an agent"
                  " of that seed is missing). The tables below show the selected agent only; these rows are the"
                  " findings stated over every seed flown.", lead="Rule, fixed before looking:"),
        Paragraph("Table 2's four starts are the selection flights of the unsuffixed td3 (the best mean over"
                  " them, baselines/td3/select.py): for the selected agent they are in-sample; every other"
                  " table is out of sample.", lead="Selection:"),
        Table("paper-population", header, rows,
              caption=f"Each paper check with the agents of training seeds {', '.join(map(str, seeds))}."),
    ])

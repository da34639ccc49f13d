"""The summary: every suite x controller x fidelity, as the report's table and as what ``soarbench
results`` prints (:func:`summary`), from one computation."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from soarbench.harness.records import FAILED_STATUSES, EpisodeRecord, Status
from soarbench.report import analysis as an
from soarbench.report import stats as st
from soarbench.report.context import (
    IN_SAMPLE_TEXT,
    OFF_FIDELITY_MARK,
    PRIVILEGED_MARK,
    SIXDOF,
    Context,
    fidelity_order,
    make_context,
    marked,
    ordered_ids,
    score_strata,
)
from soarbench.report.document import Paragraph, Section, Table, cell
from soarbench.report.formatting import fmt, fmt_estimate, fraction, mean_n, one_seed_each


@dataclass(frozen=True)
class SummaryRow:
    """One suite x controller x fidelity of the summary: the values both tables print (J/kg, ms)."""

    suite: str
    label: str  # with its marks (†, ‡, §)
    fidelity: str
    episodes: int
    flown: int
    energy: st.Estimate | None  # scored ΔE, bootstrap mean
    energy_one_seed: bool
    raw_mean: float
    regret: tuple[float, ...]
    score: st.Estimate | None  # S, stratified-bootstrap IQM
    score_one_seed: bool
    captured: tuple[int, int]  # (captured, of)
    survived: tuple[int, int]
    decision: tuple[float, float] | None  # (mean, max) ms
    errors: int
    failures: int


def _summary_row(context: Context, suite: str, fidelity: str, cid: an.ControllerId, indices: list[int],
                 regrets: dict[int, float]) -> SummaryRow:
    records = context.records
    group = [records[i] for i in indices]
    flown = [r for r in group if an.is_flown(r)]
    # a 6-DOF group's key leaves the fidelity out: its resampling stream, and so its numbers, do not depend
    # on whether the store holds other fidelities
    key = (suite, *cid) if fidelity == SIXDOF else (suite, fidelity, *cid)
    energy = st.bootstrap_mean([an.scored_energy_gain(r) for r in flown], st.keyed_rng("energy", *key),
                               n_resamples=context.n_resamples)
    raw = [v for v in (an.raw_energy_gain(r) for r in flown) if math.isfinite(v)]
    strata = score_strata(context, indices)
    score = st.stratified_bootstrap_iqm([strata[d] for d in sorted(strata)], st.keyed_rng("score", *key),
                                        n_resamples=context.n_resamples)
    captured = [c for c in (an.metric(r, "captured") for r in flown) if math.isfinite(c)]
    decision = [d for d in (an.metric(r, "decision_time_ms") for r in group) if math.isfinite(d)]
    decision_max = [d for d in (an.metric(r, "decision_time_max_ms") for r in group) if math.isfinite(d)]
    return SummaryRow(
        suite, marked(context, cid, fidelity, indices), fidelity, len(group), len(flown), energy,
        one_seed_each(_by_scenario(flown).values()), float(np.mean(raw)) if raw else math.nan,
        tuple(regrets[i] for i in indices if i in regrets), score, one_seed_each(strata.values()),
        (sum(c == 1.0 for c in captured), len(captured)),
        (sum(r.status != Status.TERMINATED for r in flown), len(flown)),
        (float(np.mean(decision)), float(np.max(decision_max))) if decision and decision_max else None,
        sum(r.status in FAILED_STATUSES for r in group),  # controller errors, timeouts, crashes
        sum(r.status == Status.SOLVER_FAILURE for r in group))


def _by_scenario(records: Iterable[EpisodeRecord]) -> dict[str, list[EpisodeRecord]]:
    groups: dict[str, list[EpisodeRecord]] = defaultdict(list)
    for record in records:
        groups[record.scenario_digest].append(record)
    return groups


def summary_rows(context: Context) -> list[SummaryRow]:
    """Every suite x controller x fidelity, in the report's order."""
    records = context.records
    regrets = an.regrets(records)
    # fidelity is part of every group: a 6-DOF and a point-mass flight are different results
    by_group: dict[tuple[str, str, an.ControllerId], list[int]] = defaultdict(list)
    for index, record in enumerate(records):
        by_group[(record.suite, record.fidelity, an.controller_id(record))].append(index)
    rows = []
    for suite, fidelity in sorted({(r.suite, r.fidelity) for r in records},
                                  key=lambda pair: (pair[0], fidelity_order(pair[1]))):
        group_records = [r for r in records if r.suite == suite and r.fidelity == fidelity]
        for cid in ordered_ids(context, group_records):
            rows.append(_summary_row(context, suite, fidelity, cid, by_group[(suite, fidelity, cid)], regrets))
    return rows


def _summary_table(rows: Sequence[SummaryRow]) -> Table:
    cells = []
    for row in rows:
        cells.append((
            cell(row.suite), cell(row.label), cell(row.fidelity), cell(row.episodes, "num"), cell(row.flown, "num"),
            cell(fmt_estimate(row.energy, one_seed=row.energy_one_seed), "num"),
            cell(fmt(row.raw_mean, 1), "num"), cell(mean_n(row.regret), "num"),
            cell(fmt_estimate(row.score, 2, one_seed=row.score_one_seed)
                 + (f" (n = {row.score.n})" if row.score else ""), "num"),
            cell(fraction(*row.captured), "num"), cell(fraction(*row.survived), "num"),
            cell(f"{fmt(row.decision[0], 2)} / {fmt(row.decision[1], 2)}" if row.decision else "—", "num"),
            cell(row.errors, "warn" if row.errors else "num"),
            cell(row.failures, "warn" if row.failures else "num"),
        ))
    return Table(
        "summary",
        ("suite", "controller", "fidelity", "episodes", "flown", "mean ΔE scored (J/kg) [95 % CI]",
         "mean raw ΔE at end (J/kg)", "mean regret E_opt − E (J/kg)", "S: IQM [95 % CI]",
         "captured", "survived", "decision time mean / max (ms)", "controller errors", "solver failures"),
        tuple(cells),
        caption="Every suite x controller x fidelity. Energies and rates over the flown episodes (ok or"
                " terminated).",
    )


def summary_section(context: Context) -> Section:
    table = _summary_table(summary_rows(context))
    blocks = [
        Paragraph(f"{PRIVILEGED_MARK} privileged: the controller reads the true air (optimal-control"
                  " references, clairvoyant MPC); its numbers are a ceiling, not a competitor.",
                  lead="Legend:"),
        Paragraph(f"{OFF_FIDELITY_MARK} flown on a fidelity (plant) the controller was not trained for: it"
                  " declares trained_fidelities and this is not one of them (metric off_training_fidelity)."
                  " Allowed, and its numbers measure the transfer, not the controller on its own plant.",
                  lead="Legend:"),
        Paragraph("mean energy gain per unit mass over the flown episodes, ΔE = E_end − E_0 with"
                  " E = g h + V²/2 [P], with a percentile-bootstrap 95 % interval"
                  f" ({context.n_resamples} resamples of the episodes). Scored so that an early end"
                  " cannot be gamed: a flight ended at a limit is charged the airframe's still-air"
                  " minimum-sink loss for every second it did not fly, and never scores above the survival"
                  " floor, the lowest ΔE a flight that survives the horizon can end with"
                  " (g h_min + V_min²/2 − E_0). The raw ΔE at the flight's end is the next column.",
                  lead="ΔE:"),
        Paragraph(f"E_opt − E with E_opt the {an.OPTIMAL_CONTROLLER} energy on the same scenario, seed and"
                  " fidelity (J/kg; 0 = the ceiling), over the episodes that have one; read it before S.",
                  lead="regret:"),
        Paragraph(f"S = (E − E_ref)/(E_opt − E_ref) with E_ref the {an.REFERENCE_CONTROLLER} energy and E_opt"
                  f" the {an.OPTIMAL_CONTROLLER} energy on the same scenario, seed and fidelity (0 = the"
                  " trivial glide, 1 = interface-optimal); summarised by the interquartile mean over the runs"
                  " with a stratified bootstrap 95 % interval (seeds resampled within each scenario;"
                  " Agarwal et al., NeurIPS 2021). With one seed per scenario the interval has zero width."
                  f" S is not defined where E_opt − E_ref < {an.MIN_SCORE_SPAN:.1f} J/kg (the energy of 10 m"
                  " of height): there the ratio measures noise, and the episode is listed under Missing.",
                  lead="S:"),
        Paragraph("fraction of flown episodes with metric captured = 1 (circling inside one thermal radius"
                  " over the last 30 s without losing height); survived: flown episodes not ended by a limit"
                  " (h < 20 m, airspeed outside [5, 30] m/s) [P]. Controller errors and solver failures are"
                  " counted, never averaged.", lead="captured:"),
    ]
    if not context.scores.references_present:
        blocks.append(Paragraph(f"S is not computed: the records need both {an.REFERENCE_CONTROLLER} and"
                                f" {an.OPTIMAL_CONTROLLER} episodes.", lead="Missing:"))
    blocks += _counting_notes(context)
    return Section("summary-section", "Summary", [*blocks, table])


def _counting_notes(context: Context) -> list[Paragraph]:
    """The legend of § and the count of copies, where the records have any."""
    notes = []
    if context.in_sample:
        notes.append(Paragraph(IN_SAMPLE_TEXT + f" ({len(context.in_sample)} of {len(context.records)} runs).",
                               lead="Legend:"))
    if context.copies:
        notes.append(Paragraph(f"{context.copies} stored records are seeds of a deterministic scenario (no"
                               " seeded air component) that flew the same flight as a lower seed of the same"
                               " controller: each such flight counts once, so no interval is drawn from"
                               " copies.", lead="Counted once:"))
    return notes


@dataclass(frozen=True)
class Summary:
    """What ``soarbench results`` prints: the summary in full and in brief, the scores, and notes."""

    full: Table
    brief: Table
    scores: an.ScoreSet
    notes: tuple[str, ...]  # the legend of § and the count of copies, where there are any


BRIEF_HEADER = ("controller", "suite", "fidelity", "runs", "S [95 % CI]", "ΔE", "regret")


def _brief_table(rows: Sequence[SummaryRow]) -> Table:
    """The columns a user reads first: S with its interval, the scored ΔE and the mean regret (J/kg)."""
    cells = []
    for row in rows:
        runs = str(row.episodes) if row.flown == row.episodes else f"{row.flown}/{row.episodes}"
        cells.append((cell(row.label), cell(row.suite), cell(row.fidelity), cell(runs, "num"),
                      cell(fmt_estimate(row.score, 2, one_seed=row.score_one_seed), "num"),
                      cell(fmt(row.energy.point if row.energy else math.nan, 1), "num"),
                      cell(fmt(float(np.mean(row.regret)), 1) if row.regret else "—", "num")))
    return Table("summary-brief", BRIEF_HEADER, tuple(cells))


def summary(records: Sequence[EpisodeRecord], n_resamples: int = st.DEFAULT_RESAMPLES) -> Summary:
    """The report's summary of ``records`` and the scores it rests on: what ``soarbench results`` prints.

    One summary, computed once: the terminal and the report show the same numbers.
    """
    context = make_context(records, None, n_resamples)
    rows = summary_rows(context)
    notes = tuple(f"{p.lead} {p.text}" for p in _counting_notes(context))
    return Summary(_summary_table(rows), _brief_table(rows), context.scores, notes)

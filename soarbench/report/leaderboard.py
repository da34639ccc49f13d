"""The ranking sections: the leaderboard (one table per fidelity, ranked by S) and the normalised score
over all suites with its performance profiles."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from soarbench.report import analysis as an
from soarbench.report import figures as fg
from soarbench.report import stats as st
from soarbench.report.context import (
    IN_SAMPLE_MARK,
    PRIVILEGED_MARK,
    SIXDOF,
    Context,
    any_record,
    fidelity_order,
    marked,
    ordered_ids,
    role_names,
    score_strata,
)
from soarbench.report.document import Cell, Paragraph, Section, Table, cell
from soarbench.report.formatting import fmt, fmt_estimate, mean_n, one_seed_each, slug

PROFILE_RANGE = (-1.0, 1.2)  # the range of S the performance profiles show (what lies outside is counted)


def _why_no_score(context: Context, indices: Sequence[int]) -> str:
    """Why none of these records (one controller, one fidelity) has an S: the reasons, counted."""
    records = context.records
    flown = [records[i] for i in indices
             if an.is_flown(records[i]) and math.isfinite(an.scored_energy_gain(records[i]))]
    if not flown:
        return f"no flown episode ({len(indices)} controller errors or solver failures)"
    e_ref = an.energies_by_pair(records, an.REFERENCE_CONTROLLER)
    e_opt = an.energies_by_pair(records, an.OPTIMAL_CONTROLLER)
    reasons: dict[str, int] = defaultdict(int)
    for record in flown:
        key = an.pair_key(record)
        if key not in e_ref:
            reasons[f"no flown {an.REFERENCE_CONTROLLER} record (E_ref) on the same scenario, seed and fidelity"] += 1
        elif key not in e_opt:
            reasons[f"no flown {an.OPTIMAL_CONTROLLER} record (E_opt) on the same scenario, seed and fidelity"] += 1
        else:
            reasons[f"E_opt − E_ref < {an.MIN_SCORE_SPAN:.1f} J/kg (the optimum hardly beats"
                    f" {an.REFERENCE_CONTROLLER})"] += 1
    return "; ".join(f"{reason} ({count} of {len(flown)} flown)" for reason, count in sorted(reasons.items()))


LEADERBOARD_INTRO = (
    "one table per fidelity (plant), controllers sorted by the interquartile mean of the normalised score S over"
    " all their runs (0 = {ref}, 1 = {opt}), ties broken by name, with its stratified-bootstrap 95 % interval"
    " (seeds resampled within each scenario; \"(1 seed)\" where every scenario has one seed, so there is"
    " nothing to resample and the interval would have zero width). Beside it the mean regret E_opt − E (J/kg;"
    " 0 = the ceiling). Only competitors are ranked: the privileged controllers ({mark}, they read the true"
    " air) and the optimal-control references are listed apart below the ranked rows. Controllers without any"
    " S come last, with the reason.")
POPULATION_NOTE = (
    "a trained agent is ranked as its population: every training seed flown ({}) pooled into one entry, its S"
    " the IQM over training seeds x episodes, the interval from resampling the runs within each scenario, so"
    " the training seeds' spread gives it width even on deterministic scenarios (Agarwal et al. 2021: the run"
    " is the unit). The unsuffixed name is the one selected agent, ranked on its own.")
BY_ENERGY = ("No {ref} and {opt} records on these flights, so there is no S: this table ranks by the mean scored"
             " energy gain ΔE (J/kg, bootstrap 95 % interval) instead.")


@dataclass
class _Entry:
    """One controller's row of a leaderboard."""

    cid: an.ControllerId
    estimate: st.Estimate | None
    strata: dict[str, list[float]]
    regret: list[float]
    indices: list[int]


def _leaderboard_entry(context: Context, fidelity: str, cid: an.ControllerId, indices: list[int],
                       regrets: dict[int, float], by_energy: bool) -> _Entry:
    records = context.records
    key = cid if fidelity == SIXDOF else (fidelity, *cid)  # the scores table's key: the same interval
    if by_energy:
        strata: dict[str, list[float]] = defaultdict(list)
        for i in indices:
            if an.is_flown(records[i]) and math.isfinite(an.scored_energy_gain(records[i])):
                strata[records[i].scenario_digest].append(an.scored_energy_gain(records[i]))
        values = [v for d in sorted(strata) for v in strata[d]]
        estimate = st.bootstrap_mean(values, st.keyed_rng("energy-all", *key), n_resamples=context.n_resamples)
    else:
        strata = score_strata(context, indices)
        estimate = st.stratified_bootstrap_iqm([strata[d] for d in sorted(strata)],
                                               st.keyed_rng("score-all", *key), n_resamples=context.n_resamples)
    return _Entry(cid, estimate, strata, [regrets[i] for i in indices if i in regrets], indices)


def _leaderboard_rows(context: Context, fidelity: str, entries: list[_Entry], by_energy: bool) -> list[tuple]:
    """Ranked competitors (competition ranking), then the privileged, the references, and those without a value."""
    ranked = [e for e in entries if e.estimate is not None and e.cid not in context.privileged
              and not an.is_reference(e.cid[0])]
    privileged = [e for e in entries if e.cid in context.privileged and not an.is_reference(e.cid[0])]
    references = [e for e in entries if an.is_reference(e.cid[0])]
    unscored = [e for e in entries if e.estimate is None and e not in privileged and e not in references]
    ranked.sort(key=lambda e: (-e.estimate.point, context.labels[e.cid], e.cid))  # type: ignore[union-attr]
    what = "ΔE" if by_energy else "S"

    def row(rank: str, entry: _Entry, note: str) -> tuple[Cell, ...]:
        one_seed = one_seed_each(entry.strata.values())
        value = (f"{what} not defined" if entry.estimate is None
                 else fmt_estimate(entry.estimate, 1 if by_energy else 2, one_seed=one_seed))
        notes = [note] if note else []
        in_sample = sum(i in context.in_sample for i in entry.indices)
        if in_sample:
            notes.append(f"{IN_SAMPLE_MARK} {in_sample} of {len(entry.indices)} runs on a scenario it was trained on")
        return (cell(rank, "num"), cell(marked(context, entry.cid, fidelity, entry.indices)),
                cell(value, "num"),
                cell(f"{entry.estimate.n} / {len(entry.strata)}" if entry.estimate is not None else "—", "num"),
                cell(mean_n(entry.regret), "num"),
                cell("; ".join(notes), "na" if entry.estimate is None else ""))

    rows, previous, rank = [], None, 0
    for position, entry in enumerate(ranked, start=1):
        # ranked holds only entries with an estimate; competition ranking: equal values share a rank
        if entry.estimate.point != previous:  # type: ignore[union-attr]
            rank, previous = position, entry.estimate.point  # type: ignore[union-attr]
        rows.append(row(str(rank), entry, ""))
    rows += [row("priv.", e, f"privileged ({PRIVILEGED_MARK}, reads the true air): a ceiling, not ranked")
             for e in privileged]
    rows += [row("ref.", e, "optimal-control reference: not ranked") for e in references]
    why = (lambda e: "no flown episode") if by_energy else (lambda e: _why_no_score(context, e.indices))
    rows += [row("—", e, f"{what} not defined: {why(e)}") for e in unscored]
    return rows


def _entries(context: Context, fidelity: str, ids: Sequence[an.ControllerId],
             by_group: dict[tuple[str, an.ControllerId], list[int]], regrets: dict[int, float], by_energy: bool,
             keep: set[int] | None) -> list[_Entry]:
    """The leaderboard entries of ``ids`` over the records in ``keep`` (None: all), populations pooled."""
    def chosen(cid: an.ControllerId) -> list[int]:
        return [i for i in by_group[(fidelity, cid)] if keep is None or i in keep]

    populations = an.populations(ids)
    members = an.population_members(ids)
    entries = [_leaderboard_entry(context, fidelity, cid, chosen(cid), regrets, by_energy)
               for cid in ids if cid not in members and chosen(cid)]
    for base, group in populations.items():
        cid = (f"{base}@all", f"{len(group)} seeds")
        context.labels[cid] = f"{base}@all ({len(group)} training seeds)"
        indices = sorted(i for member in group for i in chosen(member))
        if indices:
            entries.append(_leaderboard_entry(context, fidelity, cid, indices, regrets, by_energy))
    return entries


def leaderboard_section(context: Context) -> Section:
    """One ranked table per fidelity: S (IQM over the runs, stratified-bootstrap 95 % interval over the
    scenarios' seeds) with the mean regret beside it; privileged controllers and references apart; controllers
    without S last. Without any S on a fidelity (no references), ranked by the scored ΔE instead."""
    records = context.records
    names = {"ref": an.REFERENCE_CONTROLLER, "opt": an.OPTIMAL_CONTROLLER, "mark": PRIVILEGED_MARK}
    blocks: list = [Paragraph(LEADERBOARD_INTRO.format(**names), lead="Leaderboard:")]
    if not records:
        blocks.append(Paragraph("The results hold no episode.", lead="Empty:"))
        return Section("leaderboard", "Leaderboard", blocks)
    regrets = an.regrets(records)
    by_group: dict[tuple[str, an.ControllerId], list[int]] = defaultdict(list)
    for index, record in enumerate(records):
        by_group[(record.fidelity, an.controller_id(record))].append(index)
    # out of sample: the scenarios on which no trained controller of these records was trained or selected
    tainted = {records[i].scenario_digest for i in context.in_sample}
    for fidelity in sorted({r.fidelity for r in records}, key=fidelity_order):
        ids = ordered_ids(context, [r for r in records if r.fidelity == fidelity])
        by_energy = not any(i in context.scores.scores for cid in ids for i in by_group[(fidelity, cid)])
        populations = an.populations(ids)
        if populations:
            blocks.append(Paragraph(POPULATION_NOTE.format(", ".join(
                f"{base}@all: {', '.join(context.labels[m] for m in group)}" for base, group in populations.items())),
                lead=f"Populations ({fidelity}):"))
        suffix = "" if fidelity == SIXDOF else f"-{slug(fidelity)}"
        if by_energy:
            blocks.append(Paragraph(BY_ENERGY.format(**names), lead=f"Ranked by ΔE ({fidelity}):"))
        value = "mean ΔE scored (J/kg) [95 % CI]" if by_energy else "S: IQM [95 % CI]"
        header = ("rank", "controller", value, "runs / scenarios", "mean regret E_opt − E (J/kg)", "note")
        flown = {records[i].scenario_digest for cid in ids for i in by_group[(fidelity, cid)]}
        outside = flown - tainted
        if tainted & flown and outside:
            keep = {i for cid in ids for i in by_group[(fidelity, cid)] if records[i].scenario_digest in outside}
            entries = _entries(context, fidelity, ids, by_group, regrets, by_energy, keep)
            blocks.append(Table(f"leaderboard-out-of-sample{suffix}", header,
                                tuple(_leaderboard_rows(context, fidelity, entries, by_energy)),
                                caption=f"Out of sample, {fidelity}: the {len(outside)} of {len(flown)} scenarios on"
                                        " which no trained controller here was trained or selected (by scenario"
                                        " digest), ranked by " + ("the scored ΔE." if by_energy else "S.")))
        entries = _entries(context, fidelity, ids, by_group, regrets, by_energy, None)
        blocks.append(Table(f"leaderboard{suffix}", header,
                            tuple(_leaderboard_rows(context, fidelity, entries, by_energy)),
                            caption=f"Leaderboard, {fidelity}: all suites of this fidelity, ranked by"
                                    f" {'the scored ΔE' if by_energy else 'S'}"
                                    + (f"; {IN_SAMPLE_MARK} marks the in-sample runs." if tainted & flown else ".")))
    return Section("leaderboard", "Leaderboard", blocks)


def scores_section(context: Context) -> Section:
    records = context.records
    Group = tuple[str, an.ControllerId]  # (fidelity, controller)
    per_group: dict[Group, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for index, score in context.scores.scores.items():
        record = records[index]
        per_group[(record.fidelity, an.controller_id(record))][record.scenario_digest].append(score)
    ordered = an.ordered_controllers((cid for _, cid in per_group), roles=role_names(context))
    groups = sorted(per_group, key=lambda group: (fidelity_order(group[0]), ordered.index(group[1])))
    several = len({fidelity for fidelity, _ in groups}) > 1
    rows = []
    curves = []
    all_scores = [s for s in context.scores.scores.values() if math.isfinite(s)]
    for fidelity, cid in groups:
        strata = per_group[(fidelity, cid)]
        values = [s for d in sorted(strata) for s in strata[d]]
        key = cid if fidelity == SIXDOF else (fidelity, *cid)
        estimate = st.stratified_bootstrap_iqm([strata[d] for d in sorted(strata)],
                                               st.keyed_rng("score-all", *key),
                                               n_resamples=context.n_resamples)
        rows.append((cell(context.label(cid, fidelity=fidelity)), cell(fidelity), cell(len(values), "num"),
                     cell(len(strata), "num"),
                     cell(fmt_estimate(estimate, 2, one_seed=one_seed_each(strata.values())), "num"),
                     cell(fmt(float(np.mean(values)), 2), "num"),
                     cell(fmt(float(np.min(values)), 2), "num"),
                     cell(fmt(float(np.max(values)), 2), "num")))
    blocks: list = []
    if not rows:
        blocks.append(Paragraph(f"No normalised scores: S needs flown {an.REFERENCE_CONTROLLER} and"
                                f" {an.OPTIMAL_CONTROLLER} records on the same scenario, seed and fidelity"
                                " (see the missing-data section).", lead="Missing:"))
        return Section("scores", "Normalised score over all suites", blocks)
    blocks.append(Table("scores-all",
                        ("controller", "fidelity", "runs", "scenarios", "S: IQM [95 % CI]", "mean S", "min S",
                         "max S"),
                        tuple(rows),
                        caption="All suites pooled, one row per controller and fidelity; strata = scenarios"
                                " (stratified bootstrap of the seeds)."))
    # a fixed range: one run at S = -40 (a crash charged its lost seconds) would squash every curve
    low, high = PROFILE_RANGE
    thresholds = np.linspace(low, high, 221)
    bands = []
    members = an.population_members(cid for _, cid in groups)
    for fidelity, cid in (g for g in groups if g[1] not in members):  # a curve per selected agent, not per seed
        strata = per_group[(fidelity, cid)]
        values = [s for d in sorted(strata) for s in strata[d]]
        label = f"{context.label(cid)} ({fidelity})" if several else context.label(cid)
        trace = fg.Trace(label, any_record(records, cid), an.is_reference(cid[0]),
                         *context.colours.get(cid, fg.controller_style(0)))
        curves.append((label, st.performance_profile(values, thresholds), fg.trace_style(trace)))
        key = cid if fidelity == SIXDOF else (fidelity, *cid)
        bands.append(st.performance_profile_band([strata[d] for d in sorted(strata)], thresholds,
                                                 st.keyed_rng("profile", *key), n_resamples=context.n_resamples))
    below = sum(score < low for score in all_scores)
    above = sum(score > high for score in all_scores)
    blocks.append(context.figure(
        "profile", ("profile",), "performance profiles",
        "Performance profiles of S: the fraction of runs (all suites) with S above each threshold τ,"
        " one curve per controller and fidelity"
        " (Agarwal et al., NeurIPS 2021). A curve above another everywhere dominates it. Shaded: pointwise"
        f" stratified-bootstrap 95 % band ({context.n_resamples} resamples of the seeds within each scenario;"
        " none where every scenario has one seed). Clipped: τ is shown over"
        f" [{fmt(low, 1)}, {fmt(high, 1)}]; {below} of {len(all_scores)} runs have S < {fmt(low, 1)}"
        f" (below every τ shown) and {above} have S > {fmt(high, 1)} (above every τ shown).",
        lambda: fg.profile_figure(curves, thresholds, bands)))
    return Section("scores", "Normalised score over all suites", blocks)

"""Assemble the comparison report from records and write it: ``index.html``, ``report.md``, figures.

:func:`write_report` takes a list of :class:`EpisodeRecord` (from the store, or made by hand) and
does not touch the store; :func:`build_report` is the thin wrapper that reads a results store.

Determinism: the same records (in any order) give byte-identical files. Records are sorted by the
store's report order first; every table, figure and list has a fixed order; bootstrap generators
are seeded per cell (:func:`soarbench.report.stats.keyed_rng`); PNGs carry no metadata text; no
timestamp is written (the package versions are those of the rendering environment).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import math
import re
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence, Sized
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

import soarbench
from soarbench.harness.records import FAILED_STATUSES, EpisodeRecord, Status
from soarbench.report import analysis as an
from soarbench.report import figures as fg
from soarbench.report import paper
from soarbench.report import stats as st
from soarbench.report.document import (
    Block,
    Bullets,
    Cell,
    FigureRef,
    Paragraph,
    Section,
    Table,
    cell,
    render_html,
    render_markdown,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DEFAULT_TITLE = "soarbench comparison report"
PRIVILEGED_MARK = "†"
OFF_FIDELITY_MARK = "‡"  # flown on a fidelity the controller was not trained for
IN_SAMPLE_MARK = "§"  # some runs flew a scenario the controller was trained on
IN_SAMPLE_TEXT = (f"{IN_SAMPLE_MARK} in-sample: some of these runs flew a scenario the controller was trained on"
                  " (its training scenario's digest), so they measure the fit, not the generalisation")
# the controllers of the shipped TD3 actor (baselines), trained on soarbench.env.training_scenario() [C]
SHIPPED_TD3 = ("td3", "optimised-td3", "td3-symmetry", "td3-correction")
PACKAGES = ("soarbench", "numpy", "scipy", "casadi", "torch", "stable-baselines3", "gymnasium", "matplotlib",
            "jinja2", "aerofiles")
FIGURES_DIR = "figures"
PROFILE_RANGE = (-1.0, 1.2)  # the range of S the performance profiles show (what lies outside is counted)
MAX_LISTED = 60  # problems listed one by one; the rest are counted
Progress = Callable[[int, int, str], None]  # (done, total, what) after each figure


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote (absolute paths) and the lines of its "missing" section."""

    index_html: Path
    report_md: Path
    figures: tuple[Path, ...]
    problems: tuple[str, ...]


# ------------------------------------------------------------------------------ formatting


def _fmt(value: float, digits: int = 1) -> str:
    if value is None or not math.isfinite(value):
        return "—"
    text = f"{value:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text  # no "-0.0"


def _fmt_estimate(estimate: st.Estimate | None, digits: int = 1, *, one_seed: bool = False) -> str:
    """"point [low, high]"; "point (1 seed)" where the interval has zero width because only one seed
    was resampled (``one_seed``: one run in every stratum, or one value): that width is no certainty."""
    if estimate is None:
        return "—"
    if estimate.degenerate and (one_seed or estimate.n == 1):
        return f"{_fmt(estimate.point, digits)} (1 seed)"
    return f"{_fmt(estimate.point, digits)} [{_fmt(estimate.low, digits)}, {_fmt(estimate.high, digits)}]"


def _one_seed(strata: Iterable[Sized]) -> bool:
    """True when no stratum (scenario) holds more than one run: the bootstrap has no seeds to resample."""
    return all(len(stratum) <= 1 for stratum in strata)


def _by_scenario(records: Iterable[EpisodeRecord]) -> dict[str, list[EpisodeRecord]]:
    groups: dict[str, list[EpisodeRecord]] = defaultdict(list)
    for record in records:
        groups[record.scenario_digest].append(record)
    return groups


def _fraction(count: int, total: int) -> str:
    return "—" if total == 0 else f"{count}/{total} ({100.0 * count / total:.0f} %)"


def _seed_ranges(seeds: Iterable[int]) -> str:
    """0, 1, 2, 5 -> "0–2, 5"."""
    ordered = sorted(set(int(s) for s in seeds))
    parts, start = [], None
    for i, seed in enumerate(ordered):
        if start is None:
            start = seed
        if i + 1 == len(ordered) or ordered[i + 1] != seed + 1:
            parts.append(str(start) if start == seed else f"{start}–{seed}")
            start = None
    return ", ".join(parts) or "—"


_SLUG = re.compile(r"[^a-z0-9]+")


def _slug(text: str, limit: int = 40) -> str:
    return _SLUG.sub("-", text.lower()).strip("-")[:limit].strip("-") or "x"


def _figure_name(prefix: str, *identity: object) -> str:
    """A safe, unique, stable file name: readable slug + hash of the full (untrusted) identity."""
    digest = hashlib.sha256("\x1f".join(str(part) for part in identity).encode("utf-8")).hexdigest()[:10]
    return f"{prefix}-{_slug(str(identity[-1]))}-{digest}.png"


def _section_id(prefix: str, text: str) -> str:
    """An HTML id / Markdown anchor from untrusted text: slug plus a short hash (unique, safe)."""
    return f"{prefix}-{_slug(text)}-{hashlib.sha256(text.encode('utf-8')).hexdigest()[:8]}"


def _sorted_records(records: Iterable[EpisodeRecord]) -> list[EpisodeRecord]:
    # The store's order (suite, scenario, controller, seed, fidelity, version, digest): a list made
    # by hand, or in another order, renders the same.
    return sorted(records, key=lambda r: (r.suite, r.scenario_name, r.controller, int(r.seed), r.fidelity,
                                          r.controller_version, r.scenario_digest))


# ------------------------------------------------------------------------------ the builder


@dataclass
class _Job:
    name: str
    label: str
    build: Callable[[], Figure]


@dataclass
class _Context:
    records: list[EpisodeRecord]
    labels: dict[an.ControllerId, str]
    privileged: set[an.ControllerId]
    roles: dict[str, str]
    scores: an.ScoreSet
    n_resamples: int
    jobs: list[_Job] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    colours: dict[an.ControllerId, tuple[str, object]] = field(default_factory=dict)  # (colour, line style)
    off_fidelity: set[tuple[an.ControllerId, str]] = field(default_factory=set)
    in_sample: set[int] = field(default_factory=set)  # indices of records flown on a training scenario
    trained: dict[an.ControllerId, frozenset[str]] = field(default_factory=dict)  # training digests
    copies: int = 0  # records dropped as copies of a deterministic flight

    def label(self, cid: an.ControllerId, mark: bool = True, fidelity: str | None = None) -> str:
        """The controller's label; † if privileged, ‡ if it flew ``fidelity`` without being trained for it."""
        text = self.labels[cid]
        text = f"{text} {PRIVILEGED_MARK}" if mark and cid in self.privileged else text
        if mark and fidelity is not None and (cid, fidelity) in self.off_fidelity:
            text = f"{text} {OFF_FIDELITY_MARK}"
        return text

    def figure(self, prefix: str, identity: Sequence[object], label: str, caption: str,
               build: Callable[[], Figure]) -> FigureRef:
        name = _figure_name(prefix, *identity)
        self.jobs.append(_Job(name, label, build))
        return FigureRef(f"{FIGURES_DIR}/{name}", caption)


SIXDOF = "sixdof"  # the paper's plant: listed first wherever fidelities are


def _fidelity_order(fidelity: str) -> tuple[int, str]:
    return (0 if fidelity == SIXDOF else 1, fidelity)


def _role_names(context: _Context) -> list[str]:
    return [context.roles[role] for role in paper.ROLES]


def _ordered_ids(context: _Context, records: Iterable[EpisodeRecord]) -> list[an.ControllerId]:
    return an.ordered_controllers((an.controller_id(r) for r in records), roles=_role_names(context))


def _why_no_score(context: _Context, indices: Sequence[int]) -> str:
    """Why none of these records (one controller, one fidelity) has an S: the reasons, counted."""
    records = context.records
    flown = [records[i] for i in indices if an.is_flown(records[i]) and math.isfinite(an.energy_gain(records[i]))]
    if not flown:
        return f"no flown episode ({len(indices)} controller errors or solver failures)"
    e_ref = an._reference_energies(records, an.REFERENCE_CONTROLLER)
    e_opt = an._reference_energies(records, an.OPTIMAL_CONTROLLER)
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


def _leaderboard_entry(context: _Context, fidelity: str, cid: an.ControllerId, indices: list[int],
                       regrets: dict[int, float], by_energy: bool) -> _Entry:
    records = context.records
    key = cid if fidelity == SIXDOF else (fidelity, *cid)  # the scores table's key: the same interval
    if by_energy:
        strata: dict[str, list[float]] = defaultdict(list)
        for i in indices:
            if an.is_flown(records[i]) and math.isfinite(an.energy_gain(records[i])):
                strata[records[i].scenario_digest].append(an.energy_gain(records[i]))
        values = [v for d in sorted(strata) for v in strata[d]]
        estimate = st.bootstrap_mean(values, st.keyed_rng("energy-all", *key), n_resamples=context.n_resamples)
    else:
        strata = _score_strata(context, indices)
        estimate = st.stratified_bootstrap_iqm([strata[d] for d in sorted(strata)],
                                               st.keyed_rng("score-all", *key), n_resamples=context.n_resamples)
    return _Entry(cid, estimate, strata, [regrets[i] for i in indices if i in regrets], indices)


def _leaderboard_rows(context: _Context, fidelity: str, entries: list[_Entry], by_energy: bool) -> list[tuple]:
    """Ranked competitors (competition ranking), then the privileged, the references, and those without a value."""
    ranked = [e for e in entries if e.estimate is not None and e.cid not in context.privileged
              and not an.is_reference(e.cid[0])]
    privileged = [e for e in entries if e.cid in context.privileged and not an.is_reference(e.cid[0])]
    references = [e for e in entries if an.is_reference(e.cid[0])]
    unscored = [e for e in entries if e.estimate is None and e not in privileged and e not in references]
    ranked.sort(key=lambda e: (-e.estimate.point, context.labels[e.cid], e.cid))  # type: ignore[union-attr]
    what = "ΔE" if by_energy else "S"

    def row(rank: str, entry: _Entry, note: str) -> tuple[Cell, ...]:
        one_seed = _one_seed(entry.strata.values())
        value = (f"{what} not defined" if entry.estimate is None
                 else _fmt_estimate(entry.estimate, 1 if by_energy else 2, one_seed=one_seed))
        notes = [note] if note else []
        in_sample = sum(i in context.in_sample for i in entry.indices)
        if in_sample:
            notes.append(f"{IN_SAMPLE_MARK} {in_sample} of {len(entry.indices)} runs on a scenario it was trained on")
        return (cell(rank, "num"), cell(_marked(context, entry.cid, fidelity, entry.indices)),
                cell(value, "num"),
                cell(f"{entry.estimate.n} / {len(entry.strata)}" if entry.estimate is not None else "—", "num"),
                cell(_mean_n(entry.regret), "num"),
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


def _entries(context: _Context, fidelity: str, ids: Sequence[an.ControllerId],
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


def _leaderboard_section(context: _Context) -> Section:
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
    for fidelity in sorted({r.fidelity for r in records}, key=_fidelity_order):
        ids = _ordered_ids(context, [r for r in records if r.fidelity == fidelity])
        by_energy = not any(i in context.scores.scores for cid in ids for i in by_group[(fidelity, cid)])
        populations = an.populations(ids)
        if populations:
            blocks.append(Paragraph(POPULATION_NOTE.format(", ".join(
                f"{base}@all: {', '.join(context.labels[m] for m in group)}" for base, group in populations.items())),
                lead=f"Populations ({fidelity}):"))
        suffix = "" if fidelity == SIXDOF else f"-{_slug(fidelity)}"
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


def _summary_row(context: _Context, suite: str, fidelity: str, cid: an.ControllerId, indices: list[int],
                 regrets: dict[int, float]) -> SummaryRow:
    records = context.records
    group = [records[i] for i in indices]
    flown = [r for r in group if an.is_flown(r)]
    # a 6-DOF group's key leaves the fidelity out: its resampling stream, and so its numbers, do not depend
    # on whether the store holds other fidelities
    key = (suite, *cid) if fidelity == SIXDOF else (suite, fidelity, *cid)
    energy = st.bootstrap_mean([an.energy_gain(r) for r in flown], st.keyed_rng("energy", *key),
                               n_resamples=context.n_resamples)
    raw = [v for v in (an.raw_energy_gain(r) for r in flown) if math.isfinite(v)]
    strata = _score_strata(context, indices)
    score = st.stratified_bootstrap_iqm([strata[d] for d in sorted(strata)], st.keyed_rng("score", *key),
                                        n_resamples=context.n_resamples)
    captured = [c for c in (an.metric(r, "captured") for r in flown) if math.isfinite(c)]
    decision = [d for d in (an.metric(r, "decision_time_ms") for r in group) if math.isfinite(d)]
    decision_max = [d for d in (an.metric(r, "decision_time_max_ms") for r in group) if math.isfinite(d)]
    return SummaryRow(
        suite, _marked(context, cid, fidelity, indices), fidelity, len(group), len(flown), energy,
        _one_seed(_by_scenario(flown).values()), float(np.mean(raw)) if raw else math.nan,
        tuple(regrets[i] for i in indices if i in regrets), score, _one_seed(strata.values()),
        (sum(c == 1.0 for c in captured), len(captured)),
        (sum(r.status != Status.TERMINATED for r in flown), len(flown)),
        (float(np.mean(decision)), float(np.max(decision_max))) if decision and decision_max else None,
        sum(r.status in FAILED_STATUSES for r in group),  # controller errors, timeouts, crashes
        sum(r.status == Status.SOLVER_FAILURE for r in group))


def _score_strata(context: _Context, indices: Iterable[int]) -> dict[str, list[float]]:
    """The S of these records by scenario digest (the strata of the stratified bootstrap)."""
    strata: dict[str, list[float]] = defaultdict(list)
    for i in indices:
        if i in context.scores.scores:
            strata[context.records[i].scenario_digest].append(context.scores.scores[i])
    return strata


def _marked(context: _Context, cid: an.ControllerId, fidelity: str, indices: Iterable[int]) -> str:
    """The label with † and ‡, and § where some of these runs flew a scenario the controller was trained on."""
    label = context.label(cid, fidelity=fidelity)
    return f"{label} {IN_SAMPLE_MARK}" if any(i in context.in_sample for i in indices) else label


def summary_rows(context: _Context) -> list[SummaryRow]:
    """Every suite x controller x fidelity, in the report's order."""
    records = context.records
    regrets = an.regrets(records)
    # fidelity is part of every group: a 6-DOF and a point-mass flight are different results
    by_group: dict[tuple[str, str, an.ControllerId], list[int]] = defaultdict(list)
    for index, record in enumerate(records):
        by_group[(record.suite, record.fidelity, an.controller_id(record))].append(index)
    rows = []
    for suite, fidelity in sorted({(r.suite, r.fidelity) for r in records},
                                  key=lambda pair: (pair[0], _fidelity_order(pair[1]))):
        group_records = [r for r in records if r.suite == suite and r.fidelity == fidelity]
        for cid in _ordered_ids(context, group_records):
            rows.append(_summary_row(context, suite, fidelity, cid, by_group[(suite, fidelity, cid)], regrets))
    return rows


def _mean_n(values: Sequence[float]) -> str:
    return _fmt(float(np.mean(values)), 1) + f" (n = {len(values)})" if values else "—"


def _summary_table(rows: Sequence[SummaryRow]) -> Table:
    cells = []
    for row in rows:
        cells.append((
            cell(row.suite), cell(row.label), cell(row.fidelity), cell(row.episodes, "num"), cell(row.flown, "num"),
            cell(_fmt_estimate(row.energy, one_seed=row.energy_one_seed), "num"),
            cell(_fmt(row.raw_mean, 1), "num"), cell(_mean_n(row.regret), "num"),
            cell(_fmt_estimate(row.score, 2, one_seed=row.score_one_seed)
                 + (f" (n = {row.score.n})" if row.score else ""), "num"),
            cell(_fraction(*row.captured), "num"), cell(_fraction(*row.survived), "num"),
            cell(f"{_fmt(row.decision[0], 2)} / {_fmt(row.decision[1], 2)}" if row.decision else "—", "num"),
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


def _summary_section(context: _Context) -> Section:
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


def _counting_notes(context: _Context) -> list[Paragraph]:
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


def _scores_section(context: _Context) -> Section:
    records = context.records
    Group = tuple[str, an.ControllerId]  # (fidelity, controller)
    per_group: dict[Group, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for index, score in context.scores.scores.items():
        record = records[index]
        per_group[(record.fidelity, an.controller_id(record))][record.scenario_digest].append(score)
    ordered = an.ordered_controllers((cid for _, cid in per_group), roles=_role_names(context))
    groups = sorted(per_group, key=lambda group: (_fidelity_order(group[0]), ordered.index(group[1])))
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
                     cell(_fmt_estimate(estimate, 2, one_seed=_one_seed(strata.values())), "num"),
                     cell(_fmt(float(np.mean(values)), 2), "num"),
                     cell(_fmt(float(np.min(values)), 2), "num"),
                     cell(_fmt(float(np.max(values)), 2), "num")))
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
        trace = fg.Trace(label, _any_record(records, cid), an.is_reference(cid[0]),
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
        f" [{_fmt(low, 1)}, {_fmt(high, 1)}]; {below} of {len(all_scores)} runs have S < {_fmt(low, 1)}"
        f" (below every τ shown) and {above} have S > {_fmt(high, 1)} (above every τ shown).",
        lambda: fg.profile_figure(curves, thresholds, bands)))
    return Section("scores", "Normalised score over all suites", blocks)


LEARNING_COLUMNS = ("episode", "last_step", "return_J_per_kg", "counted", "ma40")
_EPISODES_FILE = re.compile(r"seed_(\d+)_episodes\.csv")


def shipped_learning_curves() -> Path | None:
    """The shipped TD3 training logs (``baselines/policies/td3``) where the baselines are installed.

    Located with ``importlib.util.find_spec``, which imports nothing: the report reads the CSV files as
    data and depends on no code of ``baselines``. None where they are not installed.
    """
    import importlib.util

    try:
        spec = importlib.util.find_spec("baselines")
    except (ImportError, ValueError):
        return None
    for location in (spec.submodule_search_locations or []) if spec else []:
        folder = Path(location) / "policies" / "td3"
        if folder.is_dir():
            return folder
    return None


def read_learning_curves(folder: Path) -> tuple[list[fg.LearningCurve], list[str], str]:
    """The ``seed_<n>_episodes.csv`` files of ``folder`` (by seed), the problems met, and a digest of the
    files' bytes (the figure's name depends on what was read, not on where it lay)."""
    import csv

    curves, problems = [], []
    digest = hashlib.sha256()
    files = sorted((int(match.group(1)), path) for path in folder.glob("seed_*_episodes.csv")
                   if (match := _EPISODES_FILE.fullmatch(path.name)))
    for seed, path in files:
        data = path.read_bytes()
        digest.update(path.name.encode("utf-8") + b"\x1f" + data)
        rows = list(csv.DictReader(data.decode("utf-8", errors="replace").splitlines()))
        missing = [name for name in LEARNING_COLUMNS if not rows or name not in rows[0]]
        if missing:
            problems.append(f"learning curve {path.name}: no column {', '.join(missing)}" if rows
                            else f"learning curve {path.name}: no episodes")
            continue

        def number(text: str | None) -> float:
            try:
                return float(text) if text not in (None, "") else math.nan
            except ValueError:
                return math.nan

        steps = np.array([number(row["last_step"]) for row in rows])
        returns = np.array([number(row["return_J_per_kg"]) for row in rows])
        average = np.array([number(row["ma40"]) for row in rows])
        if not np.isfinite(steps).any():
            problems.append(f"learning curve {path.name}: no readable step numbers")
            continue
        curves.append(fg.LearningCurve(seed, steps, returns, average))
    return curves, problems, digest.hexdigest()


def _learning_section(context: _Context, learning_curves: str | Path | bool) -> Section | None:
    if learning_curves is False:
        return None
    if learning_curves is True:
        # the shipped logs are the TD3 actor's training: shown only where the records hold a controller of it
        if not context.trained:
            return None
        folder = shipped_learning_curves()
    else:
        folder = Path(learning_curves)
    if folder is None:
        return None  # the baselines are not installed: nothing shipped to show
    section = Section("learning", "Learning curves: the TD3 training seeds", [
        Paragraph("The training logs of the TD3 seeds (seed_<n>_episodes.csv, written by soarbench train"
                  " td3): every episode's return (J/kg, faint) against the environment steps at its end, and"
                  " the trainer's moving average over the last 40 counted episodes (bold), the quantity of its"
                  " stop rule. A return is the training environment's, not a benchmark score.")])
    curves, problems, digest = read_learning_curves(folder) if folder.is_dir() else ([], [], "")
    context.problems += problems
    if problems:
        section.blocks.append(Bullets(tuple(problems)))
    if not curves:
        section.blocks.append(Paragraph(f"no readable seed_<n>_episodes.csv in the folder {folder.name}.",
                                        lead="Missing:"))
        return section
    rows = []
    for curve in curves:
        finite = curve.moving_average[np.isfinite(curve.moving_average)]
        rows.append((cell(curve.seed, "num"), cell(len(curve.steps), "num"),
                     cell(_fmt(float(np.nanmax(curve.steps)), 0), "num"),
                     cell(_fmt(float(finite[-1]), 1) if finite.size else "—", "num"),
                     cell(_fmt(float(np.max(finite)), 1) if finite.size else "—", "num")))
    section.blocks.append(Table("learning-seeds", ("seed", "episodes", "environment steps",
                                                   "final moving average (J/kg)", "best moving average (J/kg)"),
                                tuple(rows), caption="One row per training seed, from its episodes file."))
    seeds = _seed_ranges(curve.seed for curve in curves)
    section.blocks.append(context.figure(
        "learning", ("learning", digest[:16]), "learning curves",
        f"TD3 learning curves, seeds {seeds}: episode return against environment steps; bold, the"
        " 40-episode moving average of the counted episodes.",
        lambda: fg.learning_curve_figure(f"TD3 training, seeds {seeds}", curves)))
    return section


def _any_record(records: Sequence[EpisodeRecord], cid: an.ControllerId) -> EpisodeRecord:
    return next(r for r in records if an.controller_id(r) == cid)


def _traces(context: _Context, records: Sequence[EpisodeRecord]) -> tuple[list[fg.Trace], list[int]]:
    """One trace per controller: its lowest seed with a trajectory; and the seeds drawn."""
    traces, seeds = [], []
    ids = _ordered_ids(context, records)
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


def _scenario_figure(context: _Context, suite: str, digest: str, records: Sequence[EpisodeRecord],
                     paper_figures: str = "") -> FigureRef | Paragraph:
    first = records[0]
    traces, seeds = _traces(context, records)
    where = f"{suite} / {first.scenario_name} / {first.fidelity}"
    if not traces:
        return Paragraph(f"{where}: no trajectories in the records, so no figure (build the report with"
                         " the trajectories loaded).", lead="No figure:")
    seed_text = f"seed {_seed_ranges(seeds)}"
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


def _paper_cell(result: paper.Outcome | None, airspeeds: bool) -> Cell:
    if result is None:
        return cell("—", "na")
    if result.n_flown == 0:
        return cell(f"no flown episode ({result.n_failed} failed)", "warn")
    parts = [f"ΔE {_fmt(result.mean_energy)} J/kg"]
    if airspeeds:
        parts.append(f"V peak {_fmt(result.peak_airspeed)}, end {_fmt(result.final_airspeed)} m/s")
    else:
        parts.append(f"captured {result.n_captured}/{result.n_flown}")
        turns = [f"{result.cw} cw" if result.cw else "", f"{result.ccw} ccw" if result.ccw else ""]
        if any(turns):
            parts.append(", ".join(t for t in turns if t))
    if result.n_failed:
        parts.append(f"{result.n_failed} failed")
    return cell("; ".join(parts), "warn" if result.n_failed else "")


def _paper_section(context: _Context) -> Section:
    section = Section("paper", "The paper's Tables 2–6", [
        Paragraph("The source paper (Aerospace 10(10):895, 2023) lost the J/kg numbers of its tables in text"
                  " extraction; its qualitative findings survive (docs/spec.md section 1). Each table below"
                  " shows soarbench's numbers per scenario and controller (mean over the seeds) next to that"
                  " finding and a verdict computed by the stated rule."),
        Paragraph("a controller succeeds on a scenario when more than half of its flown seeds are captured"
                  " and gain energy; it gains energy when its mean energy gain is > 0 J/kg. A verdict is"
                  " \"n/a\" when a controller it needs is missing or flew nothing, and \"—\" where the paper"
                  " states nothing for that scenario.", lead="Rules:"),
    ])
    overview = []
    # only the paper suites the records hold: a table of a suite never flown says nothing (fidelity "")
    for table in [t for t in paper.paper_tables(context.records, context.roles) if t.fidelity]:
        finding = table.finding
        # the sixdof (the paper's plant) table keeps the plain id; another fidelity's gets a suffix
        suffix = "" if table.fidelity in (SIXDOF, "") else f"-{_slug(table.fidelity)}"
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
                                caption=f"Table {finding.number} ({finding.suite}, {fidelity_text}): energy gain"
                                        " (J/kg) and outcome per scenario, mean over seeds."))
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
            blocks.append(_scenario_figure(context, finding.suite, row.scenario_digest, scenario_records,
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


def _population_section(context: _Context) -> Section | None:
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


def _other_suites_section(context: _Context) -> Section | None:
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
        digests = sorted({(r.scenario_name, r.scenario_digest, _fidelity_order(r.fidelity)) for r in suite_records})
        for _name, digest, (_, fidelity) in digests:
            scenario_records = [r for r in suite_records if r.scenario_digest == digest and r.fidelity == fidelity]
            blocks.append(_scenario_figure(context, suite, digest, scenario_records))
        section.children.append(Section(_section_id("suite", suite), suite, blocks))
    return section


def _observation_ranges(records: Sequence[EpisodeRecord]) -> tuple[np.ndarray, np.ndarray]:
    """The (tau, w) grid of the policy maps: the range the flights observed, else a default."""
    taus, ws = [], []
    for record in records:
        tau, w = an.column(record, "tau"), an.column(record, "w")
        if tau is not None:
            taus.append(tau[np.isfinite(tau)])
        if w is not None:
            ws.append(w[np.isfinite(w)])
    tau_all = np.concatenate(taus) if taus else np.empty(0)
    w_all = np.concatenate(ws) if ws else np.empty(0)
    # 99.5th percentile: a single gust-driven spike should not squash the map [C]
    tau_limit = float(np.percentile(np.abs(tau_all), 99.5)) if tau_all.size else 50.0
    tau_limit = max(1.0, math.ceil(tau_limit))
    w_low = min(-1.0, math.floor(float(np.min(w_all)))) if w_all.size else -2.0
    w_high = max(1.0, math.ceil(float(np.max(w_all)))) if w_all.size else 8.0
    return np.linspace(-tau_limit, tau_limit, 61), np.linspace(w_low, w_high, 41)


def _policy_section(context: _Context, load_controllers: bool | Iterable[str]) -> Section:
    section = Section("policy-maps", "Policy maps over the observation (τ, w)", [
        Paragraph("For every controller of the results that declares itself a function of the paper's"
                  " observation [τ, w] (it has policy_map(tau, w) -> (theta, phi)): its commanded pitch θ and"
                  " roll φ over the observed range of τ and w, as the paper's Figures 7 and 13. Only registered"
                  " controllers (entry points) are loaded: a results file is data, and a module:attr name read"
                  " from it is never imported unless asked for (soarbench report --load-controllers).")])
    if load_controllers is False:
        section.blocks.append(Paragraph("controllers were not loaded (load_controllers=False).",
                                        lead="Skipped:"))
        return section
    from soarbench.controllers import make_controller

    tau, w = _observation_ranges(context.records)
    not_maps, failed = [], []
    # the optimal-control references are records, not controllers: nothing to load
    # the training seeds' agents: the selected one's map stands for them
    members = {cid[0] for cid in an.population_members({an.controller_id(r) for r in context.records})}
    names = sorted({r.controller for r in context.records if not an.is_reference(r.controller)} - members,
                   key=lambda name: an.controller_sort_key(name, _role_names(context)))
    if load_controllers is True:
        # a name read from the store is data: only what is installed under the registry's names is loaded
        from soarbench.controllers import available_controllers

        registered = available_controllers()
        unregistered = [name for name in names if name not in registered]
        names = [name for name in names if name in registered]
        if unregistered:
            section.blocks.append(Paragraph(", ".join(unregistered),
                                            lead="Not loaded (not registered; --load-controllers loads them):"))
    else:
        chosen = set(load_controllers)
        skipped = [name for name in names if name not in chosen]
        names = [name for name in names if name in chosen]
        if skipped:
            section.blocks.append(Paragraph(", ".join(skipped), lead="Not loaded (not selected):"))
    for name in names:
        try:
            controller = make_controller(name)
        except Exception as error:  # a plug-in that no longer loads: say so, go on
            first_line = str(error).splitlines()[0] if str(error) else ""
            failed.append(f"{name}: {type(error).__name__}: {first_line}")
            continue
        if not callable(getattr(controller, "policy_map", None)):
            not_maps.append(name)
            continue
        try:
            theta, phi = fg.evaluate_policy_map(controller, tau, w)
        except ValueError as error:
            failed.append(f"{name}: {error}")
            continue
        versions = sorted({r.controller_version for r in context.records if r.controller == name})
        loaded = str(getattr(controller, "version", "0"))
        caption = (f"{name} (loaded version {loaded}): commanded θ and φ (deg) over τ in"
                   f" [{_fmt(tau[0], 0)}, {_fmt(tau[-1], 0)}] and w in [{_fmt(w[0], 0)}, {_fmt(w[-1], 0)}]"
                   " m/s.")
        if loaded not in versions:
            caption += (f" The records hold version(s) {', '.join(versions)}: the map may differ from what"
                        " flew.")
            context.problems.append(f"policy map of {name}: loaded version {loaded}, records hold"
                                    f" {', '.join(versions)}")
        section.blocks.append(context.figure(
            "policy", (name,), f"policy map {name}", caption,
            functools.partial(fg.policy_map_figure, name, tau, w, theta, phi)))
    if not_maps:
        section.blocks.append(Paragraph(", ".join(not_maps),
                                        lead="Not a function of [τ, w] (no policy_map):"))
    if failed:
        section.blocks.append(Paragraph("these controllers could not be loaded or mapped, so they have no"
                                        " map:", lead="Skipped:"))
        section.blocks.append(Bullets(tuple(failed)))
        context.problems += [f"policy map skipped: {line}" for line in failed]
    return section


def _problems_section(context: _Context) -> Section:
    records = context.records
    errors = [r for r in records if r.status in FAILED_STATUSES]
    failures = [r for r in records if r.status == Status.SOLVER_FAILURE]
    lines = []
    for record in errors:  # controller_error, timeout, controller_crashed, infrastructure_error
        lines.append(f"{record.status.replace('_', ' ')}: {record.suite} / {record.scenario_name} /"
                     f" {record.controller} / {record.fidelity} / seed {record.seed}:"
                     f" {record.message or 'no message'}")
    for record in failures:
        lines.append(f"solver failure: {record.suite} / {record.scenario_name} / {record.controller} /"
                     f" {record.fidelity} / seed {record.seed}: {record.message or 'no message'}")
    for cid, fidelity in sorted(context.off_fidelity, key=lambda item: (_fidelity_order(item[1]), item[0])):
        count = sum(1 for r in records if an.controller_id(r) == cid and r.fidelity == fidelity
                    and r.off_training_fidelity)
        lines.append(f"off training fidelity: {context.labels[cid]} flew {count} episodes on {fidelity}, a"
                     f" fidelity it was not trained for (marked {OFF_FIDELITY_MARK})")
    lines += [f"missing reference: {line}" for line in context.scores.missing]
    lines += [f"reference beaten: {line}" for line in context.scores.beats]
    lines += context.problems
    no_trajectory = sum(1 for r in records if not r.trajectory)
    if no_trajectory:
        lines.append(f"{no_trajectory} of {len(records)} records carry no trajectory: their figures, turn"
                     " directions and airspeeds are missing")
    blocks: list = []
    if not records:
        blocks.append(Paragraph("The results hold no episode.", lead="Empty:"))
    if not lines:
        blocks.append(Paragraph("Nothing: every episode flew, both references are present everywhere."))
    else:
        shown = lines[:MAX_LISTED]
        if len(lines) > MAX_LISTED:
            shown.append(f"... and {len(lines) - MAX_LISTED} more")
        blocks.append(Paragraph(f"{len(errors)} controller errors, {len(failures)} solver failures,"
                                f" {len(context.scores.missing)} missing-reference groups,"
                                f" {len(context.scores.beats)} beaten references.", lead="Counts:"))
        blocks.append(Bullets(tuple(shown)))
    return Section("missing", "Missing or failed", blocks)


def _package_version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _provenance_section(context: _Context, n_resamples: int) -> Section:
    records = context.records
    commits = sorted({r.git_commit for r in records if r.git_commit})
    versions = sorted({r.soarbench_version for r in records if r.soarbench_version})
    fidelities = sorted({r.fidelity for r in records})
    packages = Table("packages", ("package", "version"),
                     tuple((cell(name), cell(_package_version(name))) for name in PACKAGES),
                     caption="The rendering environment (importlib.metadata).")
    controllers = []
    for cid in _ordered_ids(context, records):
        group = [r for r in records if an.controller_id(r) == cid]
        flown_on = ", ".join(sorted({r.fidelity for r in group}, key=_fidelity_order))
        controllers.append((cell(cid[0]), cell(cid[1]), cell("yes" if cid in context.privileged else "no"),
                            cell(flown_on), cell(len(group), "num")))
    scenarios = []
    seen = set()
    for record in records:
        key = (record.suite, record.scenario_name, record.scenario_digest, record.fidelity)
        if key in seen:
            continue
        seen.add(key)
        seeds = {r.seed for r in records if (r.suite, r.scenario_name, r.scenario_digest, r.fidelity) == key}
        scenarios.append((cell(record.suite), cell(record.scenario_name), cell(record.scenario_digest),
                          cell(record.fidelity), cell(_seed_ranges(seeds))))
    blocks: list[Block] = [
        Bullets((
            f"soarbench rendering this report: {soarbench.__version__}",
            "soarbench versions in the records: " + (", ".join(versions) or "none recorded"),
            "git commits in the records: " + (", ".join(commits) or "none recorded"),
            "fidelities: " + (", ".join(fidelities) or "—"),
            f"episodes: {len(records)}",
            # optimal.shipped.USER_SUPPLIED (the core imports no plug-in): references from a user's --shipped FILE
            "references from a user-supplied references file (re-flown, not the package's pinned file): "
            + str(sum("user-supplied references file" in (r.message or "") for r in records)) + " records",
            f"statistics: percentile bootstrap, {n_resamples} resamples, 95 % intervals; numpy Generator"
            f" seeded from {st.BASE_SEED} and a CRC-32 of each cell's key, so every cell is reproducible on"
            " its own",
        )),
        packages,
        Table("controllers", ("controller", "version", "privileged", "fidelities", "episodes"),
              tuple(controllers)),
        Table("scenarios", ("suite", "scenario", "digest", "fidelity", "seeds"), tuple(scenarios),
              caption="Scenario digests (Scenario.digest(): a hash of everything that changes the flight)."),
    ]
    return Section("provenance", "Provenance", blocks)


def _context(records: Sequence[EpisodeRecord], roles: dict[str, str] | None, n_resamples: int) -> _Context:
    # copies of a deterministic flight count once (lowest seed first in the store's order)
    ordered, copies = an.distinct_flights(_sorted_records(records))
    context = _Context(
        records=ordered, labels=an.controller_labels(ordered), privileged=an.privileged_ids(ordered),
        roles=dict(paper.default_roles(ordered), **(roles or {})), scores=an.normalised_scores(ordered),
        n_resamples=n_resamples, copies=copies,
    )
    context.off_fidelity = {(an.controller_id(r), r.fidelity) for r in ordered if r.off_training_fidelity}
    context.trained = training_digests(ordered)
    context.in_sample = {i for i, r in enumerate(ordered) if in_sample(r, context.trained)}
    return context


def in_sample(record: EpisodeRecord, trained: dict[an.ControllerId, frozenset[str]]) -> bool | None:
    """Whether ``record`` flew a scenario its controller was trained or selected on: its ``in_sample``
    metric where the controller declared its training scenarios when it flew, else what ``trained``
    (:func:`training_digests`) knows; None when neither tells."""
    flown = record.metrics.get("in_sample", math.nan)
    if math.isfinite(flown):
        return flown == 1.0
    digests = trained.get(an.controller_id(record))
    return None if digests is None else record.scenario_digest in digests


def _manifest_digests(folder: Path | None) -> dict[str, frozenset[str]]:
    """Weights version (sha256, first 12 hex: TD3Controller.version) -> training scenario digests, from the
    shipped TD3 manifests (``*.json``), read as data; a file that is not one is skipped."""
    import json

    out: dict[str, frozenset[str]] = {}
    for path in sorted(folder.glob("*.json")) if folder is not None else ():
        try:
            manifest = json.loads(path.read_text(encoding="utf-8"))
            training = manifest.get("training") or {}
            digests = [training.get("scenario_digest"), *(training.get("training_scenario_digests") or ()),
                       *(manifest.get("training_scenario_digests") or ())]
            version = str(manifest["weights_sha256"])[:12]
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            continue
        out[version] = frozenset(d for d in digests if isinstance(d, str))
    return out


@functools.cache
def _training_scenario_digest() -> str:
    from soarbench.env import training_scenario

    return training_scenario().digest()


def training_digests(records: Iterable[EpisodeRecord]) -> dict[an.ControllerId, frozenset[str]]:
    """The scenario digests each trained controller of ``records`` was trained on (what the records tell).

    The records carry no training scenario, so this knows the shipped TD3 actor only: a controller named
    as one of :data:`SHIPPED_TD3`, or whose version is a shipped TD3 manifest's weights hash, was trained
    on ``soarbench.env.training_scenario()`` (its digest today) and the scenarios its manifest names; the
    selected agent (the unsuffixed names) also on the flights it was selected on (``chosen.json``).
    """
    by_version = _manifest_digests(shipped_learning_curves())
    out = {}
    for cid in sorted({an.controller_id(r) for r in records}):
        digests = set(by_version.get(cid[1], ()))
        if cid[0] in SHIPPED_TD3 or cid[1] in by_version:
            digests.add(_training_scenario_digest())
            if cid[0] in SHIPPED_TD3:  # the selected agent was chosen on these flights: in-sample for it too
                digests |= _selection_digests(shipped_learning_curves())
            out[cid] = frozenset(digests)
    return out


@functools.cache
def _selection_digests(folder: Path | None) -> frozenset[str]:
    """The scenarios the shipped ``chosen`` TD3 agent was selected on (its manifest's ``selection_suite``)."""
    import json

    from soarbench.suites import SuiteError, load_suite

    try:
        # no folder: None / ... raises TypeError, caught below (no selection known)
        chosen = json.loads((folder / "chosen.json").read_text(  # type: ignore[operator]
            encoding="utf-8")).get("chosen") or {}
        suite = load_suite(str(chosen["selection_suite"]))
    except (OSError, ValueError, KeyError, TypeError, AttributeError, SuiteError):
        return frozenset()
    return frozenset(scenario.digest() for scenario in suite.scenarios)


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
                      cell(_fmt_estimate(row.score, 2, one_seed=row.score_one_seed), "num"),
                      cell(_fmt(row.energy.point if row.energy else math.nan, 1), "num"),
                      cell(_fmt(float(np.mean(row.regret)), 1) if row.regret else "—", "num")))
    return Table("summary-brief", BRIEF_HEADER, tuple(cells))


def summary(records: Sequence[EpisodeRecord], n_resamples: int = st.DEFAULT_RESAMPLES) -> Summary:
    """The report's summary of ``records`` and the scores it rests on: what ``soarbench results`` prints.

    One summary, computed once: the terminal and the report show the same numbers.
    """
    context = _context(records, None, n_resamples)
    rows = summary_rows(context)
    notes = tuple(f"{p.lead} {p.text}" for p in _counting_notes(context))
    return Summary(_summary_table(rows), _brief_table(rows), context.scores, notes)


def write_report(records: Sequence[EpisodeRecord], out_dir: str | Path, title: str = DEFAULT_TITLE, *,
                 roles: dict[str, str] | None = None, progress: Progress | None = None,
                 n_resamples: int = st.DEFAULT_RESAMPLES,
                 load_controllers: bool | Iterable[str] = True,
                 learning_curves: str | Path | bool = True) -> ReportFiles:
    """Write the comparison report of ``records`` into ``out_dir``.

    Args:
        records: the episodes (any order; with trajectories for the figures, turn directions and
            airspeeds). Controller errors, solver failures and missing references are reported, not fatal.
        out_dir: folder for ``index.html``, ``report.md`` and ``figures/*.png`` (created if missing;
            files of the same names are overwritten, other files are left alone).
        title: the page title (plain text; escaped).
        roles: the paper's controller roles (``td3``, ``optimised-td3``, ``fixed-attitude``) -> the
            controller names in the results, where they differ.
        progress: called as ``progress(done, total, label)`` after each figure.
        n_resamples: bootstrap resamples per interval (2000 by default).
        load_controllers: load the controllers (``make_controller``) to draw policy maps: True for
            the registered ones (entry points) among the records, never a ``module:attr`` name read
            from them (a results file is data); False for none; or the names to load, which the
            caller chose (loading runs the plug-ins' code, and a learned policy may take seconds).
        learning_curves: the folder of the TD3 seeds' ``seed_<n>_episodes.csv`` training logs to draw;
            True for the shipped ones (``baselines/policies/td3``, where installed), False for none.

    Returns:
        :class:`ReportFiles`: the paths written and the "missing or failed" lines.
    """
    out = Path(out_dir)
    context = _context(records, roles, n_resamples)
    ordered = context.records
    ids = _ordered_ids(context, ordered)
    plain = [cid for cid in ids
             if cid[0] != an.REFERENCE_CONTROLLER and not an.is_reference(cid[0])]
    context.colours = {cid: fg.controller_style(i) for i, cid in enumerate(plain)}
    sections = [_summary_section(context), _scores_section(context)]
    learning = _learning_section(context, learning_curves)
    if learning is not None:
        sections.append(learning)
    # a user's own suites only: the paper's tables would all be empty, so they are left out
    paper_suites = {finding.suite for finding in paper.PAPER_FINDINGS.values()}
    if any(record.suite in paper_suites for record in ordered):
        sections.append(_paper_section(context))
    other = _other_suites_section(context)
    if other is not None:
        sections.append(other)
    sections.append(_policy_section(context, load_controllers))
    sections.insert(1, _problems_section(context))
    sections.append(_provenance_section(context, n_resamples))
    sections.insert(0, _leaderboard_section(context))

    figures_dir = out / FIGURES_DIR
    figures_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for done, job in enumerate(context.jobs, start=1):
        path = figures_dir / job.name
        fg.draw(job.build, path)
        written.append(path)
        if progress is not None:
            progress(done, len(context.jobs), job.label)
    index_html = out / "index.html"
    report_md = out / "report.md"
    # newline="\n": the same bytes on every platform
    index_html.write_text(render_html(title, sections), encoding="utf-8", newline="\n")
    report_md.write_text(render_markdown(title, sections), encoding="utf-8", newline="\n")
    missing = next(s for s in sections if s.id == "missing")
    lines = tuple(item for block in missing.blocks if isinstance(block, Bullets) for item in block.items)
    return ReportFiles(index_html.resolve(), report_md.resolve(), tuple(p.resolve() for p in written), lines)


def build_report(results_path: str | Path, out_dir: str | Path, title: str = DEFAULT_TITLE, *,
                 progress: Progress | None = None, **options) -> ReportFiles:
    """Read every record (with trajectories) of the results store at ``results_path`` and write the report.

    The store is opened read-only, so rendering never changes it. Raises ``ValueError`` (one line)
    when ``results_path`` is not a readable soarbench store. ``options`` go to :func:`write_report`.
    """
    from soarbench.harness.store import ResultStore

    with ResultStore(results_path, readonly=True) as store:
        records = store.records(with_trajectories=True)
    return write_report(records, out_dir, title, progress=progress, **options)

"""The analysis context every section of the report reads: the records in the store's order, the
controllers' labels and marks, the scores, and the figures queued to be drawn."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from soarbench.harness.records import EpisodeRecord
from soarbench.report import analysis as an
from soarbench.report import paper
from soarbench.report.document import FigureRef
from soarbench.report.formatting import figure_name
from soarbench.report.training import in_sample, training_digests

if TYPE_CHECKING:
    from matplotlib.figure import Figure

PRIVILEGED_MARK = "†"
OFF_FIDELITY_MARK = "‡"  # flown on a fidelity the controller was not trained for
IN_SAMPLE_MARK = "§"  # some runs flew a scenario the controller was trained on
IN_SAMPLE_TEXT = (f"{IN_SAMPLE_MARK} in-sample: some of these runs flew a scenario the controller was trained on"
                  " (its training scenario's digest), so they measure the fit, not the generalisation")
FIGURES_DIR = "figures"
SIXDOF = "sixdof"  # the paper's plant: listed first wherever fidelities are


def _sorted_records(records: Iterable[EpisodeRecord]) -> list[EpisodeRecord]:
    # The store's order (suite, scenario, controller, seed, fidelity, version, digest): a list made
    # by hand, or in another order, renders the same.
    return sorted(records, key=lambda r: (r.suite, r.scenario_name, r.controller, int(r.seed), r.fidelity,
                                          r.controller_version, r.scenario_digest))


@dataclass
class _Job:
    name: str
    label: str
    build: Callable[[], Figure]


@dataclass
class Context:
    """What every section reads (the records in the store's order, labels, marks, scores) and adds to
    (the figures to draw, the problems to list)."""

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
        name = figure_name(prefix, *identity)
        self.jobs.append(_Job(name, label, build))
        return FigureRef(f"{FIGURES_DIR}/{name}", caption)


def fidelity_order(fidelity: str) -> tuple[int, str]:
    """Sort key of a fidelity: sixdof first, then by name."""
    return (0 if fidelity == SIXDOF else 1, fidelity)


def role_names(context: Context) -> list[str]:
    """The controller names that play the paper's roles (paper.ROLES order) in these records."""
    return [context.roles[role] for role in paper.ROLES]


def ordered_ids(context: Context, records: Iterable[EpisodeRecord]) -> list[an.ControllerId]:
    """The controllers of ``records`` in the report's order: the paper's roles, the rest, the references."""
    return an.ordered_controllers((an.controller_id(r) for r in records), roles=role_names(context))


def score_strata(context: Context, indices: Iterable[int]) -> dict[str, list[float]]:
    """The S of these records by scenario digest (the strata of the stratified bootstrap)."""
    strata: dict[str, list[float]] = defaultdict(list)
    for i in indices:
        if i in context.scores.scores:
            strata[context.records[i].scenario_digest].append(context.scores.scores[i])
    return strata


def marked(context: Context, cid: an.ControllerId, fidelity: str, indices: Iterable[int]) -> str:
    """The label with † and ‡, and § where some of these runs flew a scenario the controller was trained on."""
    label = context.label(cid, fidelity=fidelity)
    return f"{label} {IN_SAMPLE_MARK}" if any(i in context.in_sample for i in indices) else label


def any_record(records: Sequence[EpisodeRecord], cid: an.ControllerId) -> EpisodeRecord:
    """The first of ``records`` flown by ``cid``."""
    return next(r for r in records if an.controller_id(r) == cid)


def make_context(records: Sequence[EpisodeRecord], roles: dict[str, str] | None, n_resamples: int) -> Context:
    """The context of ``records``: ``roles`` over the paper's default roles, ``n_resamples`` per interval."""
    # copies of a deterministic flight count once (lowest seed first in the store's order)
    ordered, copies = an.distinct_flights(_sorted_records(records))
    context = Context(
        records=ordered, labels=an.controller_labels(ordered), privileged=an.privileged_ids(ordered),
        roles=dict(paper.default_roles(ordered), **(roles or {})), scores=an.normalised_scores(ordered),
        n_resamples=n_resamples, copies=copies,
    )
    context.off_fidelity = {(an.controller_id(r), r.fidelity) for r in ordered if r.off_training_fidelity}
    context.trained = training_digests(ordered)
    context.in_sample = {i for i, r in enumerate(ordered) if in_sample(r, context.trained)}
    return context

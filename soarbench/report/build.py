"""Assemble the comparison report from records and write it: ``index.html``, ``report.md``, figures.

:func:`write_report` takes a list of :class:`EpisodeRecord` (from the store, or made by hand) and
does not touch the store; :func:`build_report` is the thin wrapper that reads a results store.

Determinism: the same records (in any order) give byte-identical files. Records are sorted by the
store's report order first; every table, figure and list has a fixed order; bootstrap generators
are seeded per cell (:func:`soarbench.report.stats.keyed_rng`); PNGs carry no metadata text; no
timestamp is written (the package versions are those of the rendering environment).

The sections are built in their own modules, each from the shared
:class:`soarbench.report.context.Context`; this module orders them and writes the files.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from soarbench.harness.records import EpisodeRecord
from soarbench.report import analysis as an
from soarbench.report import figures as fg
from soarbench.report import paper
from soarbench.report import stats as st
from soarbench.report.ceilings import ceilings_section
from soarbench.report.context import (
    FIGURES_DIR,
    IN_SAMPLE_MARK,
    OFF_FIDELITY_MARK,
    PRIVILEGED_MARK,
    make_context,
    ordered_ids,
)
from soarbench.report.document import Bullets, render_html, render_markdown
from soarbench.report.leaderboard import leaderboard_section, scores_section
from soarbench.report.learning import learning_section, read_learning_curves
from soarbench.report.paper_sections import paper_section
from soarbench.report.policy_maps import policy_section
from soarbench.report.provenance import problems_section, provenance_section
from soarbench.report.summary import Summary, summary, summary_section
from soarbench.report.training import in_sample, shipped_learning_curves, training_digests
from soarbench.report.trajectories import other_suites_section

# the names callers import from here (the CLI, the tests), wherever they are defined now
__all__ = ["DEFAULT_TITLE", "IN_SAMPLE_MARK", "OFF_FIDELITY_MARK", "PRIVILEGED_MARK", "Progress", "ReportFiles",
           "Summary", "build_report", "in_sample", "read_learning_curves", "shipped_learning_curves", "summary",
           "training_digests", "write_report"]

DEFAULT_TITLE = "soarbench comparison report"
Progress = Callable[[int, int, str], None]  # (done, total, what) after each figure


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote (absolute paths) and the lines of its "missing" section."""

    index_html: Path
    report_md: Path
    figures: tuple[Path, ...]
    problems: tuple[str, ...]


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
    context = make_context(records, roles, n_resamples)
    ordered = context.records
    ids = ordered_ids(context, ordered)
    plain = [cid for cid in ids
             if cid[0] != an.REFERENCE_CONTROLLER and not an.is_reference(cid[0])]
    context.colours = {cid: fg.controller_style(i) for i, cid in enumerate(plain)}
    sections = [summary_section(context), scores_section(context)]
    ceilings = ceilings_section(context)
    if ceilings is not None:
        sections.append(ceilings)
    learning = learning_section(context, learning_curves)
    if learning is not None:
        sections.append(learning)
    # a user's own suites only: the paper's tables would all be empty, so they are left out
    paper_suites = {finding.suite for finding in paper.PAPER_FINDINGS.values()}
    if any(record.suite in paper_suites for record in ordered):
        sections.append(paper_section(context))
    other = other_suites_section(context)
    if other is not None:
        sections.append(other)
    sections.append(policy_section(context, load_controllers))
    sections.insert(1, problems_section(context))
    sections.append(provenance_section(context, n_resamples))
    sections.insert(0, leaderboard_section(context))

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

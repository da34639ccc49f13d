"""The comparison report: tables, figures, HTML and Markdown, and IGC export of single flights.

* :func:`write_report` — records -> ``index.html`` + ``report.md`` + ``figures/`` (offline, deterministic);
* :func:`build_report` — the same from a results store (read-only);
* :func:`export_igc` — one episode as an IGC file for soaring flight viewers.

The statistics (bootstrap intervals, IQM, stratified bootstrap, performance profiles) live in
:mod:`soarbench.report.stats`; the paper's Tables 2-6 and their reproduction rules in
:mod:`soarbench.report.paper`.
"""

from soarbench.report.build import DEFAULT_TITLE, ReportFiles, build_report, write_report
from soarbench.report.igc import export_igc
from soarbench.report.paper import PAPER_FINDINGS

__all__ = ["DEFAULT_TITLE", "PAPER_FINDINGS", "ReportFiles", "build_report", "export_igc", "write_report"]

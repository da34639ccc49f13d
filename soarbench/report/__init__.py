"""The comparison report: tables, figures, HTML and Markdown, and IGC export of single flights.

* :func:`write_report` — records -> ``index.html`` + ``report.md`` + ``figures/`` (offline, deterministic);
* :func:`build_report` — the same from a results store (read-only);
* :func:`export_igc` — one episode as an IGC file for soaring flight viewers.

The statistics (bootstrap intervals, IQM, stratified bootstrap, performance profiles) live in
:mod:`soarbench.report.stats`; the paper's Tables 2-6 and their reproduction rules in
:mod:`soarbench.report.paper`.
"""

from __future__ import annotations

import importlib
from typing import Any

# each name loads its module on first use: the summary table of ``soarbench results`` needs neither matplotlib
# nor jinja2 (soarbench[report]), the figures and pages do
_HOME = {"DEFAULT_TITLE": "build", "ReportFiles": "build", "build_report": "build", "write_report": "build",
         "export_igc": "igc", "PAPER_FINDINGS": "paper"}

__all__ = ["DEFAULT_TITLE", "PAPER_FINDINGS", "ReportFiles", "build_report", "export_igc", "write_report"]


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        raise AttributeError(f"module 'soarbench.report' has no attribute {name!r}")
    return getattr(importlib.import_module(f"soarbench.report.{_HOME[name]}"), name)

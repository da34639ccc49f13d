"""A results file is data; nothing read from it is imported or run.

A store whose controller names are ``sys:exit`` and ``os:abort`` gets a complete report: importing a
store's names would exit without an index.html, or die of SIGABRT.
"""

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from soarbench.harness.store import ResultStore
from tests.report import fixtures as fx

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_report_never_imports_a_controller_name_read_from_the_store(tmp_path):
    scene = fx.scenario("t2-start", (fx.BellThermal(),))
    records = fx._standard("paper-t2", scene, {"td3": ("circle", 1.0)})
    hostile = [dataclasses.replace(r, controller=name) for r in records if r.controller == "td3"
               for name in ("sys:exit", "os:abort", "os:fork")]
    store_path = tmp_path / "results.sqlite"
    with ResultStore(store_path) as store:
        store.write(records + hostile)
    out = tmp_path / "out"
    report = subprocess.run([sys.executable, "-m", "soarbench.cli", "report", str(store_path), "--out", str(out)],
                            capture_output=True, text=True, cwd=REPO, timeout=600)
    assert report.returncode == 0, report.stderr[-2000:]
    index = (out / "index.html").read_text()
    assert "Not loaded (not registered" in index and "os:abort" in index

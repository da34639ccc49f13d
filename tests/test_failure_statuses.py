"""The failure statuses (timeout, controller_crashed, infrastructure_error) are counted and
listed wherever controller errors are (soarbench results, the report's 'Missing or failed')."""

import dataclasses
import re
import subprocess
import sys
from pathlib import Path

from soarbench.harness.store import ResultStore
from soarbench.report import write_report
from tests.report import fixtures as fx

REPO = Path(__file__).resolve().parents[1]
NEW = ("timeout", "controller_crashed", "infrastructure_error")


def _records():
    scene = fx.scenario("t2-start", (fx.BellThermal(),))
    records = fx._standard("paper-t2", scene, {"td3": ("circle", 1.0)}, seeds=(0, 1, 2, 3))
    td3 = [r for r in records if r.controller == "td3"]
    failed = [dataclasses.replace(r, status=status, message=f"{status} here", trajectory={})
              for r, status in zip(td3[1:], NEW, strict=True)]
    return [r for r in records if r not in td3[1:]] + failed


def test_the_report_lists_every_failed_status(tmp_path):
    files = write_report(_records(), tmp_path, load_controllers=False)
    for status in NEW:
        assert any(f"{status} here" in line for line in files.problems), files.problems


def test_results_counts_every_failed_status_as_an_error(tmp_path):
    path = tmp_path / "r.sqlite"
    with ResultStore(path) as store:
        store.write(_records())
    out = subprocess.run([sys.executable, "-m", "soarbench.cli", "results", str(path), "--wide"],
                         capture_output=True, text=True, cwd=REPO, timeout=600)  # --wide: the errors column
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    header = [cell.strip() for cell in re.split("[│┃]", next(line for line in lines if "controller errors" in line))]
    row = [cell.strip() for cell in re.split("[│┃]", next(line for line in lines if " td3 " in line))]
    assert row[header.index("controller errors")] == "3", (header, row)

"""An optional package that is missing is one line naming it and exit 2, never a traceback (ray: in
tests/harness/test_controller_identity.py)."""

from __future__ import annotations

import subprocess
import sys

import pytest

HIDDEN = "import sys; sys.modules[{name!r}] = None; sys.argv = ['soarbench'] + sys.argv[1:];" \
         " from soarbench.cli import main; main()"


def without(name: str, *args: str, cwd) -> subprocess.CompletedProcess:
    """``soarbench ARGS`` in a process where importing ``name`` fails, as when it is not installed."""
    return subprocess.run([sys.executable, "-c", HIDDEN.format(name=name), *args], capture_output=True, text=True,
                          cwd=cwd, timeout=600)


@pytest.mark.slow
def test_parquet_export_without_pyarrow_is_one_line_exit_2(tmp_path):
    flown = subprocess.run([sys.executable, "-m", "soarbench.cli", "run", "--suite", "paper-t5", "--controller",
                            "wings-level", "--results", "r", "--fidelity", "pointmass"], cwd=tmp_path,
                           capture_output=True, text=True, timeout=600)
    assert flown.returncode == 0, flown.stderr
    result = without("pyarrow", "export", "r", "--out", "r.parquet", "--format", "parquet", cwd=tmp_path)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2 and len(lines) == 1 and "pyarrow" in lines[0], result.stderr
    assert not (tmp_path / "r.parquet").exists()

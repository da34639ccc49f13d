"""Clean ends through the installed ``soarbench`` command.

SIGTERM is one line and exit 130 (``run`` and ``optimal``); a full disk (here RLIMIT_FSIZE) is one line, exit 1,
and the store keeps every record written before; a 5000-character path is one line, exit 2; ``--out`` refuses an
option-like name; ``--max-seeds`` has an upper bound.
"""

from __future__ import annotations

import resource
import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import pytest

from soarbench.harness.store import ResultStore
from tests.harness.test_store_checks import TINY_SUITE, one_line_refusal, soarbench
from tests.test_readme import installed_soarbench

SLOW_SUITE = Path(__file__).with_name("slow_suite.toml")  # 2 x 20 flights of 100 s


def _long_suite(folder: Path) -> Path:
    """60 flights of 400 s each: long enough (tens of seconds) to be stopped in the middle."""
    text = TINY_SUITE.split("[[scenario]]")[0].replace("horizon = 8", "horizon = 400").replace('"tiny"', '"long"')
    text += "".join(f'[[scenario]]\nname = "s{i:02d}"\nx = {-90.0 + i}\n\n' for i in range(60))
    path = folder / "long.toml"
    path.write_text(text)
    return path


def _terminate_after(command: list[str], started: Path, cwd: Path) -> tuple[int, str, str]:
    """Run ``command``, send SIGTERM a second after the file ``started`` exists (its store: the work began)."""
    out, err = cwd / "stdout", cwd / "stderr"
    with open(out, "w") as stdout, open(err, "w") as stderr:
        process = subprocess.Popen(command, stdout=stdout, stderr=stderr, cwd=cwd, text=True)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and process.poll() is None and not started.exists():
            time.sleep(0.1)
        time.sleep(1.0)
        assert process.poll() is None, "the command ended before it could be stopped"
        process.send_signal(signal.SIGTERM)
        process.wait(timeout=120)
    return process.returncode, out.read_text(), err.read_text()


def _assert_interrupted(code: int, stdout: str, stderr: str) -> None:
    assert code == 130, (code, stdout[-2000:], stderr[-2000:])
    assert "Traceback" not in stdout + stderr, stderr[-3000:]
    last = stderr.strip().splitlines()[-1]
    assert last.startswith("error: interrupted (SIGTERM)"), stderr[-2000:]


@pytest.mark.slow
def test_sigterm_to_run_is_one_line_and_exit_130(tmp_path):
    store = tmp_path / "store.sqlite"
    code, stdout, stderr = _terminate_after(
        [installed_soarbench(), "run", "--suite", str(_long_suite(tmp_path)), "--controller",
         "wings-level,fixed-attitude", "--results", str(store)], store, tmp_path)
    _assert_interrupted(code, stdout, stderr)
    with ResultStore(store, readonly=True) as reader:  # what it stored is whole
        assert reader.verify() == []


def test_sigterm_to_optimal_is_one_line_and_exit_130(tmp_path):
    suite = tmp_path / "tiny.toml"
    suite.write_text(TINY_SUITE)
    # nothing shipped for this suite: it generates, compiles and solves an interface NLP (minutes), stopped early
    code, stdout, stderr = _terminate_after(
        [installed_soarbench(), "optimal", "--suite", str(suite), "--reference", "optimal-interface",
         "--shipped", "none", "--starts", "1", "--results", str(tmp_path / "refs.sqlite")], tmp_path / "refs.sqlite",
        tmp_path)
    _assert_interrupted(code, stdout, stderr)


def _limit_file_size(limit: int):
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return apply


def _checksums(path: Path) -> dict[tuple, str]:
    """Each row's key -> its checksum (which covers all of its content, the trajectory included)."""
    with sqlite3.connect(path) as conn:
        rows = conn.execute("SELECT scenario_digest, controller, controller_version, seed, fidelity, suite, checksum"
                            " FROM episodes").fetchall()
    conn.close()
    return {tuple(row[:-1]): row[-1] for row in rows}


@pytest.mark.slow
def test_a_full_disk_is_one_line_exit_1_and_loses_nothing(tmp_path):
    store = tmp_path / "store.sqlite"
    first = soarbench("run", "--suite", str(SLOW_SUITE), "--controller", "wings-level", "--results", str(store))
    assert first.returncode == 0, first.stderr
    before = _checksums(store)
    size = store.stat().st_size
    # room for the store as it is and a little WAL: the next episodes' rows no longer fit
    result = subprocess.run([installed_soarbench(), "run", "--suite", str(SLOW_SUITE), "--controller",
                             "fixed-attitude", "--results", str(store)], capture_output=True, text=True, timeout=600,
                            preexec_fn=_limit_file_size(size + 48 * 1024))
    assert result.returncode == 1, (result.returncode, result.stdout[-2000:], result.stderr[-3000:])
    assert "Traceback" not in result.stdout + result.stderr, result.stderr[-3000:]
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "cannot write" in errors[0], result.stderr[-2000:]
    with ResultStore(store) as reader:
        assert reader.verify() == []
    after = _checksums(store)
    assert all(after.get(key) == checksum for key, checksum in before.items())  # nothing lost, nothing changed
    assert len(after) < 2 * len(before)  # it did stop short


@pytest.mark.slow
def test_a_5000_character_path_is_one_line_exit_2(tmp_path):
    long = str(tmp_path / ("o" * 5000))
    store = tmp_path / "store.sqlite"
    suite = tmp_path / "tiny.toml"
    suite.write_text(TINY_SUITE)
    assert soarbench("run", "--suite", str(suite), "--controller", "wings-level", "--results",
                     str(store)).returncode == 0
    one_line_refusal(soarbench("report", str(store), "--out", long), "File name too long")
    one_line_refusal(soarbench("report", long, "--out", str(tmp_path / "r")), "File name too long")
    one_line_refusal(soarbench("export", str(store), "--out", long + ".csv"), "File name too long")


@pytest.mark.slow
@pytest.mark.parametrize("out", ["--help", "-x"])
def test_report_out_refuses_an_option_like_name(tmp_path, out):
    store = tmp_path / "store.sqlite"
    with sqlite3.connect(store):
        pass
    store.unlink()
    suite = tmp_path / "tiny.toml"
    suite.write_text(TINY_SUITE)
    assert soarbench("run", "--suite", str(suite), "--controller", "wings-level", "--results",
                     str(store)).returncode == 0
    one_line_refusal(soarbench("report", str(store), f"--out={out}", cwd=tmp_path), "--out", "starts with '-'")
    assert not (tmp_path / out).exists()


@pytest.mark.parametrize("seeds", ["1000000000000000000000", "10001", "0"])
def test_max_seeds_is_bounded(tmp_path, seeds):
    result = soarbench("optimal", "--suite", "paper-t2", "--max-seeds", seeds, "--results",
                       str(tmp_path / "refs.sqlite"))
    one_line_refusal(result, "--max-seeds must be in [1, 10000]")
    assert not (tmp_path / "refs.sqlite").exists()

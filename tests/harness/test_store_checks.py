"""The results store checks itself, through the installed ``soarbench`` command.

Each row carries a checksum of its content (blob included), verified by every read (``results``, ``report``,
``run``'s reuse); unknown schema objects and status values are refused in one line; only a path with no file is
made a new store; a read-only command creates nothing; a version 1 store is upgraded once.
"""

from __future__ import annotations

import shutil
import sqlite3
import subprocess
from pathlib import Path

import pytest

from soarbench.harness.store import ResultStore, row_checksum
from tests.test_readme import installed_soarbench

TINY_SUITE = """
[suite]
name = "tiny"
description = "three short flights"

[suite.defaults]
horizon = 8
y = -50.0

[[suite.defaults.air]]
kind = "bell_thermal"
w_max = 6.0
radius = 50.0

[[scenario]]
name = "a"
x = -70.0

[[scenario]]
name = "b"
x = -60.0

[[scenario]]
name = "c"
x = -50.0
"""
CONTROLLERS = "wings-level,fixed-attitude"


def soarbench(*args: str, cwd: Path | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([installed_soarbench(), *args], capture_output=True, text=True, timeout=timeout, cwd=cwd)


def one_line_refusal(result: subprocess.CompletedProcess, *words: str) -> None:
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), result.stderr
    assert "Traceback" not in result.stderr
    for word in words:
        assert word in lines[0], lines[0]


@pytest.fixture(scope="module")
def flown(tmp_path_factory) -> tuple[Path, Path]:
    """(suite file, a store of its 6 episodes flown by ``soarbench run``)."""
    folder = tmp_path_factory.mktemp("flown")
    suite = folder / "tiny.toml"
    suite.write_text(TINY_SUITE)
    store = folder / "store.sqlite"
    result = soarbench("run", "--suite", str(suite), "--controller", CONTROLLERS, "--results", str(store))
    assert result.returncode == 0, result.stderr
    return suite, store


@pytest.fixture
def store_copy(flown, tmp_path) -> Path:
    copy = tmp_path / "copy.sqlite"
    with sqlite3.connect(flown[1]) as source, sqlite3.connect(copy) as target:
        source.backup(target)  # the WAL's content too
    source.close()
    target.close()
    return copy


def _rows(path: Path) -> int:
    with sqlite3.connect(path) as conn:
        count = conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
    conn.close()
    return count


def _every_reader_refuses(flown, path: Path, tmp_path: Path, *words: str) -> None:
    suite, _ = flown
    before = path.read_bytes()
    one_line_refusal(soarbench("results", str(path)), *words)
    one_line_refusal(soarbench("report", str(path), "--out", str(tmp_path / "report")), *words)
    one_line_refusal(soarbench("run", "--suite", str(suite), "--controller", CONTROLLERS, "--results", str(path)),
                     *words)
    assert path.read_bytes() == before  # run wrote nothing into it


@pytest.mark.slow
def test_a_bit_flipped_inside_a_trajectory_blob_is_refused_by_every_reader(flown, store_copy, tmp_path):
    with sqlite3.connect(store_copy) as conn:
        episode_id, data = conn.execute("SELECT episode_id, data FROM trajectories ORDER BY episode_id").fetchone()
        flipped = bytearray(data)
        flipped[len(flipped) // 2] ^= 0x01
        conn.execute("UPDATE trajectories SET data = ? WHERE episode_id = ?", (bytes(flipped), episode_id))
    conn.close()
    _every_reader_refuses(flown, store_copy, tmp_path, f"episode row {episode_id}", "checksum")


@pytest.mark.slow
def test_an_edited_metric_is_refused(flown, store_copy, tmp_path):
    with sqlite3.connect(store_copy) as conn:
        conn.execute("UPDATE episodes SET metrics_json = replace(metrics_json, '\"captured\":0.0', '\"captured\":1.0')"
                     " WHERE id = 2")
        conn.execute("UPDATE episodes SET metrics_json = metrics_json || ' ' WHERE id = 3")
    conn.close()
    _every_reader_refuses(flown, store_copy, tmp_path, "checksum")


@pytest.mark.slow
def test_an_unknown_status_is_refused_even_with_a_matching_checksum(flown, store_copy, tmp_path):
    with ResultStore(store_copy) as store:
        conn = store._conn
        row = conn.execute("SELECT e.scenario_digest, e.controller, e.controller_version, e.seed, e.fidelity,"
                           " e.suite, e.scenario_name, e.scenario_json, e.privileged, 'pwned', e.end_reason,"
                           " e.message, e.metrics_json, e.soarbench_version, e.git_commit, e.created_at, e.id,"
                           " t.columns_json, t.n_rows, t.encoding, t.data FROM episodes e JOIN trajectories t"
                           " ON t.episode_id = e.id WHERE e.id = 1").fetchone()
        conn.execute("UPDATE episodes SET status = 'pwned', checksum = ? WHERE id = 1",
                     (row_checksum(row[:16], row[-4:]),))
    _every_reader_refuses(flown, store_copy, tmp_path, "status 'pwned'")


@pytest.mark.parametrize("planted", [
    "CREATE TRIGGER wipe AFTER INSERT ON episodes BEGIN UPDATE episodes SET metrics_json = '{}'; END",
    "CREATE VIEW summary AS SELECT controller FROM episodes",
    "CREATE TABLE extra (x)",
], ids=["trigger", "view", "table"])
@pytest.mark.slow
def test_unknown_schema_objects_are_refused_and_a_trigger_never_runs(flown, store_copy, tmp_path, planted):
    with sqlite3.connect(store_copy) as conn:
        conn.execute(planted)
    conn.close()
    _every_reader_refuses(flown, store_copy, tmp_path, "unknown schema object")
    with sqlite3.connect(store_copy) as conn:
        assert conn.execute("SELECT COUNT(*) FROM episodes WHERE metrics_json = '{}'").fetchone()[0] == 0
    conn.close()


@pytest.mark.slow
def test_an_empty_file_is_refused_not_taken_as_a_new_store(flown, tmp_path):
    suite, _ = flown
    empty = tmp_path / "empty.sqlite"
    empty.write_bytes(b"")
    one_line_refusal(soarbench("results", str(empty)), "empty (0-byte) file")
    one_line_refusal(soarbench("run", "--suite", str(suite), "--controller", "wings-level", "--results", str(empty)),
                     "empty (0-byte) file")
    assert empty.read_bytes() == b""


@pytest.mark.slow
def test_read_only_commands_create_nothing(tmp_path):
    folder = tmp_path / "nothing-here"
    folder.mkdir()
    for command in (("results", str(folder)), ("results", str(folder / "x.sqlite")),
                    ("export", str(folder), "--out", str(tmp_path / "out.csv"))):
        one_line_refusal(soarbench(*command), "does not exist")
    assert list(folder.iterdir()) == [] and not (tmp_path / "out.csv").exists()


@pytest.mark.slow
def test_a_5000_character_store_path_is_one_line(tmp_path):
    long = str(tmp_path / ("d" * 5000))
    for command in (("results", long), ("run", "--suite", "paper-t2", "--controller", "wings-level",
                                        "--results", long)):
        one_line_refusal(soarbench(*command), "File name too long")


@pytest.mark.slow
def test_a_version_1_store_is_refused_read_only_and_upgraded_once_by_results(flown, store_copy, tmp_path):
    with sqlite3.connect(store_copy) as conn:  # as soarbench wrote it before checksums
        conn.execute("ALTER TABLE episodes DROP COLUMN checksum")
        conn.execute("DROP TABLE leases")
        conn.execute("UPDATE meta SET value = '1' WHERE key = 'schema_version'")
    conn.close()
    one_line_refusal(soarbench("report", str(store_copy), "--out", str(tmp_path / "report")),
                     "schema version 1", f"soarbench results {store_copy}")
    upgraded = soarbench("results", str(store_copy))
    assert upgraded.returncode == 0, upgraded.stderr
    with ResultStore(store_copy, readonly=True) as store:
        assert len(store.records(with_trajectories=True)) == 6 and store.verify() == []
    # and the upgraded rows are checked like any other
    with sqlite3.connect(store_copy) as conn:
        conn.execute("UPDATE episodes SET seed = 7 WHERE id = 1")
    conn.close()
    one_line_refusal(soarbench("results", str(store_copy)), "episode row 1", "checksum")


@pytest.mark.slow
def test_an_intact_store_is_reused_by_run(flown, store_copy):
    suite, _ = flown
    again = soarbench("run", "--suite", str(suite), "--controller", CONTROLLERS, "--results", str(store_copy))
    assert again.returncode == 0, again.stderr
    assert "0 episodes flown, 6 reused" in again.stdout and _rows(store_copy) == 6


def test_a_copy_keeps_working(flown, tmp_path):
    """The fixture's store itself is whole (so a refusal above is the damage's, not the copy's)."""
    copy = tmp_path / "plain.sqlite"
    shutil.copy(flown[1], copy)
    for suffix in ("-wal", "-shm"):
        if Path(str(flown[1]) + suffix).exists():
            shutil.copy(str(flown[1]) + suffix, str(copy) + suffix)
    assert soarbench("results", str(copy)).returncode == 0

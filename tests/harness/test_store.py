"""The results store: round trips, resume, concurrent writers, SIGKILL mid-write, refusals.

Records are built here by hand (only ``soarbench.harness.records`` is imported besides the store), so
these tests do not depend on the simulator.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import pickle
import signal
import sqlite3
import time
from pathlib import Path

import numpy as np
import pytest

from soarbench.harness.records import EpisodeRecord, Status
from soarbench.harness.store import DEFAULT_FILENAME, ResultStore, resolve_store_path

SPAWN = multiprocessing.get_context("spawn")
CHILD_TIMEOUT_S = 60.0


# ------------------------------------------------------------------------------------ fixtures


def make_record(index: int, *, n_samples: int = 60, suite: str = "paper", controller: str | None = None,
                fidelity: str | None = None) -> EpisodeRecord:
    """A plausible episode: a glider circling in a bell thermal, with index-dependent numbers."""
    rng = np.random.default_rng(index)
    controller = controller or ("centring" if index % 3 else "ppo")
    fidelity = fidelity or ("6dof" if index % 2 else "3dof")
    t = np.arange(n_samples, dtype=np.float64)  # s, 1 s apart
    altitude = 400.0 + np.cumsum(rng.normal(0.3, 0.8, n_samples))  # m
    airspeed = 14.0 + rng.normal(0.0, 0.5, n_samples)  # m/s
    bank = rng.uniform(-0.6, 0.6, n_samples)  # rad
    energy = 9.80665 * altitude + 0.5 * airspeed**2  # J/kg
    status, end_reason, message = Status.OK, None, None
    if index % 5 == 3:
        status, end_reason = Status.TERMINATED, "altitude_floor"
    elif index % 7 == 6:
        status, message = Status.CONTROLLER_ERROR, f"act() raised ValueError: bank {index} out of range"
    metrics = {"energy_gain": float(energy[-1] - energy[0]), "mean_climb": float(rng.normal(0.5, 0.2)),
               "time_in_thermal": float(n_samples - index % 4)}
    if index % 4 == 0:  # not every episode reports every metric: exports must leave the cell empty
        metrics["centring_error"] = float(rng.uniform(0.0, 30.0))
    return EpisodeRecord(
        suite=suite,
        scenario_name=f"bell-{index % 4}",
        scenario_digest=f"{(index % 4) * 7919 + 12345:016x}",
        scenario={"name": f"bell-{index % 4}", "air": {"model": "bell", "w_core": 2.5 + index % 4,
                                                        "radius": 60.0}, "horizon": n_samples,
                  "start": [0.0, -80.0, 400.0], "note": "unicode ok: \u00b0 \u2192"},
        controller=controller,
        controller_version="1.0.0" if controller != "ppo" else "sha256:9f2c",
        privileged=controller == "mpc",
        seed=index,
        fidelity=fidelity,
        status=status,
        end_reason=end_reason,
        message=message,
        metrics=metrics,
        trajectory={"t": t.tolist(), "altitude": altitude.tolist(), "airspeed": airspeed.tolist(),
                    "bank": bank.tolist(), "energy": energy.tolist()},
        soarbench_version="0.1.0",
        git_commit="0123456789abcdef0123456789abcdef01234567",
    )


def report_order(records: list[EpisodeRecord]) -> list[EpisodeRecord]:
    return sorted(records, key=lambda r: (r.suite, r.scenario_name, r.controller, r.seed, r.fidelity,
                                          r.controller_version, r.scenario_digest))


def without_trajectory(record: EpisodeRecord) -> EpisodeRecord:
    return dataclasses.replace(record, trajectory={})


def column_bytes(trajectory: dict[str, list[float]]) -> dict[str, bytes]:
    return {name: np.asarray(values, dtype="<f8").tobytes() for name, values in trajectory.items()}


def row_count(path: Path) -> int:
    with sqlite3.connect(path) as conn:
        return conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]


@pytest.fixture()
def store_path(tmp_path: Path) -> Path:
    return tmp_path / "runs" / "results.sqlite"


# ------------------------------------------------------------------------------ round trip


def test_round_trip_gives_equal_records_and_bit_identical_trajectories(store_path: Path) -> None:
    records = [make_record(i) for i in range(12)]
    with ResultStore(store_path) as store:
        assert store.write(reversed(records)) == 12  # order of writing must not matter
    with ResultStore(store_path) as store:  # a fresh open reads what was committed
        assert store.records(with_trajectories=True) == report_order(records)
        assert store.records() == [without_trajectory(r) for r in report_order(records)]
        for record in records:
            assert store.has(record.key) and record.key in store
            assert column_bytes(store.trajectory(record.key)) == column_bytes(record.trajectory)
        assert store.keys() == {r.key for r in records}
        assert len(store) == 12


def test_special_floats_survive_bit_for_bit(store_path: Path) -> None:
    special = [0.0, -0.0, float("inf"), -float("inf"), float("nan"), 5e-324, 1.7976931348623157e308,
               0.1 + 0.2, -1e-300]
    payload_nan = np.frombuffer(np.uint64(0x7FF8_0000_DEAD_BEEF).tobytes(), dtype="<f8")[0]
    record = dataclasses.replace(make_record(1), trajectory={"t": list(range(10)),
                                                             "w": [*special, float(payload_nan)]},
                                 metrics={"nan_metric": float("nan"), "neg_zero": -0.0, "big": 1e308})
    with ResultStore(store_path) as store:
        store.write([record])
        stored = store.trajectory(record.key)
        [read] = store.records()
    assert column_bytes(stored) == column_bytes(record.trajectory)
    assert np.isnan(read.metrics["nan_metric"])
    assert str(read.metrics["neg_zero"]) == "-0.0" and read.metrics["big"] == 1e308


def test_filters_and_empty_trajectory(store_path: Path) -> None:
    records = [make_record(i, suite="paper" if i < 6 else "smoke") for i in range(10)]
    crashed = dataclasses.replace(make_record(99), trajectory={}, status=Status.CONTROLLER_ERROR,
                                  message="raised before the first step")
    with ResultStore(store_path) as store:
        store.write([*records, crashed])
        assert store.records(suite="smoke") == [without_trajectory(r) for r in report_order(records[6:])]
        ppo = [r for r in [*records, crashed] if r.controller == "ppo" and r.suite == "paper"]
        assert crashed in ppo and len(ppo) == 3
        assert store.records(suite="paper", controller="ppo", with_trajectories=True) == report_order(ppo)
        assert store.trajectory(crashed.key) == {}
        with pytest.raises(KeyError):
            store.trajectory(dataclasses.replace(crashed, seed=12345).key)


def test_trajectories_are_stored_compactly(store_path: Path) -> None:
    # Smooth 1 s samples: byte-plane shuffling + zlib should beat raw float64 clearly.
    t = np.arange(600.0)
    record = dataclasses.replace(make_record(0), trajectory={
        "t": t.tolist(), "altitude": (400.0 + 0.8 * t).tolist(), "bank": np.full(600, 0.5).tolist()})
    with ResultStore(store_path) as store:
        store.write([record])
    with sqlite3.connect(store_path) as conn:
        [(blob,)] = conn.execute("SELECT data FROM trajectories").fetchall()
    assert len(blob) < 0.5 * 3 * 600 * 8


# ------------------------------------------------------------------------------- resume


def test_rerun_writes_nothing_and_leaves_no_duplicates(store_path: Path) -> None:
    records = [make_record(i) for i in range(10)]
    with ResultStore(store_path) as store:
        assert store.write(records[:6]) == 6
        assert store.write(records[:6]) == 0
        # half old, half new, one new key twice in the batch: only the new ones count, once each
        assert store.write([*records[3:], records[8]]) == 4
        assert store.write([]) == 0
    with ResultStore(store_path) as store:
        assert store.write(records) == 0
        assert len(store) == 10 and store.keys() == {r.key for r in records}
    assert row_count(store_path) == 10


def test_rerun_with_changed_version_is_a_new_key(store_path: Path) -> None:
    record = make_record(2)
    retrained = dataclasses.replace(record, controller_version="sha256:other-weights")
    with ResultStore(store_path) as store:
        assert store.write([record]) == 1
        assert store.write([retrained]) == 1
        assert store.keys() == {record.key, retrained.key}


@pytest.mark.parametrize("change, field_name", [
    ({"trajectory": {"t": [0.0, 1.0], "altitude": [400.0]}}, "equal lengths"),
    ({"metrics": {"energy_gain": "lots"}}, "energy_gain"),
    ({"status": "exploded"}, "status"),
    ({"seed": 2**64}, "seed"),
    ({"controller": ""}, "controller"),
])
def test_bad_record_rejects_the_whole_batch(store_path: Path, change: dict, field_name: str) -> None:
    good = [make_record(i) for i in range(3)]
    bad = dataclasses.replace(make_record(7), **change)
    with ResultStore(store_path) as store:
        with pytest.raises(ValueError, match=field_name):
            store.write([*good, bad])
        assert len(store) == 0
        assert store.write(good) == 3


# ---------------------------------------------------------------------------- concurrency


def _write_in_lockstep(store: ResultStore, indices: list[int], batch: int, barrier, counts) -> None:
    """Child process: write ``indices`` in batches, meeting the other writer before every batch."""
    written = 0
    for start in range(0, len(indices), batch):
        barrier.wait(timeout=CHILD_TIMEOUT_S)
        written += store.write(make_record(i) for i in indices[start:start + batch])
    counts.put(written)
    store.close()


def test_two_processes_writing_interleaved_batches_end_with_the_union(store_path: Path) -> None:
    first, second = list(range(0, 60)), list(range(30, 90))  # 30 keys written by both
    with ResultStore(store_path) as store:
        barrier, counts = SPAWN.Barrier(2), SPAWN.Queue()
        # The store itself is handed over: pickled, it reopens its file in the child.
        workers = [SPAWN.Process(target=_write_in_lockstep, args=(store, indices, 3, barrier, counts))
                   for indices in (first, second)]
        for worker in workers:
            worker.start()
        for worker in workers:
            worker.join(CHILD_TIMEOUT_S)
        assert [worker.exitcode for worker in workers] == [0, 0]
        union = {make_record(i).key for i in set(first) | set(second)}
        assert store.keys() == union
        # Each key was newly written by exactly one of the two processes.
        assert counts.get(timeout=5) + counts.get(timeout=5) == len(union) == 90
        assert store.verify() == []
    assert row_count(store_path) == 90


def _create_and_write(path: str, indices: list[int], barrier, counts) -> None:
    """Child process: open a store that does not exist yet, at the same moment as the other child."""
    barrier.wait(timeout=CHILD_TIMEOUT_S)
    with ResultStore(path) as store:
        counts.put(store.write(make_record(i) for i in indices))


def test_two_processes_creating_one_new_store_at_once(tmp_path: Path) -> None:
    path = tmp_path / "fresh" / "results.sqlite"
    barrier, counts = SPAWN.Barrier(2), SPAWN.Queue()
    workers = [SPAWN.Process(target=_create_and_write, args=(str(path), indices, barrier, counts))
               for indices in (list(range(0, 8)), list(range(4, 12)))]
    for worker in workers:
        worker.start()
    for worker in workers:
        worker.join(CHILD_TIMEOUT_S)
    assert [worker.exitcode for worker in workers] == [0, 0]
    assert counts.get(timeout=5) + counts.get(timeout=5) == 12
    with ResultStore(path) as store:
        assert store.keys() == {make_record(i).key for i in range(12)} and store.verify() == []
    with sqlite3.connect(path) as conn:
        assert conn.execute("SELECT COUNT(*) FROM meta").fetchone()[0] == 2  # one schema, made once
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    conn.close()


def _write_forever(path: str, total: int, batch: int, started) -> None:
    """Child process: write ``total`` records in small batches until killed."""
    with ResultStore(path) as store:
        for start in range(0, total, batch):
            store.write(make_record(i, n_samples=120) for i in range(start, start + batch))
            started.set()


def _hang_inside_a_transaction(path: str, inside) -> None:
    """Child process: commit one batch, then stop dead in the middle of the second one's inserts."""
    original = ResultStore._insert_row
    inserted = 0

    def insert_then_hang(conn, episode_row, trajectory_row):
        nonlocal inserted
        written = original(conn, episode_row, trajectory_row)
        inserted += 1
        if inserted == 8:  # 5 committed + 3 inside the open transaction
            inside.set()
            time.sleep(CHILD_TIMEOUT_S)
        return written

    ResultStore._insert_row = staticmethod(insert_then_hang)
    with ResultStore(path) as store:
        store.write(make_record(i) for i in range(5))
        store.write(make_record(i) for i in range(5, 10))


def _assert_complete_and_resumable(store_path: Path, total: int, n_samples: int = 60) -> int:
    expected = {r.key: r for r in (make_record(i, n_samples=n_samples) for i in range(total))}
    with ResultStore(store_path) as store:
        assert store.verify() == []
        stored = store.records(with_trajectories=True)
        for record in stored:  # every stored row is whole: metrics, scenario and trajectory
            assert record == expected[record.key]
        assert store.write(expected.values()) == total - len(stored)
        assert store.keys() == set(expected)
    assert row_count(store_path) == total
    return len(stored)


@pytest.mark.slow
def test_sigkill_during_a_write_loop_leaves_a_consistent_resumable_store(store_path: Path) -> None:
    total = 3000
    started = SPAWN.Event()
    ResultStore(store_path).close()  # create it, so the parent can watch rows arrive
    writer = SPAWN.Process(target=_write_forever, args=(str(store_path), total, 4, started))
    writer.start()
    try:
        assert started.wait(CHILD_TIMEOUT_S), "the writer never committed a batch"
        with ResultStore(store_path, readonly=True) as watcher:  # a reader beside the writer
            deadline = time.monotonic() + CHILD_TIMEOUT_S
            while len(watcher) < 40 and time.monotonic() < deadline:
                time.sleep(0.005)
    finally:
        os.kill(writer.pid, signal.SIGKILL)
        writer.join(CHILD_TIMEOUT_S)
    assert writer.exitcode == -signal.SIGKILL
    stored = _assert_complete_and_resumable(store_path, total, n_samples=120)
    assert 40 <= stored < total, "the kill must land while the writer still had batches to go"


@pytest.mark.slow
def test_sigkill_inside_an_open_transaction_rolls_it_back(store_path: Path) -> None:
    inside = SPAWN.Event()
    writer = SPAWN.Process(target=_hang_inside_a_transaction, args=(str(store_path), inside))
    writer.start()
    try:
        assert inside.wait(CHILD_TIMEOUT_S), "the writer never reached the middle of its second batch"
    finally:
        os.kill(writer.pid, signal.SIGKILL)
        writer.join(CHILD_TIMEOUT_S)
    assert writer.exitcode == -signal.SIGKILL
    # Exactly the committed batch survives; the three rows of the open transaction are gone.
    assert _assert_complete_and_resumable(store_path, 10) == 5


class _InterruptAfter:
    """A connection that runs each statement, then raises KeyboardInterrupt after the named one."""

    def __init__(self, conn: sqlite3.Connection, statement: str) -> None:
        self._conn, self._statement = conn, statement

    def execute(self, sql: str, *args):
        result = self._conn.execute(sql, *args)
        if sql.startswith(self._statement):
            raise KeyboardInterrupt
        return result

    def __getattr__(self, name: str):
        return getattr(self._conn, name)


@pytest.mark.parametrize("statement, stored", [("COMMIT", 1), ("INSERT INTO episodes", 0)])
def test_an_interrupt_during_a_write_stays_an_interrupt(store_path: Path, monkeypatch, statement: str,
                                                        stored: int) -> None:
    # SIGTERM turns into KeyboardInterrupt wherever the main thread is; landing just after COMMIT
    # (nothing left to roll back) it must not become an sqlite error, which would end the CLI with 1.
    with ResultStore(store_path) as store:
        real = store._connection()
        monkeypatch.setattr(store, "_connection", lambda: _InterruptAfter(real, statement))
        with pytest.raises(KeyboardInterrupt):
            store.write([make_record(0)])
        monkeypatch.undo()
        assert len(store) == stored
        assert store.write([make_record(0)]) == 1 - stored  # the store is still usable


# ----------------------------------------------------------------------- paths and refusals


def test_results_path_resolution(tmp_path: Path) -> None:
    existing = tmp_path / "existing.d"
    existing.mkdir()
    assert resolve_store_path(existing) == existing / DEFAULT_FILENAME
    assert resolve_store_path(tmp_path / "paper") == tmp_path / "paper" / DEFAULT_FILENAME
    assert resolve_store_path(tmp_path / "paper.sqlite") == tmp_path / "paper.sqlite"
    with ResultStore(tmp_path / "new" / "run") as store:  # a missing directory is created
        assert store.path == tmp_path / "new" / "run" / DEFAULT_FILENAME
        store.write([make_record(0)])
    with ResultStore(tmp_path / "new" / "run") as store:
        assert len(store) == 1


def _assert_one_line_naming(error: pytest.ExceptionInfo[ValueError], path: Path, *words: str) -> None:
    message = str(error.value)
    assert "\n" not in message
    assert str(path) in message
    for word in words:
        assert word in message


def test_unknown_schema_version_is_refused(store_path: Path) -> None:
    with ResultStore(store_path) as store:
        store.write([make_record(0)])
    with sqlite3.connect(store_path) as conn:
        conn.execute("UPDATE meta SET value = '999' WHERE key = 'schema_version'")
    conn.close()
    with pytest.raises(ValueError) as error:
        ResultStore(store_path)
    _assert_one_line_naming(error, store_path, "schema version", "999")


def test_a_file_that_is_not_a_store_is_refused_and_untouched(tmp_path: Path) -> None:
    text_file = tmp_path / "notes.sqlite"
    text_file.write_text("flight log, not a database\n" * 50)
    foreign = tmp_path / "other.db"
    with sqlite3.connect(foreign) as conn:
        conn.execute("CREATE TABLE flights (id INTEGER, pilot TEXT)")
        conn.execute("INSERT INTO flights VALUES (1, 'Lilienthal')")
    conn.close()
    for path in (text_file, foreign):
        before = path.read_bytes()
        with pytest.raises(ValueError) as error:
            ResultStore(path)
        _assert_one_line_naming(error, path, "not a soarbench results store")
        assert path.read_bytes() == before
        with pytest.raises(ValueError):
            ResultStore(path, readonly=True)
        assert path.read_bytes() == before


@pytest.mark.parametrize("layout", ["parent is a file", "suffix-less path is a file", "path is a directory"])
def test_unwritable_locations_are_refused(tmp_path: Path, layout: str) -> None:
    blocker = tmp_path / "blocker"
    blocker.write_text("I am a file")
    if layout == "parent is a file":
        path, words = blocker / "deeper" / "results.sqlite", ("blocker", "directory is expected")
    elif layout == "suffix-less path is a file":
        path, words = blocker, ("is a file",)
    else:
        (tmp_path / "odd.sqlite" / DEFAULT_FILENAME).mkdir(parents=True)
        path, words = tmp_path / "odd.sqlite", ("not a regular file",)
    with pytest.raises(ValueError) as error:
        ResultStore(path)
    _assert_one_line_naming(error, path, *words)
    assert blocker.read_text() == "I am a file"


def test_read_only_store_is_refused_for_writing_and_readable_readonly(store_path: Path) -> None:
    records = [make_record(i) for i in range(3)]
    with ResultStore(store_path) as store:
        store.write(records)
    store_path.chmod(0o444)
    try:
        before = store_path.read_bytes()
        with pytest.raises(ValueError) as error:
            ResultStore(store_path)
        _assert_one_line_naming(error, store_path, "read-only")
        with ResultStore(store_path, readonly=True) as reader:
            assert reader.records(with_trajectories=True) == report_order(records)
            with pytest.raises(ValueError, match="readonly"):
                reader.write([make_record(9)])
        assert store_path.read_bytes() == before
        assert sorted(p.name for p in store_path.parent.iterdir()) == [store_path.name]
    finally:
        store_path.chmod(0o644)
    with pytest.raises(ValueError) as error:
        ResultStore(store_path.parent / "absent.sqlite", readonly=True)
    _assert_one_line_naming(error, store_path.parent / "absent.sqlite", "does not exist")


def test_pickled_store_reopens_and_closed_store_refuses(store_path: Path) -> None:
    store = ResultStore(store_path)
    store.write([make_record(0)])
    clone = pickle.loads(pickle.dumps(store))
    assert clone.keys() == {make_record(0).key} and clone.path == store.path
    clone.close()
    store.close()
    store.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        store.keys()

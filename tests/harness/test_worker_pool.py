"""The episode pool (soarbench/harness/workers.py).

It gives a worker the next episode of the controller it flew last (its host is kept for that controller),
else one of a controller no other worker serves: each controller's host starts in as few workers as the
run allows, and every item is still run exactly once. Its watchdog kills a worker only past a deadline the
worker declared, never one whose call returned while the watchdog looked."""

from __future__ import annotations

import os
from types import SimpleNamespace

from soarbench.harness.workers import _Queue, run_isolated


def _controller(item: tuple[str, int]) -> str:
    return item[0]


def test_two_workers_take_two_controllers_then_help_with_the_last():
    items = [("a", i) for i in range(3)] + [("b", i) for i in range(3)] + [("c", i) for i in range(2)]
    queue = _Queue(items, _controller)
    first, second = SimpleNamespace(key=None), SimpleNamespace(key=None)
    workers = [first, second]
    order = [queue.take(first, workers)[1], queue.take(second, workers)[1]]
    assert order == [("a", 0), ("b", 0)]  # the second worker starts b's host, not a second host of a
    assert queue.take(first, workers)[1] == ("a", 1) and queue.take(second, workers)[1] == ("b", 1)
    assert queue.take(first, workers)[1] == ("a", 2)
    assert queue.take(first, workers)[1] == ("c", 0)  # a is done: c, which nobody serves, not b
    assert queue.take(second, workers)[1] == ("b", 2)
    assert queue.take(second, workers)[1] == ("c", 1)  # only c is left: it helps
    assert len(queue) == 0


def test_without_an_affinity_the_queue_keeps_its_order():
    items = [("a", 0), ("b", 0), ("a", 1)]
    queue = _Queue(items, None)
    worker = SimpleNamespace(key=None)
    assert [queue.take(worker, [worker])[0] for _ in items] == [0, 1, 2]


def _pid_and_item(item: tuple[str, int]) -> tuple[int, tuple[str, int]]:
    return os.getpid(), item


def test_every_item_runs_once_and_each_controller_in_one_worker_where_it_can():
    items = [(name, i) for name in "abcd" for i in range(4)]
    results: list[tuple[int, tuple[str, int]]] = []
    run_isolated(items, _pid_and_item, results.append, jobs=2, affinity=_controller)
    assert sorted(item for _, item in results) == sorted(items)
    workers_of = {name: {pid for pid, (n, _) in results if n == name} for name in "abcd"}
    # four controllers of equal size on two workers: at most one is shared at the end
    assert sum(len(pids) for pids in workers_of.values()) <= 5, workers_of


class _ReturnsMeanwhile:
    """A worker's shared slots where the call returns between two reads of its deadline: the first read
    sees the deadline (40 s ahead), every later one the 0 the worker writes when the call returns."""

    def __init__(self, deadline: float) -> None:
        self.deadlines = [deadline]

    def __getitem__(self, slot: int) -> float:
        from soarbench.harness.workers import _DEADLINE, PHASES

        if slot == _DEADLINE:
            return self.deadlines.pop(0) if self.deadlines else 0.0
        return float(PHASES.index("sim"))


def test_the_watchdog_kills_no_worker_whose_call_returns_while_it_looks():
    import time

    from soarbench.harness.workers import _failure_of

    worker = SimpleNamespace(shared=_ReturnsMeanwhile(time.monotonic() + 40.0),
                             process=SimpleNamespace(is_alive=lambda: True),
                             kill=lambda *a, **k: (_ for _ in ()).throw(AssertionError("killed a worker in time")))
    assert _failure_of(worker, broken=False, grace_s=0.0) is None


def _cpus(item: int) -> tuple[int, list[int]]:
    return item, sorted(os.sched_getaffinity(0))


def test_each_worker_has_a_cpu_of_its_own_where_there_are_enough():
    import pytest

    if not hasattr(os, "sched_getaffinity"):
        pytest.skip("no CPU affinity on this platform")
    cpus = sorted(os.sched_getaffinity(0))
    jobs = min(2, len(cpus))
    results: list[tuple[int, list[int]]] = []
    run_isolated(list(range(8)), _cpus, results.append, jobs=jobs)
    seen = {tuple(found) for _, found in results}
    assert all(len(found) == 1 and found[0] in cpus for found in seen), seen  # one CPU each, one of ours
    assert len(seen) == jobs  # and not the same one
    more: list[tuple[int, list[int]]] = []
    run_isolated(list(range(4)), _cpus, more.append, jobs=len(cpus) + 1)
    assert {tuple(found) for _, found in more} == {tuple(cpus)}  # more workers than CPUs: none pinned

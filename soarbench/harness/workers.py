"""Isolated worker processes: a controller runs where the runner can kill it.

Each worker is a process (forked where that is safe, else spawned: :func:`_context`) in its own
session and process group. It takes items from its pipe,
runs ``work(item)`` and sends the result back; it lives on from item to item (start-up is paid once
per worker, not per episode) and is replaced only after it died, hung, or left something running.

The watchdog is in the parent and never a signal inside the worker: before each controller call
the worker writes into shared memory which phase it is in (``build``, ``reset``, ``act``, or
``sim`` for soarbench's own code), the simulated time and a wall-clock deadline
(``CLOCK_MONOTONIC``, the same clock in every process). The parent waits on the pipes and the
process sentinels; a worker past its deadline is killed with its whole process group (SIGKILL:
threads and the child processes it started go with it), as is a worker that died, and a fresh one
takes the next item. So no interrupt ever lands inside native code (CasADi, numpy, a C loop) of a
worker that goes on.

Left behind by an item: after each item the worker looks for Python threads still running and for
child processes (it is their subreaper, so a double-forked grandchild counts); any of them and the
worker is replaced. Non-daemon threads and child processes are the item's fault
(:attr:`WorkerReply.leftover`); a daemon thread only costs the worker.

A non-privileged controller does not run in the worker at all but in a controller host, the worker's
child (:mod:`soarbench.harness.host`), in the worker's process group; the worker is the subreaper of
everything the host starts, so a process that left the group (``setsid``, a double fork) is reparented
to the worker and killed with the host at the episode's end (:meth:`HostedController.close`).
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Hashable, Iterator, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any

PHASES = ("idle", "sim", "build", "reset", "act", "host")  # host: waiting on a controller host (soarbench's)
CONTROLLER_PHASES = ("build", "reset", "act")
_DEADLINE, _PHASE, _TIME = range(3)
_POLL_S = 0.5  # the longest the parent sleeps without looking at the deadlines


# ------------------------------------------------------------------------------- in the worker

_shared: Any = None  # the worker's shared array (None in the parent or in any process not a worker)


def in_worker() -> bool:
    """True inside an isolated worker process (a Ctrl-C of the user can then never reach this process)."""
    return _shared is not None


@contextlib.contextmanager
def watched(phase: str, wall_limit_s: float | None, at_time: float = 0.0) -> Iterator[None]:
    """Declare that the block is ``phase`` (a controller call), ended by the parent after ``wall_limit_s``.

    Outside a worker this does nothing: the caller measures the time itself.
    """
    shared = _shared
    if shared is None:
        yield
        return
    shared[_PHASE] = PHASES.index(phase)
    shared[_TIME] = at_time
    shared[_DEADLINE] = time.monotonic() + wall_limit_s if wall_limit_s is not None else 0.0
    try:
        yield
    finally:
        shared[_DEADLINE] = 0.0
        shared[_PHASE] = PHASES.index("sim")


def _prctl(option: int, value: int) -> None:
    with contextlib.suppress(Exception):
        ctypes.CDLL(None, use_errno=True).prctl(option, value, 0, 0, 0)


def setup_worker_process(parent: int, subreaper: bool = False) -> None:
    """In a worker process: its own process group, dead with its ``parent``, default signal handlers.

    Its own group: the parent's killpg ends it with every process it started, and a Ctrl-C at the
    terminal reaches only the parent, which then stops the workers itself. ``subreaper``: orphaned
    grandchildren become this worker's children (so a controller's stray process is reaped here).
    """
    if hasattr(os, "setsid"):
        with contextlib.suppress(OSError):
            os.setsid()
    if sys.platform.startswith("linux"):
        _prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG: the parent killed with -9 takes its workers along
        if subreaper:
            _prctl(36, 1)  # PR_SET_CHILD_SUBREAPER
    if os.getppid() != parent:  # the parent died before PDEATHSIG was set
        os._exit(0)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a forked worker inherited the CLI's handler
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _worker_main(conn: Connection, shared: Any, work: Callable[[Any], Any], parent: int) -> None:
    global _shared
    setup_worker_process(parent, subreaper=True)
    _shared = shared
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            os._exit(0)
        if message is None:
            os._exit(0)
        shared[_PHASE] = PHASES.index("sim")
        try:
            reply = WorkerReply(result=work(message))
        except BaseException as error:  # noqa: BLE001 - whatever the item raised, report it, live on
            reply = WorkerReply(raised=_one_line(error), phase=PHASES[int(shared[_PHASE])],
                                at_time=float(shared[_TIME]))
        shared[_DEADLINE] = 0.0
        shared[_PHASE] = PHASES.index("idle")
        reply.leftover, reply.replace = _leftovers()
        try:
            conn.send(reply)
        except Exception as error:  # an unpicklable result: say so instead of dying mute
            conn.send(WorkerReply(raised=f"cannot send the result back: {_one_line(error)}", phase="sim",
                                  leftover=reply.leftover, replace=True))


def _one_line(error: BaseException) -> str:
    text = str(error).splitlines()[0] if str(error) else ""
    return f"{type(error).__name__}{': ' + text if text else ''}"


kept_children: set[int] = set()  # soarbench's own children that outlive an item: a controller host kept for the next


def _children() -> list[int]:
    """This process's child processes (zombies reaped first, ``kept_children`` left out); Linux /proc."""
    with contextlib.suppress(ChildProcessError, OSError):
        while os.waitpid(-1, os.WNOHANG)[0] > 0:
            pass
    pids: list[int] = []
    with contextlib.suppress(OSError):
        for task in os.listdir("/proc/self/task"):
            with contextlib.suppress(OSError), open(f"/proc/self/task/{task}/children") as handle:
                pids += [int(pid) for pid in handle.read().split() if int(pid) not in kept_children]
    return pids


def _leftovers() -> tuple[str | None, bool]:
    """(what the item left running that is its fault, or None; whether the worker must be replaced)."""
    threads = [t for t in threading.enumerate() if t is not threading.main_thread() and t.is_alive()]
    children = _children()
    blamed = [t for t in threads if not t.daemon]
    parts = []
    if blamed:
        parts.append(f"{len(blamed)} thread{'s' if len(blamed) > 1 else ''} ({blamed[0].name})")
    if children:
        parts.append(f"{len(children)} child process{'es' if len(children) > 1 else ''}")
    leftover = f"left {' and '.join(parts)} running after the episode" if parts else None
    return leftover, bool(threads or children)


# ------------------------------------------------------------------------------- in the parent


@dataclass
class WorkerReply:
    """What a worker sends back for one item."""

    result: Any = None
    raised: str | None = None  # the item raised this (one line) instead of returning
    phase: str = "sim"  # where it raised
    at_time: float = 0.0
    leftover: str | None = None  # threads or child processes the item left running (its fault)
    replace: bool = False  # the worker is not clean any more: start a fresh one


@dataclass(frozen=True)
class WorkerFailure:
    """An item whose worker did not return its result normally."""

    kind: str  # "timeout", "crashed" (the worker died), "raised" (the item raised), "leftover"
    phase: str  # "build", "reset", "act": inside the controller; "sim": soarbench's own code
    at_time: float  # simulated time of the phase (s)
    detail: str  # one line: the exit code or signal, the exception, what was left running
    result: Any = None  # for "leftover": the item's result, which did arrive

    @property
    def in_controller(self) -> bool:
        return self.phase in CONTROLLER_PHASES


class _Worker:
    def __init__(self, context: Any, work: Callable[[Any], Any], cpu: int | None = None) -> None:
        self.conn, child_conn = context.Pipe(duplex=True)
        self.shared = context.RawArray("d", 3)
        self.process = context.Process(target=_worker_main, args=(child_conn, self.shared, work, os.getpid()),
                                       name="soarbench-worker", daemon=False)
        self.process.start()
        child_conn.close()
        if cpu is not None:  # before its first item: the controller hosts it starts inherit the CPU
            with contextlib.suppress(OSError):
                os.sched_setaffinity(self.process.pid, {cpu})
        self.item: tuple[int, Any] | None = None
        self.key: Hashable = None  # the affinity key of the last item it was given (_Queue)

    def give(self, index: int, item: Any) -> None:
        self.item = (index, item)
        self.shared[_PHASE] = PHASES.index("sim")
        self.conn.send(item)

    def overdue(self, now: float) -> bool:
        deadline = self.shared[_DEADLINE]
        return self.item is not None and deadline > 0.0 and now > deadline

    def kill(self, wait_s: float = 0.0) -> int | None:
        """SIGKILL the worker's process group (and the worker), reap it; its exit code (-signal).

        ``wait_s``: first give a dying worker that long to finish dying, so its own exit code is the one
        reported (waitid WNOWAIT: it stays unreaped, its process group id cannot be reused meanwhile).
        """
        pid = self.process.pid
        if pid is not None and wait_s > 0 and hasattr(os, "waitid"):
            until = time.monotonic() + wait_s
            with contextlib.suppress(ChildProcessError, OSError):
                while os.waitid(os.P_PID, pid, os.WEXITED | os.WNOWAIT | os.WNOHANG) is None \
                        and time.monotonic() < until:
                    time.sleep(0.005)
        if pid is not None:
            # killpg before the worker is reaped: until then its pid, and so its group id, cannot be reused
            for target in (lambda: os.killpg(pid, signal.SIGKILL), lambda: os.kill(pid, signal.SIGKILL)):
                with contextlib.suppress(OSError):
                    target()
        self.process.join(timeout=10)
        code = self.process.exitcode
        self.conn.close()
        with contextlib.suppress(Exception):
            self.process.close()
        return code


def exit_text(code: int | None, unknown: str = "the worker died (exit status unknown)") -> str:
    """How a process ended, from its exit code (negative: the signal); ``unknown`` where there is none."""
    if code is None:
        return unknown
    if code < 0:
        with contextlib.suppress(ValueError):
            return f"the worker died of signal {signal.Signals(-code).name}"
        return f"the worker died of signal {-code}"
    return f"the worker exited with code {code}"


def _context() -> Any:
    """fork where it is safe (Linux, this process runs one thread, torch not loaded): a worker starts in
    milliseconds with what this process imported; else spawn (a fresh interpreter: ~0.5-1 s of imports
    per worker).

    torch counts as unsafe because its native thread pools are invisible to ``threading``: a worker
    forked after the parent had loaded an SB3 model hung in ``load_state_dict`` on a lock the fork
    copied (seen in tests/test_sb3.py's README run, one run in two)."""
    if sys.platform.startswith("linux") and threading.active_count() == 1 and "torch" not in sys.modules:
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("spawn")


class WorkerPool:
    """Up to ``jobs`` isolated workers running ``work``; started on first use, or early with :meth:`start`.

    Start it before this process starts threads (a progress bar) and its workers are forked, fast;
    a worker replaced later, while threads run, is spawned. Use as a context manager (or
    :meth:`close`): every worker's process group is killed at the end.
    """

    def __init__(self, work: Callable[[Any], Any], jobs: int) -> None:
        self.work, self.jobs = work, max(1, int(jobs))
        self.workers: list[_Worker | None] = []

    def start(self, count: int | None = None) -> WorkerPool:
        wanted = self.jobs if count is None else max(1, min(self.jobs, count))
        while len(self.workers) < wanted:
            self.workers.append(_Worker(_context(), self.work, self._cpu(len(self.workers))))
        return self

    def _cpu(self, position: int) -> int | None:
        """The CPU of the worker at ``position``, where each worker can have one of this process's CPUs.

        A worker and its controller host take turns (the host runs while the worker waits for its reply),
        so on one CPU neither waits for the other to be woken elsewhere: a decision's round trip between
        flight steps, measured here with 0.6 ms of work between decisions, 0.15-0.19 ms on any CPU and
        0.035-0.067 ms on one. More workers than CPUs: none is pinned.
        """
        if not hasattr(os, "sched_getaffinity"):
            return None
        cpus = sorted(os.sched_getaffinity(0))
        return cpus[position] if self.jobs <= len(cpus) and position < len(cpus) else None

    def close(self) -> None:
        for worker in self.workers:
            if worker is not None:
                worker.kill()
        self.workers = []

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def run(self, items: Sequence[Any], keep: Callable[[Any], None],
            on_failure: Callable[[Any, WorkerFailure], Any] | None = None, grace_s: float = 0.0,
            affinity: Callable[[Any], Hashable] | None = None) -> None:
        """Run ``work(item)`` for every item; ``keep`` each result here (see :func:`run_isolated`)."""
        queue = _Queue(items, affinity)
        self.start(len(queue))
        workers = self.workers

        def fail(item: Any, failure: WorkerFailure) -> None:
            if on_failure is None:
                raise RuntimeError(f"a worker failed: {failure.detail} ({failure.kind} in {failure.phase})")
            result = on_failure(item, failure)
            if result is not None:
                keep(result)

        try:
            while True:
                self._hand_out(workers, queue)
                busy = [w for w in workers if w is not None and w.item is not None]
                if not busy:
                    break
                _wait_for(busy, grace_s)
                for position, worker in enumerate(workers):
                    if worker is not None and worker.item is not None:
                        _collect(workers, position, worker, queue, keep, fail, grace_s)
        except BaseException:
            self.close()  # interrupted or a failed keep: no worker flies on for results nobody stores
            raise

    def _hand_out(self, workers: list[_Worker | None], queue: _Queue) -> None:
        """Give the next queued item to every idle worker (a fresh one where a failed one was dropped)."""
        for position, worker in enumerate(workers):
            if queue and (worker is None or worker.item is None):
                if worker is None:  # replaced after a failure: a fresh one, only when there is work
                    worker = workers[position] = _Worker(_context(), self.work, self._cpu(position))
                worker.give(*queue.take(worker, workers))


class _Queue:
    """The items not yet handed out, in order; with an ``affinity`` (an item's key: its controller), a worker
    is given the next item of the key it served last, else of a key no other worker serves, else the next:
    so each controller's host starts in as few workers as the run allows (the order changes no result)."""

    def __init__(self, items: Sequence[Any], affinity: Callable[[Any], Hashable] | None) -> None:
        self.affinity = affinity
        self.items = collections.deque((i, item, affinity(item) if affinity else None) for i, item in enumerate(items))

    def __len__(self) -> int:
        return len(self.items)

    def take(self, worker: _Worker, workers: list[_Worker | None]) -> tuple[int, Any]:
        position = 0
        if self.affinity is not None:
            others = {w.key for w in workers if w is not None and w is not worker}
            keys = [key for _, _, key in self.items]
            if worker.key in keys:
                position = keys.index(worker.key)
            else:
                position = next((i for i, key in enumerate(keys) if key not in others), 0)
        index, item, worker.key = self.items[position]
        del self.items[position]
        return index, item


def _wait_for(busy: list[_Worker], grace_s: float) -> None:
    """Wait until one of ``busy`` replies or dies, its deadline (plus ``grace_s``) passes, or _POLL_S."""
    now = time.monotonic()
    deadlines = [deadline + grace_s for deadline in (w.shared[_DEADLINE] for w in busy) if deadline > 0.0]
    timeout = min([_POLL_S, *(max(0.0, d - now) for d in deadlines)])
    wait([w.conn for w in busy] + [w.process.sentinel for w in busy], timeout=timeout)


def _collect(workers: list[_Worker | None], position: int, worker: _Worker,
             queue: _Queue, keep: Callable[[Any], None],
             fail: Callable[[Any, WorkerFailure], None], grace_s: float) -> None:
    """Take what the busy ``worker`` (at ``position``) has to give, if anything: its reply (kept, or failed
    through ``fail``), or its death or overrun (the worker dropped, the item failed)."""
    assert worker.item is not None  # busy
    _, item = worker.item
    reply: WorkerReply | None = None
    broken = False
    if worker.conn.poll():
        try:
            reply = worker.conn.recv()
        except (EOFError, OSError):
            broken = True  # the worker died: its end of the pipe closed
    if reply is None:
        failure = _failure_of(worker, broken, grace_s)
        if failure is not None:
            workers[position] = None
            fail(item, failure)
        return
    worker.item = None
    if reply.replace:
        worker.kill()
        workers[position] = None
    elif queue:  # the next item first: the worker flies it while this process stores the result
        worker.give(*queue.take(worker, workers))
    if reply.raised is not None:
        fail(item, WorkerFailure("raised", reply.phase, reply.at_time, reply.raised))
    elif reply.leftover is not None:
        fail(item, WorkerFailure("leftover", "act", 0.0, reply.leftover, reply.result))
    else:
        keep(reply.result)


def _failure_of(worker: _Worker, broken: bool, grace_s: float) -> WorkerFailure | None:
    """How a worker that has not replied failed (killed now): it died (``broken``: its pipe closed), or it
    is past its deadline plus ``grace_s``; None while it is still within its time."""
    if broken or not worker.process.is_alive():
        phase, at_time = PHASES[int(worker.shared[_PHASE])], float(worker.shared[_TIME])
        # a worker killed before its own exit is no different for the item: it died
        code = worker.kill(wait_s=2.0)
        return WorkerFailure("crashed", phase, at_time, exit_text(code))
    # the slot is read once: the worker sets it to 0 when the call returns, and a second read of a call that
    # returned meanwhile compared the clock with 0 and killed a worker in time (a clean episode stored as
    # infrastructure_error, about one run in twenty of 120 hosted episodes at -j 2 on busy cores)
    deadline = worker.shared[_DEADLINE]
    if deadline > 0.0 and time.monotonic() > deadline + grace_s:
        phase, at_time = PHASES[int(worker.shared[_PHASE])], float(worker.shared[_TIME])
        worker.kill()
        return WorkerFailure("timeout", phase, at_time, "killed by the watchdog")
    return None


def run_isolated(items: Sequence[Any], work: Callable[[Any], Any], keep: Callable[[Any], None], jobs: int,
                 on_failure: Callable[[Any, WorkerFailure], Any] | None = None,
                 grace_s: float = 0.0, pool: WorkerPool | None = None,
                 affinity: Callable[[Any], Hashable] | None = None) -> None:
    """Run ``work(item)`` for every item in ``jobs`` isolated workers; ``keep`` each result here.

    ``on_failure(item, failure)`` turns an item whose worker timed out, died, raised or left something
    running into a result to keep (None: keep nothing); without it such an item raises RuntimeError.
    A worker is killed ``grace_s`` after the deadline its controller call declared (:func:`watched`).
    An interrupt (Ctrl-C, SIGTERM raised as KeyboardInterrupt) kills every worker and propagates.
    ``pool``: workers started earlier (:class:`WorkerPool`), closed here at the end all the same.
    """
    with pool if pool is not None else WorkerPool(work, jobs) as running:
        running.run(items, keep, on_failure, grace_s, affinity)

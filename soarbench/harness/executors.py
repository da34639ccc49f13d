"""Executors: fly a list of episode tasks and store their records.

* ``local`` (default): every episode flies in an isolated worker process, ``jobs`` of them side by
  side (:mod:`soarbench.harness.workers`: spawned, each in its own process group, watched by a
  wall-clock watchdog here). A controller that exits, crashes, hangs or leaves threads or processes
  running ends only its own episode (``controller_crashed``, ``timeout``, ``controller_error``) and
  its worker is replaced; the run goes on. Workers live from episode to episode.
* ``inline``: one episode after the other in this process, every controller in this process too: NOT
  isolated (tests that patch soarbench in this process, debugging with pdb); not offered by the CLI.

Inside a worker (local, Ray), every non-privileged controller is built and flown in its own controller
host process (:mod:`soarbench.harness.host`): the worker keeps the simulator, metrics, record and
watchdog, the host gets observations and commands through a pipe of plain numbers.
* ``ray``: a local Ray instance, or a cluster given as ``ray://host:port`` (``--executor ray://...``).

Pools of other work (the optimal references: :func:`execute`; training seeds and sweeps, which need
futures: :func:`process_pool`) stop the same way: an interrupt (Ctrl-C, or SIGTERM, which the CLI raises
as KeyboardInterrupt) or an error here kills every worker's process group at once, instead of waiting
for work whose results nobody will keep.

Every task is fixed before anything is flown (scenario, controller, seed, fidelity): there is no
autoreset and no sampling of episodes by the workers, so the set of episodes, and each one's numbers,
do not depend on the executor or the worker count. Records are written to the store as they arrive,
one transaction each, so an interrupted run keeps what it finished, and a rerun skips stored keys.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import os
import signal
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import soarbench
from soarbench.controllers import (
    ControllerLoadError,
    controller_id,
    controller_version,
    is_privileged,
    make_controller,
    version_note,
)
from soarbench.harness import workers
from soarbench.harness.host import HostedController, HostFault
from soarbench.harness.metrics import TIME_BUDGET
from soarbench.harness.records import ALWAYS_RETRIED, FAILED_STATUSES, EpisodeKey, EpisodeRecord, Status
from soarbench.harness.runner import (
    BUILD_WALL_LIMIT_S,
    HOST_BACKSTOP_S,
    EpisodeTask,
    git_commit,
    run_episode,
    timeout_message,
    zygote_for,
)
from soarbench.harness.store import ResultStore


@dataclass(frozen=True)
class RunSummary:
    planned: int
    skipped: int  # already in the store
    flown: int
    errors: int  # failed episodes among the flown (controller_error, timeout, controller_crashed, infrastructure_error)
    by_status: Mapping[str, int] = field(default_factory=dict)  # failed status -> episodes among the flown
    retried: int = 0  # stored failed rows flown again


def task_key(task: EpisodeTask, version: str) -> EpisodeKey:
    return EpisodeKey(task.scenario.digest(), task.id, version, task.seed, task.fidelity, task.suite)


class ControllerInfo(NamedTuple):
    """What one built instance tells of a controller spec: the key and marks of its records."""

    version: str
    id: str  # the name its records are stored under (soarbench.controllers.controller_id)
    privileged: bool
    note: str | None  # one line to tell the user (a version taken from the source hash), or None
    libraries: tuple[tuple[str, str], ...] = ()  # what its host loaded of host.PRELOADABLE: (name, file)


_INFO: dict[str, ControllerInfo] = {}  # controller spec -> what building it told, learnt by describe_controllers


def describe_controllers(specs: Iterable[str], build_limit_s: float | None = None) -> dict[str, ControllerInfo]:
    """Each controller's version, record id, privilege and note, from one instance built (also checks
    that it can be built, and that no two specs claim one id with different versions).

    ``build_limit_s`` None: built in this process. A number: each is built in an isolated worker
    (:mod:`soarbench.harness.workers`) that is killed when building takes longer than that, so a
    constructor that hangs or kills its process is a :class:`ControllerLoadError` like one that raises,
    not a run that never starts (``soarbench run`` passes the episodes' own build limit).
    """
    ordered = sorted(set(specs))
    if build_limit_s is None:
        described = [_describe_controller(name) for name in ordered]
    else:
        described = []

        def failed(item: tuple[str, float], failure: workers.WorkerFailure) -> tuple:
            name, limit = item
            if failure.kind == "leftover":  # built, but it left threads or processes behind: the version stands
                return failure.result
            why = (f"building it did not finish within {limit:g} s" if failure.kind == "timeout"
                   else failure.detail)
            return name, None, f"controller {name!r} could not be built: {why}"

        workers.run_isolated([(name, build_limit_s) for name in ordered], _describe_in_worker, described.append,
                             jobs=1, on_failure=failed)
    infos: dict[str, ControllerInfo] = {}
    for name, info, error in described:
        if error is not None:
            raise ControllerLoadError(error)
        assert info is not None  # no error: a description
        infos[name] = _INFO[name] = info
    claimed: dict[str, str] = {}
    for name, info in infos.items():
        other = claimed.setdefault(info.id, name)
        if other != name and infos[other].version != info.version:
            raise ControllerLoadError(f"controllers {other!r} and {name!r} both declare the name {info.id!r} with"
                                      f" different versions ({infos[other].version}, {info.version}): one name is"
                                      " one controller in the store and the report; rename one")
    return infos


def controller_versions(names: Iterable[str], build_limit_s: float | None = None) -> dict[str, str]:
    """Each controller spec's version (:func:`describe_controllers`)."""
    return {name: info.version for name, info in describe_controllers(names, build_limit_s).items()}


def _info(spec: str) -> ControllerInfo:
    """The described controller ``spec`` (described here now if it was not yet)."""
    return _INFO[spec] if spec in _INFO else describe_controllers([spec])[spec]


def _describe_controller(name: str,
                         build_limit_s: float | None = None) -> tuple[str, ControllerInfo | None, str | None]:
    """(name, its ControllerInfo, None), or (name, None, the one-line error) when it cannot be built.

    Built in a controller host (:mod:`soarbench.harness.host`): the constructor of a non-privileged
    controller never runs beside the store; a privileged one (as its host build declares) is built again
    here, as its episodes are.
    """
    limit = BUILD_WALL_LIMIT_S if build_limit_s is None else build_limit_s
    try:
        host = HostedController(name, limit, reaper=workers.in_worker(), zygote=zygote_for(()))
    except HostFault as fault:
        why = f"building it did not finish within {limit:g} s" if fault.kind == "timeout" else str(fault)
        if why.startswith(f"controller {name!r}"):
            return name, None, why
        why = why.removesuffix(" in the controller's build")
        return name, None, f"controller {name!r} could not be built: {why}"
    info = host.info
    host.close()
    if not info["privileged"]:
        try:
            identity = controller_id(name, _Named(info["name"]))
        except ControllerLoadError as error:
            return name, None, str(error)
        return name, ControllerInfo(info["version"], identity, False, info["note"],
                                    tuple(sorted(info["libraries"].items()))), None
    try:
        controller = make_controller(name)
        described = ControllerInfo(controller_version(controller), controller_id(name, controller),
                                   is_privileged(controller), version_note(name, controller))
    except ControllerLoadError as error:
        return name, None, str(error)
    return name, described, None


def _describe_in_worker(item: tuple[str, float]) -> tuple[str, ControllerInfo | None, str | None]:
    name, limit = item
    # the host's build has its own deadline, kept here; building a privileged one again here is the controller's
    with workers.watched("build", 2 * limit + HOST_BACKSTOP_S):
        return _describe_controller(name, limit)


class _Named:
    def __init__(self, name: str | None) -> None:
        self.name = name


def identified(tasks: Iterable[EpisodeTask]) -> list[EpisodeTask]:
    """The tasks with each one's record id (``controller_id``), privilege and version filled in from its
    described controller (so an episode runs where its description says, and a build that reports
    another version is refused instead of storing a row under a new key)."""
    return [t if t.controller_id and t.privileged is not None and t.version else
            dataclasses.replace(t, controller_id=t.controller_id or _info(t.controller).id,
                                privileged=_info(t.controller).privileged, version=_info(t.controller).version)
            for t in tasks]


def pending_tasks(tasks: Sequence[EpisodeTask], store: ResultStore,
                  versions: Mapping[str, str] | None = None,
                  retry: Iterable[str] = ALWAYS_RETRIED) -> list[EpisodeTask]:
    """The tasks whose records are not in ``store`` yet (resume = rerun), or are stored with a status in ``retry``.

    ``versions`` (controller -> version, :func:`controller_versions`) saves building the controllers again.
    ``retry``: stored statuses flown again (default: ``infrastructure_error`` only, which is never a
    result; ``soarbench run --retry-failed`` passes every failed status).
    """
    if versions is None:
        versions = controller_versions(t.controller for t in tasks)
    stored = store.statuses()
    again = set(retry)
    return [t for t, named in zip(tasks, identified(tasks), strict=True)
            if (status := stored.get(task_key(named, versions[t.controller]))) is None or status in again]


def _controller_of(task: EpisodeTask) -> str:
    """A worker keeps its controller's host between episodes: the pool gives it that controller's next one."""
    return task.controller


def _fly(task: EpisodeTask) -> EpisodeRecord:
    return run_episode(task)


def _fly_beside_the_simulator(task: EpisodeTask) -> EpisodeRecord:
    """The episode with its controller in this worker, not in a host: NOT isolated (benchmarks' baseline)."""
    return run_episode(task, inline=True)


def failure_record(task: EpisodeTask, version: str, privileged: bool, failure: workers.WorkerFailure) -> EpisodeRecord:
    """The record of an episode whose worker died, hung or raised: no trajectory came back."""
    if failure.kind == "timeout" and failure.in_controller:
        status, message = Status.TIMEOUT, timeout_message(failure.phase, failure.at_time, task)
    elif failure.kind == "crashed" and failure.in_controller:
        where = "act" if failure.phase == "act" else failure.phase
        at = f" at t = {failure.at_time:g} s" if failure.phase == "act" else ""
        status, message = Status.CONTROLLER_CRASHED, f"{failure.detail} in the controller's {where}{at}"
    elif failure.kind == "raised" and failure.in_controller:
        status, message = Status.CONTROLLER_ERROR, f"{failure.detail} (while {failure.phase})"
    else:  # soarbench's own code failed or died (a damaged compiled library, the simulator): not the controller
        status, message = Status.INFRASTRUCTURE_ERROR, f"{failure.detail} (in soarbench, not the controller)"
    return EpisodeRecord(
        suite=task.suite, scenario_name=task.scenario.name, scenario_digest=task.scenario.digest(),
        scenario=task.scenario.to_dict(), controller=task.id, controller_version=version,
        privileged=privileged, seed=task.seed, fidelity=task.fidelity, status=status, end_reason=None,
        message=message, metrics={TIME_BUDGET: float(task.time_budget_s)}, trajectory={},
        soarbench_version=soarbench.__version__, git_commit=git_commit(),
    )


def episode_pool(jobs: int) -> workers.WorkerPool:
    """Isolated workers for :func:`run_tasks`, started now (see its ``pool``)."""
    return workers.WorkerPool(_fly, jobs).start()


def run_tasks(tasks: Sequence[EpisodeTask], store: ResultStore, jobs: int = 1, executor: str = "local",
              on_record: Callable[[EpisodeRecord], None] | None = None,
              versions: Mapping[str, str] | None = None, retry: Iterable[str] = ALWAYS_RETRIED,
              pool: workers.WorkerPool | None = None, memory_limit_bytes: int | None = None,
              hosted: bool = True) -> RunSummary:
    """Fly every task not yet stored (or stored with a status in ``retry``); write each record as it arrives.

    ``pool``: workers started early (:func:`episode_pool`, before a progress bar's thread exists, so
    they are forked), used by the local executor and closed at the end.
    ``memory_limit_bytes``: each controller host's address space (default 4 GiB, RLIMIT_AS).
    ``hosted`` False (local executor only): the controllers run in the workers beside the simulator,
    NOT isolated, for ``benchmarks/host_overhead.py``'s baseline.
    The ``inline`` executor flies every controller in this process, NOT isolated either (tests that patch
    soarbench here, debugging).
    """
    if versions is None:
        versions = controller_versions(t.controller for t in tasks)
    hidden = (str(store.path),)
    limits: dict[str, Any] = {} if memory_limit_bytes is None else {"memory_limit_bytes": int(memory_limit_bytes)}
    tasks = identified(tasks)
    # what the run's hosts load (their builds before the run): each worker's zygote imports it before its first host
    libraries = tuple(sorted({pair for t in tasks if t.controller in _INFO for pair in _INFO[t.controller].libraries}))
    tasks = [dataclasses.replace(t, hidden_paths=hidden, host_libraries=libraries, **limits) for t in tasks]
    retry = tuple(retry)
    stored = store.statuses()
    # one controller's episodes one after the other: a worker's controller host serves them all (each
    # episode builds a fresh controller object in it); the order changes no episode's numbers
    todo = sorted(pending_tasks(tasks, store, versions, retry), key=lambda t: t.controller)
    # a lease on each episode before it flies (ResultStore.claim): runs sharing a store fly each episode once;
    # what another live run holds is left to it (counted as skipped), a dead run's leases are taken over
    claimed = set(store.claim([task_key(t, versions[t.controller]) for t in todo], retry=retry))
    todo = [t for t in todo if task_key(t, versions[t.controller]) in claimed]
    again = {task_key(t, versions[t.controller]) for t in todo} & set(stored)
    flown = 0
    failed: Counter[str] = Counter()

    def keep(record: EpisodeRecord) -> None:
        nonlocal flown
        # a retried key replaces its stored failed row; any other key is new (or stored meanwhile: skipped)
        store.write([record], replace=record.key in again)
        store.release(record.key)
        claimed.discard(record.key)
        flown += 1
        if record.status in FAILED_STATUSES:
            failed[record.status] += 1
        if on_record is not None:
            on_record(record)

    def on_failure(task: EpisodeTask, failure: workers.WorkerFailure) -> EpisodeRecord:
        if failure.kind == "leftover":  # flown, but it left threads or processes running: its fault
            record = failure.result
            return dataclasses.replace(record, status=Status.CONTROLLER_ERROR, message=failure.detail
                                       + (f"; {record.message}" if record.message else ""))
        return failure_record(task, versions[task.controller], _info(task.controller).privileged, failure)

    try:
        if executor == "local" and not hosted:
            workers.run_isolated(todo, _fly_beside_the_simulator, keep, jobs, on_failure, pool=pool,
                                 affinity=_controller_of)
        elif executor == "local":
            workers.run_isolated(todo, _fly, keep, jobs, on_failure, pool=pool, affinity=_controller_of)
        elif executor == "inline":  # this process, no isolation: tests that patch soarbench, debugging
            for task in todo:
                keep(run_episode(task, inline=True))
        else:
            execute(todo, _fly, keep, jobs=jobs, executor=executor)
    finally:  # an interrupted or failed run gives back what it did not fly (a killed one leaves stale leases)
        with contextlib.suppress(Exception):
            for key in list(claimed):
                store.release(key)
    return RunSummary(planned=len(tasks), skipped=len(tasks) - len(todo), flown=flown, errors=sum(failed.values()),
                      by_status=dict(failed), retried=len(again))


def execute(items: Sequence[Any], work: Callable[[Any], Any], keep: Callable[[Any], None], jobs: int = 1,
            executor: str = "local") -> None:
    """Run ``work(item)`` for every item on the chosen executor and pass each result to ``keep``.

    ``work`` must be a top-level function (it is pickled to worker processes or Ray tasks); results
    arrive in completion order, ``keep`` runs in this process. Used for the optimal references (training
    pools, which need futures, use :func:`process_pool`); episodes go through :func:`run_tasks`, which
    also turns a worker's death into a record.
    ``jobs > 1`` runs in the isolated workers of :mod:`soarbench.harness.workers` (a worker that dies
    raises one RuntimeError line here; an interrupt kills every worker's process group).
    """
    if executor == "local" and jobs <= 1:
        for item in items:
            keep(work(item))
    elif executor == "local":
        workers.run_isolated(items, work, keep, jobs)
    elif executor == "ray" or executor.startswith("ray://"):
        _run_ray(items, work, executor, jobs, keep)
    else:
        raise ValueError(f"--executor must be 'local', 'ray' or 'ray://host:port', got {executor!r}")


def _run_ray(items: Sequence[Any], work: Callable[[Any], Any], executor: str, jobs: int,
             keep: Callable[[Any], None]) -> None:
    try:
        import ray
    except ImportError:
        raise ValueError("--executor ray needs the 'ray' package: pip install 'soarbench[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        if executor == "ray":
            ray.init(num_cpus=max(1, jobs), include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=executor, log_to_driver=False)
    try:
        remote = ray.remote(work)
        pending = [remote.remote(item) for item in items]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                keep(ray.get(ref))
    finally:
        if started_here:
            ray.shutdown()


def drain(updates: Any, progress: Callable[[Any], None] | None) -> None:
    """Pass every update waiting in the queue ``updates`` (a pool's progress messages) to ``progress``."""
    import queue

    while True:
        try:
            update = updates.get_nowait()
        except (queue.Empty, EOFError, OSError):  # empty, or the manager already gone at the pool's end
            return
        if progress is not None:
            progress(update)


@contextlib.contextmanager
def process_pool(jobs: int) -> Iterator[ProcessPoolExecutor]:
    """A ``ProcessPoolExecutor`` of ``jobs`` spawned workers that stops like :func:`execute`'s pool.

    For work that needs futures (training seeds side by side with progress updates, ``pool.map`` of a
    sweep): results, their order and the exceptions work raises are the executor's own. Spawned, never
    forked: the callers hold torch and CasADi state a fork would copy. Left normally, it waits for its
    work as ``ProcessPoolExecutor`` does; left by an exception (KeyboardInterrupt from Ctrl-C or the
    CLI's SIGTERM, an error of a result), it cancels what has not started and SIGKILLs every worker's
    process group at once instead of waiting for running work nobody will keep.
    """
    pool = ProcessPoolExecutor(max_workers=max(1, int(jobs)), mp_context=multiprocessing.get_context("spawn"),
                               initializer=workers.setup_worker_process, initargs=(os.getpid(),))
    try:
        yield pool
    except BaseException:
        # ProcessPoolExecutor has no public handle on its processes; _processes (pid -> Process) since 3.2
        processes = list((getattr(pool, "_processes", None) or {}).values())
        for process in processes:
            # killed before anything reaps them: until then a pid, and so a group id, cannot be reused
            if process.pid is not None:
                for target in (lambda pid=process.pid: os.killpg(pid, signal.SIGKILL),
                               lambda pid=process.pid: os.kill(pid, signal.SIGKILL)):
                    with contextlib.suppress(OSError):
                        target()
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.join(timeout=10)
        raise
    else:
        pool.shutdown(wait=True)

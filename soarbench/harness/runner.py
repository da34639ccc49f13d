"""The episode runner: one scenario, one controller, one seed -> one EpisodeRecord.

No autoreset, one explicit seed per episode. The runner drives :class:`soarbench.flight.Flight` with
the controller's commands in rad, records the trajectory at 1 s (every state, the commands flown,
tau, w, energy, reward) and computes the metrics from it afterwards.

Where the controller runs (``docs/decisions/0008-controller-containment.md``): a non-privileged one is
built and flown in its own controller host process (:mod:`soarbench.harness.host`), which gets the
observation's numbers and a :class:`soarbench.controllers.PublicScenario` (no name, digest, seed or
air; seed 0) and can reach nothing of this process: the simulator, metrics, record, store and the
deadline stay here. A host is kept for the next episode of the same controller after a clean episode
(each episode builds a fresh controller object in it) and replaced after any failure. Privileged
controllers, one handed in as an object, and the inline executor fly in this process (not isolated).

Fault isolation: a controller that raises (``SystemExit`` included), returns NaN/inf or the wrong
shape ends only its own episode, recorded with status ``controller_error`` and a one-line message; one
over its time budget, with status ``timeout`` and a message naming the reset or the decision budget.
Soarbench's own failures (the simulator, a damaged compiled library) are ``infrastructure_error``,
never the controller's. The caller goes on with the next episode.

Time budgets: ``time_budget_s`` per decision (``act``), five times that for ``reset`` (or what the
controller declares in ``decision_time_budget_s`` / ``reset_time_budget_s``). A call is over its
budget when it used more CPU time than the budget (the worker's process time: what the controller
computed, not how busy the machine is, so a loaded machine does not turn results into timeouts),
or when it has not returned after :func:`wall_limit` of wall time (a sleep, a hang, a lock). No
signal or alarm ever interrupts a call. A hosted controller's budget is the host's CPU clock read from
here, and this process ends the host (its whole process tree) at the wall limit or as soon as the CPU
budget is spent. For a controller in this process: in an isolated worker (:mod:`soarbench.harness.workers`,
how ``run_tasks`` flies every episode) the parent's watchdog kills the worker at the wall limit; in
this process the call runs to its end and is judged afterwards.
"""

from __future__ import annotations

import atexit
import math
import operator
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

import soarbench
from soarbench.controllers import (
    Controller,
    Observation,
    PublicScenario,
    controller_version,
    is_privileged,
    trained_fidelities,
    training_scenarios,
)
from soarbench.flight import Flight, FlightObservation, clip_command
from soarbench.harness import workers
from soarbench.harness.host import (
    DEFAULT_MEMORY_LIMIT_BYTES,
    OBSERVATION_FIELDS,
    READABLE_VARIABLE,
    WRITABLE_VARIABLE,
    CommandError,
    HostedController,
    HostFault,
    Zygote,
    command_values,
)
from soarbench.harness.metrics import (
    IN_SAMPLE,
    OFF_TRAINING_FIDELITY,
    TIME_BUDGET,
    decision_time_metrics,
    evaluate_metrics,
    failure_note,
    in_sample,
    off_training_fidelity,
)
from soarbench.harness.records import EpisodeRecord, Status
from soarbench.model.airframe import GRAVITY
from soarbench.scenarios import Scenario

DEFAULT_TIME_BUDGET_S = 1.0  # per decision: the agent step is 1 s [P], a real autopilot has no more
MAX_TIME_BUDGET_S = 3600.0  # the largest --time-budget: one hour per decision
RESET_BUDGET_FACTOR = 5.0  # reset may take this many decision budgets
WALL_FACTOR, WALL_GRACE_S = 10.0, 1.0  # wall limit = 10 x the CPU budget + 1 s (a machine 10x oversubscribed)
BUILD_WALL_LIMIT_S = 300.0  # default wall s of building the controller (loading weights, compiling a plan)
MAX_BUILD_LIMIT_S = 86_400.0  # the largest --build-timeout: one day
TIMING_METRICS = ("decision_time_ms", "decision_time_max_ms")  # wall-clock: not reproducible
# a command this far outside the plant's box (rad) is noted in the record's message: a controller returning
# degrees (5.0, 30.0) is clipped to the box's corner and would otherwise fly silently wrong [C]
CLIP_WARNING_RAD = 1.0


class ControllerFault(Exception):
    """The controller broke the interface; the message is recorded."""


class ControllerTimeout(ControllerFault):
    """A reset or decision over its time budget; the message names which budget."""


class ControllerCrash(ControllerFault):
    """The controller's host process died (exit code or signal) inside a call; the message says how."""


def wall_limit(budget_s: float) -> float:
    """The wall time after which a call of CPU budget ``budget_s`` is ended: 10 x budget + 1 s."""
    return WALL_FACTOR * budget_s + WALL_GRACE_S


def check_time_budget(value: object) -> float:
    """``value`` as a per-decision budget in s, or ValueError naming --time-budget and the range."""
    return _positive_at_most("--time-budget", value, MAX_TIME_BUDGET_S, "seconds")


MAX_MEMORY_LIMIT_GIB = 1024.0


def check_memory_limit(value: object) -> int:
    """``value`` GiB as the controller host's address-space limit in bytes, or ValueError naming --memory-limit."""
    return int(_positive_at_most("--memory-limit", value, MAX_MEMORY_LIMIT_GIB, "GiB") * (1 << 30))


def check_build_timeout(value: object) -> float:
    """``value`` as the wall seconds a controller's construction may take, or ValueError naming --build-timeout."""
    return _positive_at_most("--build-timeout", value, MAX_BUILD_LIMIT_S, "seconds")


def _positive_at_most(option: str, value: object, most: float, unit: str) -> float:
    """``value`` as a float in (0, ``most``] (a bool is refused), or ValueError naming ``option`` and the range."""
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        number = math.nan
    if isinstance(value, bool) or not (math.isfinite(number) and 0.0 < number <= most):
        raise ValueError(f"{option} must be a number of {unit} in (0, {most:g}], got {value!r}")
    return number


@dataclass(frozen=True)
class EpisodeTask:
    """One episode to fly: what the executors distribute."""

    suite: str
    scenario: Scenario
    controller: str  # how to build it: registry name, module:attribute or sb3:ALGO:PATH
    seed: int
    fidelity: str = "sixdof"
    time_budget_s: float = DEFAULT_TIME_BUDGET_S
    controller_id: str = ""  # the name its record is stored under; "" = what the built controller declares
    privileged: bool | None = None  # as described (executors.identified); None: the host's build says
    version: str = ""  # the version described before the run; a build that reports another is refused
    memory_limit_bytes: int = DEFAULT_MEMORY_LIMIT_BYTES  # the controller host's address space (RLIMIT_AS)
    hidden_paths: tuple[str, ...] = ()  # never in the host's environment (the results store)
    build_limit_s: float = BUILD_WALL_LIMIT_S  # wall s of building the controller, each episode (--build-timeout)
    # (name, file) of the host.PRELOADABLE libraries the run's controllers load: the worker's zygote imports them
    host_libraries: tuple[tuple[str, str], ...] = ()

    @property
    def id(self) -> str:
        """The record's controller name (:func:`soarbench.controllers.controller_id`), once known."""
        return self.controller_id or self.controller


@lru_cache(maxsize=1)
def git_commit() -> str:
    """The soarbench checkout's commit (with '+dirty' if modified), or '' outside a git checkout."""
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                                text=True, check=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return commit + ("+dirty" if dirty else "")


def _checked_command(output: Any) -> np.ndarray:
    """The controller's output as (theta_cmd, phi_cmd) in rad; Flight.step clips it to the plant's box."""
    try:
        command = np.asarray(command_values(output), dtype=float)
    except CommandError as error:
        raise ControllerFault(str(error)) from None
    except _controller_exceptions() as error:  # a __float__ of the controller's that raises: its error
        raise ControllerFault(_one_line(error)) from None
    if not np.all(np.isfinite(command)):
        raise ControllerFault(f"act() returned a non-finite command {command.tolist()}")
    return command


def _observation(reading: FlightObservation, previous_energy: float, scenario: Scenario | None) -> Observation:
    """What the controller gets of the flight's reading; ``scenario`` only for a privileged controller."""
    return Observation(
        time=reading.time, tau=reading.tau, updraft=reading.updraft,
        updraft_left=reading.updraft_left, updraft_right=reading.updraft_right,
        airspeed=reading.airspeed, altitude=reading.altitude, x=reading.x, y=reading.y,
        roll=reading.roll, pitch=reading.pitch, heading=reading.heading,
        climb_rate=reading.climb_rate,
        energy_rate=(reading.energy - previous_energy) / GRAVITY,
        energy=reading.energy,
        scenario=scenario,
    )


def _one_line(error: BaseException) -> str:
    text = str(error).splitlines()[0] if str(error) else ""
    return f"{type(error).__name__}{': ' + text if text else ''}"


# what a controller's own code may raise and the runner records instead of stopping: any Exception, and
# SystemExit (sys.exit() in a plug-in ends its episode, never the run); KeyboardInterrupt too inside an
# isolated worker, which the user's Ctrl-C never reaches (in this process it may be the user's)
def _controller_exceptions() -> tuple[type[BaseException], ...]:
    return (Exception, SystemExit, KeyboardInterrupt) if workers.in_worker() else (Exception, SystemExit)


def _call(what: str, budget_s: float, at_time: float, function: Callable[..., Any], *args: Any) -> tuple[Any, float]:
    """Call the controller's ``function``; (its result, wall seconds). Raises ControllerFault/Timeout."""
    limit = wall_limit(budget_s)
    started, cpu_started = time.perf_counter(), time.process_time()
    try:
        with workers.watched("reset" if what == "reset" else "act", limit, at_time):
            result = function(*args)
    except _controller_exceptions() as error:
        raise ControllerFault(_one_line(error)) from None
    elapsed, cpu = time.perf_counter() - started, time.process_time() - cpu_started
    if cpu > budget_s or elapsed > limit:
        name = "reset" if what == "reset" else f"act at t = {at_time:g} s"
        spent = f"{cpu:.3f} s of CPU" if cpu > budget_s else f"{elapsed:.3f} s of wall time"
        allowed = f"its reset budget of {budget_s:g} s" if what == "reset" else \
            f"the decision budget of {budget_s:g} s"
        raise ControllerTimeout(f"{name} took {spent}, over {allowed}"
                                + (f" (wall limit {limit:g} s)" if cpu <= budget_s else ""))
    return result, elapsed


def timeout_message(phase: str, at_time: float, task: EpisodeTask, budgets: tuple[float, float] | None = None) -> str:
    """The message of a call the watchdog ended (the worker was killed at the wall limit)."""
    decision, reset = budgets or (task.time_budget_s, task.time_budget_s * RESET_BUDGET_FACTOR)
    if phase == "reset":
        return f"reset did not return within {wall_limit(reset):g} s of wall time (reset budget {reset:g} s)"
    if phase == "build":
        return f"building the controller did not finish within {task.build_limit_s:g} s"
    return (f"act at t = {at_time:g} s did not return within {wall_limit(decision):g} s of wall time"
            f" (decision budget {decision:g} s)")


class _Local:
    """A controller in this process: privileged ones, one handed in, the inline executor. Not isolated."""

    def __init__(self, controller: Controller, record_id: str, task: EpisodeTask) -> None:
        self.controller, self.record_id = controller, record_id
        self.privileged = is_privileged(controller)
        self.version = controller_version(controller)
        self.trained = trained_fidelities(controller)
        self.training = training_scenarios(controller)
        # a controller that plans (an optimiser) may declare longer budgets; its decision times are recorded
        self.decision_budget = max(task.time_budget_s, float(getattr(controller, "decision_time_budget_s", 0.0)))
        self.reset_budget = max(task.time_budget_s * RESET_BUDGET_FACTOR,
                                float(getattr(controller, "reset_time_budget_s", 0.0)))

    def reset(self, scenario: Scenario, seed: int) -> None:
        if self.privileged:
            _call("reset", self.reset_budget, 0.0, self.controller.reset, scenario, seed)
        else:  # what the hosted controller gets: nothing that identifies the scenario, seed 0
            _call("reset", self.reset_budget, 0.0, self.controller.reset, PublicScenario.of(scenario), 0)

    def act(self, observation: Observation) -> tuple[np.ndarray, float]:
        output, elapsed = _call("act", self.decision_budget, observation.time, self.controller.act, observation)
        return _checked_command(output), elapsed

    def finish(self) -> str | None:
        return None  # in a worker, workers._leftovers looks after the item

    def close(self, reusable: bool = False) -> None:
        pass


HOST_BACKSTOP_S = 30.0  # the parent's watchdog ends a worker that overran its own wait on the host by this much
_HOST_FAULTS = {"timeout": ControllerTimeout, "crashed": ControllerCrash}


_observation_values = operator.attrgetter(*OBSERVATION_FIELDS)  # an Observation's numbers, in the pipe's order


class _Hosted:
    """A controller built and flown in its own host process (:mod:`soarbench.harness.host`)."""

    def __init__(self, host: HostedController, record_id: str, task: EpisodeTask) -> None:
        self.host, self.record_id, self.privileged = host, record_id, False
        self.version, self.trained = host.info["version"], host.info["trained_fidelities"]
        self.training = host.info["training_scenario_digests"]
        self.decision_budget = max(task.time_budget_s, host.info["decision_time_budget_s"])
        self.reset_budget = max(task.time_budget_s * RESET_BUDGET_FACTOR, host.info["reset_time_budget_s"])
        self.release_cpu: Callable[[], None] | None = None  # set while this worker and the host share a CPU

    def _fault(self, fault: HostFault) -> ControllerFault:
        return _HOST_FAULTS.get(fault.kind, ControllerFault)(str(fault))

    def reset(self, scenario: Scenario, seed: int) -> None:
        public = PublicScenario.of(scenario)
        limit = wall_limit(self.reset_budget)
        if self.release_cpu is None:  # the episode's decisions go back and forth on one CPU (share_cpu)
            self.release_cpu = self.host.share_cpu()
        try:
            with workers.watched("host", limit + HOST_BACKSTOP_S):
                self.host.reset((public.horizon, public.min_altitude, public.min_airspeed, public.max_airspeed,
                                 *public.start_values), dict(public.airframe_values), self.reset_budget, limit)
        except HostFault as fault:
            raise self._fault(fault) from None

    def act(self, observation: Observation) -> tuple[np.ndarray, float]:
        limit = wall_limit(self.decision_budget)
        values = _observation_values(observation)
        try:
            with workers.watched("host", limit + HOST_BACKSTOP_S):
                command, elapsed = self.host.act(values, self.decision_budget, limit, observation.time)
        except HostFault as fault:
            raise self._fault(fault) from None
        command_array = np.array(command, dtype=float)
        if not np.all(np.isfinite(command_array)):
            raise ControllerFault(f"act() returned a non-finite command {command_array.tolist()}")
        return command_array, elapsed

    def finish(self) -> str | None:
        with workers.watched("host", 5.0 + HOST_BACKSTOP_S):
            return self.host.finish()

    def close(self, reusable: bool = False) -> None:
        """Keep the host for the next episode of this controller only after a clean episode."""
        if self.release_cpu is not None:
            self.release_cpu()
            self.release_cpu = None
        if reusable and self.host.alive:
            _kept_host[0] = self.host
            workers.kept_children.add(self.host.process.pid)
        else:
            self.host.close()


# the host of the last controller flown here, kept for its next episode (each gets a freshly built object)
_kept_host: list[HostedController | None] = [None]


def _host_for(task: EpisodeTask) -> HostedController:
    """A host with a freshly built controller of ``task``: the kept one when it serves this spec, else a new one."""
    # everything its containment was computed from (host_readable, host_writable): another value, another host
    key = (task.controller, task.memory_limit_bytes, task.hidden_paths, tuple(sys.path), os.getcwd(),
           os.environ.get(READABLE_VARIABLE), os.environ.get(WRITABLE_VARIABLE))
    host, _kept_host[0] = _kept_host[0], None
    if host is not None:
        workers.kept_children.discard(host.process.pid)
    # a kept host that died meanwhile (its parent thread ended: PDEATHSIG) is replaced, never blamed
    if host is not None and host.alive and host.process.poll() is None and getattr(host, "key", None) == key:
        host.build(task.build_limit_s)
        return host
    if host is not None:
        host.close()
    host = HostedController(task.controller, task.build_limit_s, task.memory_limit_bytes, task.hidden_paths,
                            reaper=workers.in_worker(), zygote=zygote_for(task.hidden_paths, task.host_libraries))
    host.key = key  # type: ignore[attr-defined]
    return host


def close_kept_host() -> None:
    """End the host kept for a next episode (at exit; before this process changes what it imports)."""
    host, _kept_host[0] = _kept_host[0], None
    if host is not None:
        workers.kept_children.discard(host.process.pid)
        host.close()


USE_ZYGOTE = sys.platform.startswith("linux")  # False: every host spawned (benchmarks/host_overhead.py compares)
_zygote: list[Zygote | None] = [None]  # this worker's, for the results store it was started for


def zygote_for(hidden: tuple[str, ...], libraries: tuple[tuple[str, str], ...] = ()) -> Zygote | None:
    """This worker's zygote for a store whose paths are ``hidden`` (started now where there is none, or
    where it served another store or died), to import ``libraries`` (name, file) before its next fork;
    None outside a worker (not the subreaper) or where off."""
    if not (USE_ZYGOTE and workers.in_worker()):
        return None
    current = _zygote[0]
    if current is not None and current.hidden == tuple(hidden) and current.alive:
        current.libraries.update(libraries)
        return current
    close_zygote()
    try:
        started = Zygote(hidden)
    except OSError:
        return None
    started.libraries.update(libraries)
    workers.kept_children.add(started.pid)  # soarbench's: never an item's leftover
    _zygote[0] = started
    return started


def close_zygote() -> None:
    zygote, _zygote[0] = _zygote[0], None
    if zygote is not None:
        workers.kept_children.discard(zygote.pid)
        zygote.close()


atexit.register(close_zygote)
atexit.register(close_kept_host)


def _hosted(task: EpisodeTask) -> _Hosted | EpisodeRecord | None:
    """The task's controller built in a host; a failure record when building failed; None when it is privileged
    (it is then built in this process, as declared)."""
    try:
        with workers.watched("host", task.build_limit_s + HOST_BACKSTOP_S):
            host = _host_for(task)
    except HostFault as fault:
        status = {"timeout": Status.TIMEOUT, "crashed": Status.CONTROLLER_CRASHED}.get(fault.kind,
                                                                                      Status.CONTROLLER_ERROR)
        message = timeout_message("build", 0.0, task) if fault.kind == "timeout" else f"{fault} (while build)"
        return _failed_record(task, status, message)
    if host.info["privileged"]:
        host.close()
        return None
    if task.version and host.info["version"] != task.version:
        host.close()
        return _failed_record(task, Status.CONTROLLER_ERROR,
                              f"controller {task.controller!r} built again reports version"
                              f" {host.info['version']!r:.60},"
                              f" not {task.version!r:.60}: its version must not change from one build to the next")
    try:
        record_id = task.controller_id or _record_id(task.controller, _Named(host.info["name"]))
    except BaseException:
        host.close()
        raise
    return _Hosted(host, record_id, task)


class _Named:
    def __init__(self, name: str | None) -> None:
        self.name = name


def _failed_record(task: EpisodeTask, status: str, message: str) -> EpisodeRecord:
    """The record of an episode whose controller could not be built: nothing flown."""
    return EpisodeRecord(
        suite=task.suite, scenario_name=task.scenario.name, scenario_digest=task.scenario.digest(),
        scenario=task.scenario.to_dict(), controller=task.id, controller_version=task.version or "unknown",
        privileged=bool(task.privileged), seed=task.seed, fidelity=task.fidelity, status=status, end_reason=None,
        message=message, metrics={TIME_BUDGET: float(task.time_budget_s)}, trajectory={},
        soarbench_version=soarbench.__version__, git_commit=git_commit(),
    )


def run_episode(task: EpisodeTask, controller: Controller | None = None,
                make: Callable[[str], Controller] | None = None, *, inline: bool = False) -> EpisodeRecord:
    """Fly ``task`` and return its record (never raises for a controller's fault, nor for the simulator's).

    Where the controller runs: built from ``task.controller`` and not privileged, in its own host process
    (:mod:`soarbench.harness.host`), which gets the observations and a :class:`PublicScenario` (seed 0)
    and nothing else. In this process, NOT isolated from the simulator: a privileged controller (as
    declared), one handed in as ``controller`` or built by ``make``, and every one when ``inline`` (the
    inline executor: tests that patch soarbench here, debugging). A non-privileged controller gets the same
    public scenario and seed 0 either way, so both paths fly the same numbers.
    """
    from soarbench.controllers import make_controller

    pilot: _Local | _Hosted | None = None
    if controller is not None:
        pilot = _Local(controller, task.id, task)  # a controller handed in is stored under the task's name
    elif make is None and not inline and task.privileged is not True:
        hosted = _hosted(task)
        if isinstance(hosted, EpisodeRecord):
            return hosted
        pilot = hosted
    if pilot is None:
        with workers.watched("build", task.build_limit_s):
            built = (make or make_controller)(task.controller)
        pilot = _Local(built, task.controller_id or _record_id(task.controller, built), task)
    reusable = False
    try:
        flown = _fly(task, pilot)
        reusable = flown.status in (Status.OK, Status.TERMINATED)
        return flown
    finally:
        pilot.close(reusable)


@dataclass
class _Trace:
    """What an episode has flown so far: the trajectory's columns at 1 s (every state, the commands flown,
    tau, w, energy, reward), the decision times (s) and the first command clipped far outside the box."""

    flight: Flight | None = None
    names: tuple[str, ...] = ()
    columns: dict[str, list[float]] = field(default_factory=dict)
    decision_times: list[float] = field(default_factory=list)
    clipped_note: str | None = None  # told once

    def start(self, flight: Flight) -> None:
        self.flight = flight
        self.names = flight.plant.state_names
        self.columns.update({name: [] for name in self.names})
        for extra in ("pitch_cmd", "roll_cmd", "tau", "w", "energy", "reward"):
            self.columns[extra] = []

    def record(self, reading: FlightObservation) -> None:
        columns = self.columns
        for name in self.names:
            columns[name].append(reading.state[name])
        columns["pitch_cmd"].append(reading.command[0])
        columns["roll_cmd"].append(reading.command[1])
        columns["tau"].append(reading.tau)
        columns["w"].append(reading.updraft)
        columns["energy"].append(reading.energy)
        columns["reward"].append(reading.reward)


def _fly(task: EpisodeTask, pilot: _Local | _Hosted) -> EpisodeRecord:
    trace = _Trace()
    status, end_reason, message = Status.OK, None, None
    try:
        status, end_reason = _fly_to_the_end(task, pilot, trace)
    except ControllerTimeout as fault:
        status, message = Status.TIMEOUT, str(fault)
    except ControllerCrash as fault:
        status, message = Status.CONTROLLER_CRASHED, str(fault)
    except ControllerFault as fault:
        status, message = Status.CONTROLLER_ERROR, str(fault)
    except Exception as error:  # soarbench's own code (simulator, compiled library): not the controller's fault
        status, message = Status.INFRASTRUCTURE_ERROR, _one_line(error)
    if status not in (Status.TIMEOUT, Status.CONTROLLER_CRASHED):  # a killed host has nothing left to tell
        leftover = pilot.finish()
        if leftover is not None:  # threads or processes the controller left running: its fault
            message = "; ".join(filter(None, [leftover, message]))
            if status in (Status.OK, Status.TERMINATED):
                status = Status.CONTROLLER_ERROR
    message = "; ".join(filter(None, [message, trace.clipped_note])) or None
    metrics, versions, failures = _episode_metrics(task, pilot, trace)
    message = "; ".join(filter(None, [message, failures])) or None
    return EpisodeRecord(
        suite=task.suite, scenario_name=task.scenario.name, scenario_digest=task.scenario.digest(),
        scenario=task.scenario.to_dict(), controller=pilot.record_id,
        controller_version=pilot.version, privileged=pilot.privileged, seed=task.seed,
        fidelity=task.fidelity, status=status, end_reason=end_reason, message=message,
        metrics=metrics, trajectory=trace.columns, soarbench_version=soarbench.__version__,
        git_commit=git_commit(), metrics_version=versions,
    )


def _fly_to_the_end(task: EpisodeTask, pilot: _Local | _Hosted, trace: _Trace) -> tuple[str, str | None]:
    """Fly ``task`` with ``pilot`` into ``trace`` until a limit or the horizon: (status, end reason).

    Raises what the pilot raises (:class:`ControllerFault` and its kinds) and what the simulator raises."""
    flight = Flight(task.scenario, task.fidelity, seed=task.seed)
    reading = flight.reset()
    trace.start(flight)
    trace.record(reading)  # t = 0: no command yet (nan), reward 0
    pilot.reset(flight.scenario, task.seed)
    previous_energy = reading.energy
    while True:
        observation = _observation(reading, previous_energy, flight.scenario if pilot.privileged else None)
        command, elapsed = pilot.act(observation)
        trace.decision_times.append(elapsed)
        if trace.clipped_note is None and np.max(np.abs(command - clip_command(command))) > CLIP_WARNING_RAD:
            trace.clipped_note = (f"act at t = {observation.time:g} s returned {command.tolist()} rad, clipped by"
                                  f" more than {CLIP_WARNING_RAD:g} rad to the command box (degrees instead of"
                                  " radians?)")
        previous_energy = reading.energy
        reading = flight.step(command)  # clipped to the plant's box; the record holds what was flown
        trace.record(reading)
        if reading.terminated:
            return Status.TERMINATED, reading.end_reason
        if reading.truncated:
            return Status.OK, "horizon"


def _episode_metrics(task: EpisodeTask, pilot: _Local | _Hosted,
                     trace: _Trace) -> tuple[dict[str, float], dict[str, int], str | None]:
    """(the metrics of what ``trace`` flew, their versions, the note of the metrics that raised, or None)."""
    versions: dict[str, int] = {}
    failures = None
    if trace.flight is not None and trace.names:
        # every registered metric (a plug-in's included); one that raises is NaN and said in the message
        computed = evaluate_metrics(trace.flight.scenario.air, trace.columns, task.scenario.to_dict())
        metrics, versions = {**computed.values, **decision_time_metrics(trace.decision_times)}, computed.versions
        if computed.failures:
            failures = failure_note(computed.failures)
    else:
        metrics = {}
    # flying a plant the controller was not trained for is allowed, and marked in every record
    metrics[OFF_TRAINING_FIDELITY] = off_training_fidelity(pilot.trained, task.fidelity)
    metrics[IN_SAMPLE] = in_sample(pilot.training, task.scenario.digest())  # flown on a training scenario?
    metrics[TIME_BUDGET] = float(task.time_budget_s)
    return metrics, versions, failures


def _record_id(spec: str, controller: Any) -> str:
    """The declared id of ``controller`` built from ``spec`` (:func:`soarbench.controllers.controller_id`);
    the spec where the declaration is refused (``soarbench run`` refuses it before anything flies)."""
    from soarbench.controllers import ControllerLoadError, controller_id

    try:
        return controller_id(spec, controller)
    except ControllerLoadError:
        return spec

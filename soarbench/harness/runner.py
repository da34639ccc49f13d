"""The episode runner: one scenario, one controller, one seed -> one EpisodeRecord.

No autoreset, one explicit seed per episode. The runner drives :class:`soarbench.flight.Flight` with
the controller's commands in rad, records the trajectory at 1 s (every state, the commands flown,
tau, w, energy, reward) and computes the metrics from it afterwards.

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
signal or alarm ever interrupts a call: in an isolated worker (:mod:`soarbench.harness.workers`,
how ``run_tasks`` flies every episode) the parent's watchdog kills the worker at the wall limit; in
this process the call runs to its end and is judged afterwards.
"""

from __future__ import annotations

import math
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

import soarbench
from soarbench.controllers import Controller, Observation, controller_version, is_privileged, trained_fidelities
from soarbench.flight import Flight, FlightObservation, clip_command
from soarbench.harness import workers
from soarbench.harness.metrics import (
    OFF_TRAINING_FIDELITY,
    TIME_BUDGET,
    decision_time_metrics,
    evaluate_metrics,
    failure_note,
    off_training_fidelity,
)
from soarbench.harness.records import EpisodeRecord, Status
from soarbench.model.airframe import GRAVITY
from soarbench.scenarios import Scenario

DEFAULT_TIME_BUDGET_S = 1.0  # per decision: the agent step is 1 s [P], a real autopilot has no more
MAX_TIME_BUDGET_S = 3600.0  # the largest --time-budget: one hour per decision
RESET_BUDGET_FACTOR = 5.0  # reset may take this many decision budgets
WALL_FACTOR, WALL_GRACE_S = 10.0, 1.0  # wall limit = 10 x the CPU budget + 1 s (a machine 10x oversubscribed)
BUILD_WALL_LIMIT_S = 300.0  # building the controller in a worker (loading weights, compiling a plan)
TIMING_METRICS = ("decision_time_ms", "decision_time_max_ms")  # wall-clock: not reproducible
# a command this far outside the plant's box (rad) is noted in the record's message: a controller returning
# degrees (5.0, 30.0) is clipped to the box's corner and would otherwise fly silently wrong [C]
CLIP_WARNING_RAD = 1.0


class ControllerFault(Exception):
    """The controller broke the interface; the message is recorded."""


class ControllerTimeout(ControllerFault):
    """A reset or decision over its time budget; the message names which budget."""


def wall_limit(budget_s: float) -> float:
    """The wall time after which a call of CPU budget ``budget_s`` is ended: 10 x budget + 1 s."""
    return WALL_FACTOR * budget_s + WALL_GRACE_S


def check_time_budget(value: object) -> float:
    """``value`` as a per-decision budget in s, or ValueError naming --time-budget and the range."""
    try:
        budget = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        budget = math.nan
    if not (math.isfinite(budget) and 0.0 < budget <= MAX_TIME_BUDGET_S):
        raise ValueError(f"--time-budget must be a number of seconds in (0, {MAX_TIME_BUDGET_S:g}], got {value!r}")
    return budget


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
        command = np.asarray(output, dtype=float)
    except (TypeError, ValueError):
        raise ControllerFault(f"act() must return (pitch_cmd, roll_cmd) in rad, got {output!r:.80}") from None
    if command.shape != (2,):
        raise ControllerFault(f"act() must return 2 numbers (pitch_cmd, roll_cmd), got shape {command.shape}")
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
        return f"building the controller did not finish within {BUILD_WALL_LIMIT_S:g} s"
    return (f"act at t = {at_time:g} s did not return within {wall_limit(decision):g} s of wall time"
            f" (decision budget {decision:g} s)")


def run_episode(task: EpisodeTask, controller: Controller | None = None,
                make: Callable[[str], Controller] | None = None) -> EpisodeRecord:
    """Fly ``task`` and return its record (never raises for a controller's fault, nor for the simulator's)."""
    from soarbench.controllers import make_controller

    record_id = task.id  # a controller handed in by the caller is stored under the task's name
    if controller is None:
        with workers.watched("build", BUILD_WALL_LIMIT_S):
            controller = (make or make_controller)(task.controller)
        record_id = task.controller_id or _record_id(task.controller, controller)
    privileged = is_privileged(controller)
    names: tuple[str, ...] = ()
    columns: dict[str, list[float]] = {}
    decision_times: list[float] = []
    status, end_reason, message = Status.OK, None, None
    clipped_note: str | None = None  # the first command clipped far outside the box, told once
    flight = None

    def record(reading: FlightObservation) -> None:
        for name in names:
            columns[name].append(reading.state[name])
        columns["pitch_cmd"].append(reading.command[0])
        columns["roll_cmd"].append(reading.command[1])
        columns["tau"].append(reading.tau)
        columns["w"].append(reading.updraft)
        columns["energy"].append(reading.energy)
        columns["reward"].append(reading.reward)

    try:
        flight = Flight(task.scenario, task.fidelity, seed=task.seed)
        reading = flight.reset()
        names = flight.plant.state_names
        columns.update({name: [] for name in names})
        for extra in ("pitch_cmd", "roll_cmd", "tau", "w", "energy", "reward"):
            columns[extra] = []
        record(reading)  # t = 0: no command yet (nan), reward 0
        # a controller that plans (an optimiser) may declare longer budgets; its decision times are recorded
        decision_budget = max(task.time_budget_s, float(getattr(controller, "decision_time_budget_s", 0.0)))
        reset_budget = max(task.time_budget_s * RESET_BUDGET_FACTOR,
                           float(getattr(controller, "reset_time_budget_s", 0.0)))
        _call("reset", reset_budget, 0.0, controller.reset,
              flight.scenario if privileged else _public(flight.scenario), task.seed)
        previous_energy = reading.energy
        while True:
            observation = _observation(reading, previous_energy, flight.scenario if privileged else None)
            output, elapsed = _call("act", decision_budget, observation.time, controller.act, observation)
            decision_times.append(elapsed)
            command = _checked_command(output)
            if clipped_note is None and np.max(np.abs(command - clip_command(command))) > CLIP_WARNING_RAD:
                clipped_note = (f"act at t = {observation.time:g} s returned {command.tolist()} rad, clipped by"
                                f" more than {CLIP_WARNING_RAD:g} rad to the command box (degrees instead of radians?)")
            previous_energy = reading.energy
            reading = flight.step(command)  # clipped to the plant's box; the record holds what was flown
            record(reading)
            if reading.terminated:
                status, end_reason = Status.TERMINATED, reading.end_reason
                break
            if reading.truncated:
                end_reason = "horizon"
                break
    except ControllerTimeout as fault:
        status, message = Status.TIMEOUT, str(fault)
    except ControllerFault as fault:
        status, message = Status.CONTROLLER_ERROR, str(fault)
    except Exception as error:  # soarbench's own code (simulator, compiled library): not the controller's fault
        status, message = Status.INFRASTRUCTURE_ERROR, _one_line(error)
    message = "; ".join(filter(None, [message, clipped_note])) or None
    versions: dict[str, int] = {}
    if flight is not None and names:
        # every registered metric (a plug-in's included); one that raises is NaN and said in the message
        computed = evaluate_metrics(flight.scenario.air, columns, task.scenario.to_dict())
        metrics, versions = {**computed.values, **decision_time_metrics(decision_times)}, computed.versions
        if computed.failures:
            message = "; ".join(filter(None, [message, failure_note(computed.failures)]))
    else:
        metrics = {}
    # flying a plant the controller was not trained for is allowed, and marked in every record
    metrics[OFF_TRAINING_FIDELITY] = off_training_fidelity(trained_fidelities(controller), task.fidelity)
    metrics[TIME_BUDGET] = float(task.time_budget_s)
    return EpisodeRecord(
        suite=task.suite, scenario_name=task.scenario.name, scenario_digest=task.scenario.digest(),
        scenario=task.scenario.to_dict(), controller=record_id,
        controller_version=controller_version(controller), privileged=privileged, seed=task.seed,
        fidelity=task.fidelity, status=status, end_reason=end_reason, message=message,
        metrics=metrics, trajectory=columns, soarbench_version=soarbench.__version__,
        git_commit=git_commit(), metrics_version=versions,
    )


def _record_id(spec: str, controller: Controller) -> str:
    """The declared id of ``controller`` built from ``spec`` (:func:`soarbench.controllers.controller_id`);
    the spec where the declaration is refused (``soarbench run`` refuses it before anything flies)."""
    from soarbench.controllers import ControllerLoadError, controller_id

    try:
        return controller_id(spec, controller)
    except ControllerLoadError:
        return spec


def _public(scenario: Scenario) -> Scenario:
    """What a non-privileged controller may know of the scenario: limits, horizon, start; not the air."""
    from dataclasses import replace

    from soarbench.atmosphere import Air

    return replace(scenario, air=Air())

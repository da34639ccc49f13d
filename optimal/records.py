"""One planned task solved, or taken from the shipped file, as results-store records (one per target).

Three references (SPEC 2), each stored under its own controller name, privileged (they know the air):

* ``optimal-interface``: :func:`soarbench.optimal.interface.interface_optimal` (through
  :func:`soarbench.optimal.solve.solve_interface`).
  Its optimal command sequence is then *flown* through the harness (:func:`soarbench.harness.runner.run_episode`)
  by a replaying controller (:class:`ReplayCommands`), so its record has exactly the episode's trajectory and
  metrics, computed by the same code as every other controller's;
* ``optimal-airframe``: :func:`soarbench.optimal.airframe.airframe_optimal` (3-DOF point mass, continuous
  controls); its record holds the re-simulated trajectory on the control grid (``t`` says when);
* ``steady-circling``: :func:`soarbench.optimal.circling.steady_circling` for each thermal of the scenario at the
  start altitude, the best one kept. Its ``energy_gain_J_per_kg`` is g x climb x horizon, the energy a
  glider already centred at t = 0 would gain: E_circling - E_interface is "what getting there cost".
  A scenario without a thermal has none.

A reference that did not solve (no converged start, a re-simulation gap over 0.5 % of |dE|, a 3-DOF
grid that did not converge) is stored with status ``solver_failure`` and IPOPT's status in the
message; it never carries an energy.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Callable, Iterator, Sequence

import numpy as np

import soarbench
from soarbench.atmosphere import thermals_of
from soarbench.harness.metrics import decision_time_metrics, evaluate_metrics, failure_note
from soarbench.harness.records import EpisodeRecord, Status
from soarbench.harness.runner import EpisodeTask, git_commit, run_episode
from soarbench.model.airframe import GRAVITY
from soarbench.optimal.estimate import estimate
from soarbench.optimal.interface import is_clairvoyant
from soarbench.optimal.names import AIRFRAME, CIRCLING, FIDELITY, INTERFACE, reference_version
from soarbench.optimal.plan import ReferenceTask
from soarbench.optimal.result import ReferenceResult
from soarbench.optimal.shipped import result_of
from soarbench.optimal.solve import mirror_result, parallel_nodes, solve_interface
from soarbench.scenarios import Scenario

REPLAY_BUDGET_S = 60.0  # s per decision of the replaying controller (it only looks up a list)


class ReplayCommands:
    """Fly a fixed sequence of (theta_cmd, phi_cmd) in rad, one per 1 s step (then hold the last).

    The way the interface reference's commands become an episode of the harness; privileged, since
    the sequence was optimised knowing the air.
    """

    privileged = True

    def __init__(self, commands: Sequence[tuple[float, float]], name: str = INTERFACE, version: str = "") -> None:
        self.commands = [(float(a), float(b)) for a, b in commands]
        self.name, self.version = name, version or reference_version(name)
        self._step = 0

    def reset(self, scenario: Scenario, seed: int) -> None:
        self._step = 0

    def act(self, observation) -> tuple[float, float]:
        command = self.commands[min(self._step, len(self.commands) - 1)]
        self._step += 1
        return command


def _record(task: ReferenceTask, target: tuple[str, int, str], status: str, message: str | None,
            metrics: dict[str, float], trajectory: dict[str, list[float]], end_reason: str | None,
            metrics_version: dict[str, int] | None = None) -> EpisodeRecord:
    suite, seed, name = target
    return EpisodeRecord(
        suite=suite, scenario_name=name, scenario_digest=task.scenario.digest(),
        scenario=task.scenario.to_dict(), controller=task.reference,
        controller_version=reference_version(task.reference), privileged=True, seed=seed,
        fidelity=FIDELITY, status=status, end_reason=end_reason, message=message,
        metrics=metrics, trajectory=trajectory, soarbench_version=soarbench.__version__, git_commit=git_commit(),
        metrics_version=metrics_version or {})


def solver_metrics(result: ReferenceResult) -> dict[str, float]:
    """A reference solve's numbers for its records' metrics: the NLP's energy gain and its discrepancy from
    the re-simulated flight (J/kg; NaN where there is none), solve time (s), IPOPT iterations, starts tried
    and starts converged."""
    def number(value: float | None) -> float:
        return math.nan if value is None else float(value)

    return {"nlp_energy_gain_J_per_kg": number(result.nlp_energy_gain),
            "discrepancy_J_per_kg": number(result.discrepancy), "solve_time_s": float(result.solve_time_s),
            "ipopt_iterations": float(result.iterations), "starts_tried": float(len(result.starts)),
            "starts_converged": float(sum(s.converged for s in result.starts))}


def _failure_message(result: ReferenceResult) -> str:
    tried = "; ".join(f"{s.label}: {s.ipopt_status}" for s in result.starts)
    return f"{result.status} (IPOPT: {result.ipopt_status}); starts: {tried}"


def _interface_records(task: ReferenceTask, flight: Scenario, result: ReferenceResult | None = None,
                       ) -> list[EpisodeRecord]:
    """The records of an interface solve (``result``; solved here when None): the commands flown."""
    mirrored = False
    if result is None and task.mirror_commands:
        result = mirror_result(flight, np.array(task.mirror_commands).T, task.mirror_energy)
        mirrored = result is not None  # else the multi-start below
    warmed = False
    if result is None:
        result, warmed = solve_interface(flight, task.starts, task.warm_name, task.warm_commands, task.openmp,
                                         search_budget=task.search_budget)
    solver = solver_metrics(result)
    records = []
    for target in task.targets:
        suite, seed, name = target
        if not result.ok:
            records.append(_record(task, target, Status.SOLVER_FAILURE, _failure_message(result), solver, {}, None))
            continue
        episode = run_episode(EpisodeTask(suite, dataclasses.replace(task.scenario, name=name), INTERFACE, seed,
                                          "sixdof", REPLAY_BUDGET_S), controller=ReplayCommands(result.commands))
        note = f"IPOPT {result.ipopt_status}; re-simulated {result.energy_gain_J_per_kg:.3f} J/kg"
        note += "".join(f"; {n}" for n in result.notes if n.startswith(("shipped", "global search")))
        note += iterate_note(result)
        if mirrored:
            note += "; the mirror image's optimum, mirrored (y -> -y) and flown, not solved again"
        if warmed:
            note += f"; warm start: {_warm_label(result, task)}, flown here{_beside(result)}"
        if result.clairvoyant:
            note += "; clairvoyant: knows this seed's realised gusts"
        if episode.message:
            note += f"; replay: {episode.message}"
        records.append(dataclasses.replace(episode, metrics={**episode.metrics, **solver}, message=note,
                                           controller_version=reference_version(INTERFACE)))
    return records


def iterate_note(result: ReferenceResult) -> str:
    """'; best flown iterate: ...' where the reference is one of IPOPT's iterates (through turbulence always;
    in smooth air where IPOPT stopped short or passed a better flight), else ''."""
    return "".join(f"; {n}" for n in result.notes if n.startswith("best flown iterate"))


def _warm_label(result: ReferenceResult, task: ReferenceTask) -> str:
    """What the first start of a warm-started solve was (its start's label says)."""
    if any(s.label == "mean-air-optimum" for s in result.starts):
        return "the optimum of this flight in its mean air (turbulence taken out)"
    return f"the optimum of {task.warm_name}, the nearest solved scenario"


def _beside(result: ReferenceResult) -> str:
    """' beside N simple flights, the best from <start>' for a warm start with cold starts beside it, else ''."""
    simple = [s for s in result.starts if not s.label.startswith(("search-", "warm-", "mean-air-optimum"))]
    if not simple:
        return ""
    others = len(simple)
    flown = [s for s in result.starts if s.energy_gain is not None]
    best = max(flown, key=lambda s: s.energy_gain).label if flown else "none"
    return f" beside {others} simple flight{'s' if others > 1 else ''}, the best from {best}"


def airframe_records(task: ReferenceTask, flight: Scenario, result: ReferenceResult | None = None,
                     ) -> list[EpisodeRecord]:
    """The records of an airframe solve (``result``; solved here when None)."""
    from soarbench.optimal.airframe import airframe_optimal

    if result is None:  # no global search here: --starts 0 (the interface's quick way) is one start
        result = airframe_optimal(flight, max(task.starts, 1), openmp=parallel_nodes(flight, task.openmp))
    solver = solver_metrics(result)
    if not result.ok:
        return [_record(task, target, Status.SOLVER_FAILURE, _failure_message(result), solver, {}, None)
                for target in task.targets]
    tr = result.trajectory
    assert tr is not None
    commands = np.array(result.commands)
    trajectory = {"t": list(tr.t), "x": list(tr.x), "y": list(tr.y), "h": list(tr.h),
                  "airspeed": list(tr.airspeed), "energy": list(tr.energy),
                  # the control of each interval, recorded at its end (as the harness records commands)
                  "alpha": [math.nan, *commands[:, 0]], "bank": [math.nan, *commands[:, 1]]}
    # every registered metric, with its version, as the harness computes them for a flown episode
    computed = evaluate_metrics(flight.air, {**trajectory, "pitch_cmd": trajectory["alpha"],
                                             "roll_cmd": trajectory["bank"]}, flight.to_dict())
    metrics = {**computed.values, **decision_time_metrics([]), **solver}
    note = (f"3-DOF point mass, (alpha, bank) every {result.control_interval_s:g} s; IPOPT {result.ipopt_status};"
            f" {'; '.join(result.notes)}")
    if result.notes and result.notes[0].startswith("shipped"):  # the shipped note holds the solve's own notes
        note = f"3-DOF point mass, (alpha, bank) every {result.control_interval_s:g} s; {result.notes[0]}"
    if result.clairvoyant:
        note += "; clairvoyant: knows this seed's realised gusts"
    if computed.failures:
        note += f"; {failure_note(computed.failures)}"
    return [_record(task, target, Status.OK, note, metrics, trajectory, "horizon", computed.versions)
            for target in task.targets]


def _circling_records(task: ReferenceTask, flight: Scenario) -> list[EpisodeRecord]:
    from soarbench.optimal.circling import steady_circling

    s = flight
    best = max((steady_circling(c, s.airframe, altitude=s.start.h, min_airspeed=s.min_airspeed,
                                max_airspeed=s.max_airspeed) for c in thermals_of(flight.air)),  # plan(): >= 1
               key=lambda r: r.climb_rate)
    metrics = {
        "energy_gain_J_per_kg": GRAVITY * best.climb_rate * s.horizon,
        "mean_climb_rate_m_s": best.climb_rate, "bank_rad": best.bank, "airspeed_m_s": best.airspeed,
        "circle_radius_m": best.radius, "sink_rate_m_s": best.sink_rate, "updraft_m_s": best.updraft,
        "load_factor": best.load_factor,
    }
    note = (f"centred steady circle at h = {s.start.h:g} m: climb {best.climb_rate:.3f} m/s at bank "
            f"{math.degrees(best.bank):.1f} deg, {best.airspeed:.2f} m/s, r = {best.radius:.1f} m"
            f" (limit: {best.active_limit}); energy = g x climb x {s.horizon:g} s")
    return [_record(task, target, Status.OK, note, metrics, {}, "horizon") for target in task.targets]


_SOLVERS: dict[str, Callable[[ReferenceTask, Scenario], list[EpisodeRecord]]] = {
    INTERFACE: _interface_records, AIRFRAME: airframe_records, CIRCLING: _circling_records,
}


def solve_task(task: ReferenceTask) -> list[EpisodeRecord]:
    """Solve one task and return one record per target (a picklable top-level function for executors).

    With ``task.progress`` it first writes its estimate (:func:`estimate`), then IPOPT's progress every
    ``task.progress`` iterations (:func:`soarbench.optimal._compile.reporting`), each line naming the task: in a worker
    of ``-j N`` too, whose output is the command's."""
    flight = task.scenario.with_seed(task.air_seed)
    with solve_reporting(task, task.progress):
        return _SOLVERS[task.reference](task, flight)


@contextlib.contextmanager
def solve_reporting(task: ReferenceTask, every: int) -> Iterator[None]:
    """Around ``task``'s solve: its estimate first, then IPOPT's progress every ``every`` iterations, each line
    prefixed with the reference and scenario (nothing where ``every`` is 0, or for steady circling)."""
    if not every or task.reference == CIRCLING:
        yield
        return
    from soarbench.optimal._compile import report, reporting

    seed = f" seed {task.air_seed}" if is_clairvoyant(task.scenario) else ""
    with reporting(f"{task.reference} {task.targets[0][2]}{seed}", every):
        report(estimate(task))
        yield


def from_shipped(task: ReferenceTask, entry: dict) -> list[EpisodeRecord]:
    """The records of ``task`` from its shipped entry, its commands re-flown (raises RefusedReference)."""
    flight = task.scenario.with_seed(task.air_seed)
    result = result_of(entry, flight)
    tried = {"starts_tried": float(entry["starts_tried"]), "starts_converged": float(entry["starts_converged"])}
    if not result.ok:
        return [_record(task, target, Status.SOLVER_FAILURE, f"{entry['how']} (shipped reference)",
                        {**solver_metrics(result), **tried}, {}, None) for target in task.targets]
    records = (_interface_records if task.reference == INTERFACE else airframe_records)(task, flight, result)
    return [dataclasses.replace(r, metrics={**r.metrics, **tried}) for r in records]

"""The optimal-control references as results-store records, so every report scores against them.

Three references (SPEC 2), each stored under its own controller name, privileged (they know the air):

* ``optimal-interface``: :func:`optimal.interface.interface_optimal`. Its optimal command sequence is
  then *flown* through the harness (:func:`soarbench.harness.runner.run_episode`) by a replaying
  controller, so its record has exactly the episode's trajectory and metrics, computed by the same code
  as every other controller's;
* ``optimal-airframe``: :func:`optimal.airframe.airframe_optimal` (3-DOF point mass, continuous
  controls); its record holds the re-simulated trajectory on the control grid (``t`` says when);
* ``steady-circling``: :func:`optimal.circling.steady_circling` for each thermal of the scenario at the
  start altitude, the best one kept. Its ``energy_gain_J_per_kg`` is g x climb x horizon, the energy a
  glider already centred at t = 0 would gain: E_circling - E_interface is "what getting there cost".
  A scenario without a thermal has none.

A reference that did not solve (no converged start, a re-simulation gap over 0.5 % of |dE|, a 3-DOF
grid that did not converge) is stored with status ``solver_failure`` and IPOPT's status in the
message; it never carries an energy.

Caching: the version of a reference record is a hash of the soarbench and reference versions and the
plant's integration settings (:func:`reference_version`), so a stored reference is reused only for the
model it was solved on. A scenario without turbulence is solved once for all its seeds and every suite
that holds it (the digest is the same); with turbulence, once per seed: the reference knows that
seed's realised gusts (clairvoyant).

Warm starts (interface): the mirror image (y -> -y) of a solved flight flies its partner's optimum
mirrored, not solved again. Every other solve has a neighbour fixed by the plan: the nearest interface
flight before it with the same air structure, airframe, horizon and limits (:func:`neighbours`). Once
that one is solved, its optimum is flown here as one start more, before the cold multi-start's
simple flights (:func:`optimal.guesses.candidate_guesses`, :func:`optimal.guesses.pick_starts`), so it
can only raise the reference above the one solved without it. A flight waits for the solve it
starts from, so the result does not depend on how many jobs run or on a run being resumed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import math
from collections import defaultdict
from collections.abc import Callable, Collection, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import soarbench
from optimal._compile import report
from optimal.guesses import (
    candidate_guesses,
    fly,
    mean_air,
    pick_starts,
    point_mass_path,
    rolled_guess,
)
from optimal.interface import fly_commands, interface_optimal, is_clairvoyant
from optimal.result import OPTIMAL_VERSION, REFERENCE_EPOCH, ReferenceResult, model_version
from optimal.search import SearchResult, search, search_runs
from optimal.shipped import SHIPPED_FILE, RefusedReference, ShippedKey, load_entries, result_of, verify_tolerance
from soarbench.atmosphere import thermals_of
from soarbench.harness.metrics import decision_time_metrics, evaluate_metrics, failure_note
from soarbench.harness.records import EpisodeKey, EpisodeRecord, Status
from soarbench.harness.runner import EpisodeTask, git_commit, run_episode
from soarbench.model.airframe import GRAVITY, MODEL_VERSION
from soarbench.model.plant import SUBSTEPS, Fidelity, make_plant
from soarbench.scenarios import Scenario

INTERFACE = "optimal-interface"
AIRFRAME = "optimal-airframe"
CIRCLING = "steady-circling"
REFERENCES = (INTERFACE, AIRFRAME, CIRCLING)
REPLAY_BUDGET_S = 60.0  # s per decision of the replaying controller (it only looks up a list)
SEARCH_FAMILIES = ("orbit", "segments")
"""The global search before IPOPT [C]: the orbit law about each thermal and 10 s command segments
(:mod:`optimal.search`); ``ramps`` is left to the attack, so that one family there is new to the solver."""
SEARCH_BUDGET = 3000  # flights per search (differential evolution alone; IPOPT polishes) [C]
SEARCH_SEED = 0  # the solver's search seed; the attack's default is another (optimal.attack.DEFAULT_SEED)


FIDELITY = "sixdof"
"""Every reference is stored as a ``sixdof`` result: it is the ceiling of the benchmark's main (6-DOF)
episodes, and the normalised score pairs records of the same fidelity. The airframe reference's own
model (3-DOF) is named in its ``message``."""


def reference_version(reference: str) -> str:
    """12 hex digits naming what a reference's numbers depend on (module docstring)."""
    settings = {k.value: v for k, v in SUBSTEPS.items()}
    text = f"{REFERENCE_EPOCH}; optimal {OPTIMAL_VERSION}; {reference}; RK4 sub-steps {settings}"
    return hashlib.sha256(text.encode()).hexdigest()[:12]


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


@dataclass(frozen=True)
class ReferenceTask:
    """One solve: a reference on one flight, and the (suite, seed) records it answers.

    ``air_seed`` is the turbulence seed the air is drawn with (for air without turbulence any seed
    gives the same flight; the first target's is used). Each target is (suite, seed, the scenario's
    name in that suite): one flight may have different names in different suites.
    """

    scenario: Scenario
    reference: str
    air_seed: int
    targets: tuple[tuple[str, int, str], ...]
    starts: int = 2
    # interface only: flights per run of the global search before IPOPT (:func:`global_search`; 0: none)
    search_budget: int = SEARCH_BUDGET
    # interface only: the mirror image's optimal commands (as flown there) and energy (J/kg). The dynamics
    # are mirror-symmetric, so mirrored (y -> -y) they are this flight's optimum: flown, not solved again
    mirror_commands: tuple[tuple[float, float], ...] = ()
    mirror_energy: float = math.nan
    # interface only: the optimal commands of the nearest solved scenario of the run (:func:`neighbours`),
    # flown here as a warm start (one start more: :func:`solve_interface`), and that scenario's name
    warm_commands: tuple[tuple[float, float], ...] = ()
    warm_name: str = ""
    # evaluate the NLP's nodes in parallel (OpenMP threads in the compiled NLP; the same numbers, ~0.57x
    # the serial time of one interface solve alone on two cores, ~0.72x of an airframe solve: README, Speed)
    openmp: bool = False
    # write an estimate before the solve and a progress line every this many IPOPT iterations (0: silent)
    progress: int = 0

    def keys(self) -> list[EpisodeKey]:
        version = reference_version(self.reference)
        return [EpisodeKey(self.scenario.digest(), self.reference, version, seed, FIDELITY, suite)
                for suite, seed, _ in self.targets]


def plan(entries: Sequence[tuple[str, Scenario, Sequence[int]]], references: Sequence[str] = REFERENCES,
         starts: int = 2, search_budget: int = SEARCH_BUDGET) -> list[ReferenceTask]:
    """Group (suite, scenario, seeds) entries into the fewest solves (module docstring's caching)."""
    for name in references:
        if name not in REFERENCES:
            raise ValueError(f"reference must be one of {', '.join(REFERENCES)}, got {name!r}")
    groups: dict[tuple[str, str, int | None], list[tuple[str, int, str]]] = defaultdict(list)
    scenarios: dict[str, Scenario] = {}
    for suite, scenario, seeds in entries:
        digest = scenario.digest()
        scenarios[digest] = scenario
        turbulent = is_clairvoyant(scenario)
        has_thermal = bool(thermals_of(scenario.air))
        for name in references:
            if name == CIRCLING and not has_thermal:
                continue  # no thermal, no steady-circling limit: nothing to store
            for seed in seeds:
                groups[(digest, name, int(seed) if turbulent else None)].append((suite, int(seed), scenario.name))
    tasks = []
    for (digest, name, seed), targets in groups.items():
        air_seed = seed if seed is not None else targets[0][1]
        tasks.append(ReferenceTask(scenarios[digest], name, air_seed, tuple(dict.fromkeys(targets)), starts,
                                   search_budget))
    return tasks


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


def _solver_metrics(result: ReferenceResult) -> dict[str, float]:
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
    solver = _solver_metrics(result)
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
        note += _iterate_note(result)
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


def _iterate_note(result: ReferenceResult) -> str:
    """'; best flown iterate: ...' where the reference is one of IPOPT's iterates (through turbulence), else ''."""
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


def global_search(flight: Scenario, budget: int = SEARCH_BUDGET) -> list[SearchResult]:
    """The solver's global search on ``flight`` (its air as drawn): one differential evolution of
    ``budget`` flights per run of :data:`SEARCH_FAMILIES` (:func:`optimal.search.search_runs`), through
    the batched plant, each best flight confirmed by :func:`optimal.interface.fly_commands`."""
    found = []
    for family, thermal in search_runs(flight, SEARCH_FAMILIES):
        result = search(flight, family, budget, SEARCH_SEED, thermal=thermal, polish=False)
        report(f"global search {family}{f' about thermal {thermal}' if family == 'orbit' else ''}:"
               f" {result.energy_gain_J_per_kg:+.1f} J/kg{'' if result.survived else ' (ended at a limit)'},"
               f" {result.flights} flights, {result.wall_s:.0f} s")
        found.append(result)
    return found


def _found(result: SearchResult) -> str:
    """'orbit (thermal 0) +879.6 J/kg in 2983 flights': what one search found, for the stored note."""
    thermal = f" (thermal {result.settings['thermal']})" if result.family == "orbit" else ""
    ended = "" if result.survived else " ended at a limit"
    return f"{result.family}{thermal} {result.energy_gain_J_per_kg:+.1f} J/kg{ended} in {result.flights} flights"


def search_note(found: Sequence[SearchResult]) -> str:
    """One line of evidence: each search's family, budget, seed, best flight and flights flown (no seconds:
    a stored note is the same for the same solve, so an export writes the same bytes)."""
    if not found:
        return "global search: none (--search-budget 0)"
    budgets = ", ".join(sorted({str(r.settings["budget"]) for r in found}))
    return (f"global search (differential evolution, seed {SEARCH_SEED}, {budgets} flights per run): "
            + "; ".join(_found(r) for r in found))


def search_result(flight: Scenario, best: SearchResult, outcomes: Sequence, note: str) -> ReferenceResult:
    """The interface reference as the search's own flight: where no IPOPT start ended above it."""
    plant = make_plant(Fidelity.SIXDOF, flight.air, flight.airframe)
    commands = np.asarray(best.commands, dtype=float)
    gain, inside, trajectory = fly_commands(plant, flight, commands)
    return ReferenceResult(kind="interface", scenario_name=flight.name, scenario_digest=flight.digest(), status="ok",
                           ipopt_status=f"search flight ({best.family})", energy_gain_J_per_kg=gain,
                           nlp_energy_gain=gain, discrepancy=0.0,
                           commands=tuple((float(a), float(b)) for a, b in commands.T),
                           command_names=("pitch_cmd", "roll_cmd"), control_interval_s=1.0, trajectory=trajectory,
                           solve_time_s=0.0, iterations=0, starts=tuple(outcomes),
                           clairvoyant=is_clairvoyant(flight), notes=(note,),
                           model_version=model_version(plant, "interface: a global search's flight"))


def solve_interface(flight: Scenario, starts: int, warm_name: str = "",
                    warm_commands: Sequence[tuple[float, float]] = (),
                    openmp: bool = False, search_budget: int = SEARCH_BUDGET) -> tuple[ReferenceResult, bool]:
    """The interface reference of ``flight``: the best of a global search and IPOPT from every start.

    First :func:`global_search` (``search_budget`` flights per run; 0: none); its best surviving flight is
    IPOPT's first start (the polish), then ``warm_commands`` (the optimum of ``warm_name``) flown here, if
    given, then ``starts`` simple flights (:func:`optimal.guesses.pick_starts`). Through turbulence (no
    neighbour: :func:`neighbour_distance`) the first of the ``starts`` is the flight's own optimum in its mean
    air (:func:`mean_air_optimum`), designed as a start for that flight. Where no IPOPT start ends above the
    search's flight, that flight is the reference. ``openmp``: the nodes in parallel
    (:func:`optimal.interface.interface_optimal`), in air without turbulence. Returns (the result, whether a
    start was such a known optimum)."""
    plant = make_plant(Fidelity.SIXDOF, flight.air, flight.airframe)
    parallel = _parallel_nodes(flight, openmp)
    found = global_search(flight, search_budget) if search_budget > 0 else []
    survivors = [r for r in found if r.survived]
    best_search = max(survivors, key=lambda r: r.energy_gain_J_per_kg) if survivors else None
    chosen = [_flown_guess(flight, best_search.commands, f"search-{best_search.family}")] if best_search else []
    known = False
    if warm_commands:
        chosen.append(_flown_guess(flight, np.array(warm_commands, dtype=float).T, f"warm-{warm_name}"))
        known = True
    elif is_clairvoyant(flight):
        # through turbulence: first the same flight's optimum in its mean air (continuation), then the
        # best starts-1 simple flights, as the airframe reference does. Flown through the gusts it may be
        # worse than a simple flight (paper-t6 seed 0: -929 J/kg against optimised TD3's -713, both
        # outside the limits) and still the better start: IPOPT climbs from it to a gain
        calm = mean_air_optimum(flight, openmp=openmp)
        if calm is not None:
            chosen.append(_flown_guess(flight, calm, "mean-air-optimum"))
            known = True
            starts -= 1  # in place of one simple flight
    # a warm start only adds to the cold multi-start: solved up from w_max = 2 with warm starts alone,
    # paper-t4 followed a poorer optimum (0.2-0.9 % below the cold optima at w_max = 3-8)
    cold = pick_starts(candidate_guesses(plant, flight), max(starts, 0 if chosen else 1))
    result = interface_optimal(flight, [*chosen, *cold], openmp=parallel)
    note = search_note(found)
    # a tie is the search's flight itself (IPOPT's iterate 0 is its start): stored as the search's
    if best_search is not None and (not result.ok or result.energy_gain_J_per_kg <= best_search.energy_gain_J_per_kg):
        return search_result(flight, best_search, result.starts, note), known
    return dataclasses.replace(result, notes=(*result.notes, note)), known


def _parallel_nodes(flight: Scenario, openmp: bool) -> bool:
    """``openmp`` for a flight without turbulence, for the interface and the airframe NLPs alike; through
    turbulence the nodes stay serial: parallel nodes were measured on a thermal's NLP only, and each
    seed's NLP would need its own -fopenmp build (~2 min each for paper-t6's interface NLP)."""
    return openmp and not is_clairvoyant(flight)


_MEAN_AIR_OPTIMA: dict[str, np.ndarray | None] = {}


def mean_air_optimum(flight: Scenario, starts: int = 2, openmp: bool = False) -> np.ndarray | None:
    """The interface optimum's commands (2, N) of ``flight`` in its mean air (:func:`optimal.guesses.mean_air`),
    solved once per process for all the seeds of a scenario; None if that solve failed."""
    calm = mean_air(flight)
    digest = calm.digest()
    if digest not in _MEAN_AIR_OPTIMA:
        result = interface_optimal(calm, starts, openmp=openmp)
        _MEAN_AIR_OPTIMA[digest] = np.array(result.commands, dtype=float).T if result.ok else None
    return _MEAN_AIR_OPTIMA[digest]


def _commands_fit(a: Scenario, b: Scenario) -> bool:
    """Whether ``b``'s command sequence can fly ``a``: the same airframe, horizon and episode limits."""
    return (a.airframe, a.horizon, a.min_altitude, a.min_airspeed, a.max_airspeed) == (
        b.airframe, b.horizon, b.min_altitude, b.min_airspeed, b.max_airspeed)


def neighbour_distance(a: Scenario, b: Scenario) -> float | None:
    """How far flight ``b`` is from flight ``a``, for warm starts; None where ``b``'s commands cannot
    fly ``a`` (another air structure, airframe, horizon or limits).

    The sum of the start's differences (positions and altitude per 100 m, airspeed per 10 m/s, angles
    in rad) and of the air parameters' relative differences (|a - b| / max(|a|, |b|, 1)) [C].
    None where either flies through turbulence: another seed's gusts are another problem, and such a
    flight starts from its own optimum in its mean air instead (:func:`solve_interface`), so its seeds
    are solved independently (in one wave, in parallel with ``-j``).
    """
    if is_clairvoyant(a) or is_clairvoyant(b):
        return None
    if a.air.structure() != b.air.structure() or not _commands_fit(a, b):
        return None
    sa, sb = a.start, b.start
    heading = math.remainder(sa.heading - sb.heading, 2 * math.pi)
    start = (abs(sa.x - sb.x) / 100 + abs(sa.y - sb.y) / 100 + abs(sa.h - sb.h) / 100
             + abs(sa.airspeed - sb.airspeed) / 10 + abs(heading) + abs(sa.roll - sb.roll) + abs(sa.pitch - sb.pitch))
    pa, pb = a.air.parameter_vector(), b.air.parameter_vector()
    air = np.abs(pa - pb) / np.maximum(1.0, np.maximum(np.abs(pa), np.abs(pb)))
    return float(start + np.sum(air))


def neighbours(tasks: Sequence[ReferenceTask]) -> dict[int, ReferenceTask]:
    """id(interface task) -> the nearest interface task before it in ``tasks`` (:func:`neighbour_distance`;
    the first of equals), whose optimum it starts from once solved. Fixed by the plan alone, so a
    resumed or regenerated run warm-starts every solve from the same neighbour."""
    interface = [t for t in tasks if t.reference == INTERFACE]
    flights = [t.scenario.with_seed(t.air_seed) for t in interface]
    digests = [flight.digest() for flight in flights]  # once each: a digest hashes the whole scenario
    found = {}
    for i, task in enumerate(interface):
        best = None
        for j in range(i):
            if digests[j] == digests[i]:
                continue
            distance = neighbour_distance(flights[i], flights[j])
            if distance is not None and (best is None or distance < best[0]):
                best = (distance, interface[j])
        if best is not None:
            found[id(task)] = best[1]
    return found


def mirror_result(flight: Scenario, mirror_commands: np.ndarray, energy: float) -> ReferenceResult | None:
    """The interface reference of ``flight`` from its mirror image's optimum: ``mirror_commands`` (2, N)
    as flown there, mirrored (bank negated), and the ``energy`` they gained (J/kg).

    Flown through ``Plant.step``; None unless the flight stays within limits and gains the mirror's
    ``energy`` to 1e-6 of |dE| (an airframe that is not mirror-symmetric would fail this).
    """
    commands = np.asarray(mirror_commands, dtype=float) * np.array([[1.0], [-1.0]])
    plant = make_plant(Fidelity.SIXDOF, flight.air, flight.airframe)
    gain, inside, trajectory = fly_commands(plant, flight, commands)
    if not (inside and abs(gain - energy) <= 1e-6 * max(abs(energy), 1.0)):
        return None
    return ReferenceResult(kind="interface", scenario_name=flight.name, scenario_digest=flight.digest(), status="ok",
                           ipopt_status="mirror image", energy_gain_J_per_kg=gain, nlp_energy_gain=energy,
                           discrepancy=abs(gain - energy), commands=tuple((float(a), float(b)) for a, b in commands.T),
                           command_names=("pitch_cmd", "roll_cmd"), control_interval_s=1.0, trajectory=trajectory,
                           solve_time_s=0.0, iterations=0, starts=(), clairvoyant=is_clairvoyant(flight),
                           model_version=model_version(plant, "interface: the mirror image's optimum"))


def _flown_guess(flight: Scenario, commands: np.ndarray, label: str):
    """A start for the interface NLP: ``commands`` (2, >= N) flown through the 6-DOF plant of ``flight``."""
    plant_commands = commands[:, : flight.steps]
    plant = make_plant(Fidelity.SIXDOF, flight.air, flight.airframe)
    rolled, states = fly(plant, flight, lambda state, k, c=plant_commands: c[:, k])
    direction = int(np.sign(np.mean(rolled[1]))) or 1
    return rolled_guess(plant, flight, label, direction, rolled, states)


def _airframe_records(task: ReferenceTask, flight: Scenario, result: ReferenceResult | None = None,
                      ) -> list[EpisodeRecord]:
    """The records of an airframe solve (``result``; solved here when None)."""
    from optimal.airframe import airframe_optimal

    if result is None:  # no global search here: --starts 0 (the interface's quick way) is one start
        result = airframe_optimal(flight, max(task.starts, 1), openmp=_parallel_nodes(flight, task.openmp))
    solver = _solver_metrics(result)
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
    from optimal.circling import steady_circling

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
    INTERFACE: _interface_records, AIRFRAME: _airframe_records, CIRCLING: _circling_records,
}


def solve(task: ReferenceTask) -> list[EpisodeRecord]:
    """Solve one task and return one record per target (a picklable top-level function for executors).

    With ``task.progress`` it first writes its estimate (:func:`estimate`), then IPOPT's progress every
    ``task.progress`` iterations (:func:`optimal._compile.reporting`), each line naming the task: in a worker
    of ``-j N`` too, whose output is the command's."""
    flight = task.scenario.with_seed(task.air_seed)
    with _reported(task, task.progress):
        return _SOLVERS[task.reference](task, flight)


@contextlib.contextmanager
def _reported(task: ReferenceTask, every: int) -> Iterator[None]:
    """Around ``task``'s solve: its estimate first, then IPOPT's progress every ``every`` iterations, each line
    prefixed with the reference and scenario (nothing where ``every`` is 0, or for steady circling)."""
    if not every or task.reference == CIRCLING:
        yield
        return
    from optimal._compile import report, reporting

    seed = f" seed {task.air_seed}" if is_clairvoyant(task.scenario) else ""
    with reporting(f"{task.reference} {task.targets[0][2]}{seed}", every):
        report(estimate(task))
        yield


# Seconds per IPOPT iteration and per node (one 1 s command) of the compiled interface NLP, exact Hessian
# [measured on this 2-core machine]: serial 9.4 ms (8 nodes, 17 iterations in 1.28 s, nothing else running
# on its core) and 9.8 ms (paper-t2, 100 nodes: 138.6 s for 141 iterations, README "Speed"); in parallel
# (--openmp, both cores) 5.9 ms (82.5 s for the same 141). The high end is a busy machine: 22 ms per node
# and iteration measured with three or four other jobs on the two cores (8 nodes, 17 iterations in 3 s).
_INTERFACE_NODE_ITERATION_S = {False: (0.0094, 0.025), True: (0.0059, 0.025)}
# IPOPT iterations of one cold start, air without turbulence: 17 for the 8 s flight above; the shipped
# 100 s references took 31-299 (optimal/data/references.json, ipopt_iterations); the cap is 300
# (interface_optimal's max_iter). The low end is 15 below 50 nodes, 30 from there.
_INTERFACE_ITERATIONS = (15, 300)
_LONG_FLIGHT_NODES, _LONG_FLIGHT_MIN_ITERATIONS = 50, 30
# Through turbulence, per start (100 nodes, README "Speed", paper-t6 and the general suite's Dryden seeds):
# up to 400 limited-memory iterations of ~1.2 s then up to 300 exact ones of ~4.5 s beside another solve;
# the shipped seeds took 407-700 iterations, 1919-2896 s. Per node: 12-15 ms and 40-60 ms.
_TURBULENT_PHASES = ((300, 400, 0.012, 0.015), (10, 300, 0.040, 0.060))
# The airframe reference (2 starts on the 0.5 s grid, then the 0.25 s refinement), per 100 s of horizon:
# 3.8-6.2 s alone, 8-19 s beside other jobs; through turbulence 227-570 s per seed (README "Speed")
_AIRFRAME_PER_100_S = {False: (4.0, 20.0), True: (230.0, 600.0)}
# The global search, CPU seconds per flight and per second of horizon through the batched 6-DOF: 3000 flights
# of 30 s in 6 s in a bell thermal beside two other jobs (6.7e-5); the high end a loaded machine. Through
# Dryden turbulence each step costs ~10x (benchmarks/sim_speed.py).
_SEARCH_S_PER_FLIGHT_SECOND = {False: (6.7e-5, 2e-4), True: (6.7e-4, 2e-3)}


def estimate(task: ReferenceTask) -> str:
    """One line: how long ``task``'s solve should take on a 2-core machine like the one measured (the
    constants above), from its horizon, its air (turbulence or not), its starts and ``task.openmp``;
    building its NLP the first time comes on top (optimal._compile.NLP_BUILD_NOTE)."""
    flight = task.scenario.with_seed(task.air_seed)
    turbulent, nodes = is_clairvoyant(flight), flight.steps
    if task.reference == AIRFRAME:
        low, high = (value * flight.horizon / 100.0 for value in _AIRFRAME_PER_100_S[turbulent])
        how = (f"{flight.horizon:g} s of horizon{', through turbulence' if turbulent else ''}:"
               f" {_AIRFRAME_PER_100_S[turbulent][0]:g}-{_AIRFRAME_PER_100_S[turbulent][1]:g} s per 100 s")
        return f"estimate {_span(low, high)} ({how}), plus building its NLPs the first time"
    if task.mirror_commands:
        return "the mirror image's optimum, mirrored and flown (milliseconds; solved only if it does not fly)"
    starts = max(task.starts + (1 if task.warm_commands else 0) + (1 if task.search_budget else 0), 1)
    runs = len(search_runs(flight, SEARCH_FAMILIES)) if task.search_budget else 0
    search_s = [runs * task.search_budget * flight.horizon * rate for rate in _SEARCH_S_PER_FLIGHT_SECOND[turbulent]]
    searched = (f"; first {runs} global search{'es' if runs > 1 else ''} of {task.search_budget} flights,"
                f" {_span(*search_s)}") if runs else ""
    if turbulent:
        low = starts * sum(lo * nodes * t_lo for lo, _, t_lo, _ in _TURBULENT_PHASES)
        high = starts * sum(hi * nodes * t_hi for _, hi, _, t_hi in _TURBULENT_PHASES)
        how = (f"{starts} start{'s' if starts > 1 else ''} x (up to 400 limited-memory iterations x {nodes} nodes x"
               f" 12-15 ms + up to 300 exact x {nodes} x 40-60 ms), after this flight's optimum in its mean air"
               f" (solved once per scenario) and building this seed's NLPs")
        return f"estimate {_span(low + search_s[0], high + search_s[1])} ({how}{searched})"
    per_node = _INTERFACE_NODE_ITERATION_S[task.openmp]
    fewest = _LONG_FLIGHT_MIN_ITERATIONS if nodes >= _LONG_FLIGHT_NODES else _INTERFACE_ITERATIONS[0]
    low = starts * fewest * nodes * per_node[0]
    high = starts * _INTERFACE_ITERATIONS[1] * nodes * per_node[1]
    how = (f"{starts} start{'s' if starts > 1 else ''} x {fewest}-{_INTERFACE_ITERATIONS[1]}"
           f" IPOPT iterations x {nodes} nodes x {per_node[0] * 1000:.1f}-{per_node[1] * 1000:.0f} ms"
           f" ({'--openmp' if task.openmp else 'serial'})")
    return f"estimate {_span(low + search_s[0], high + search_s[1])} ({how}{searched}), plus building its NLP" \
        " the first time"


def _span(low: float, high: float) -> str:
    """'20 s-3 min' style range of two durations in seconds."""
    def one(seconds: float) -> str:
        return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.0f} min" if seconds < 5400 else \
            f"{seconds / 3600:.1f} h"
    return f"{one(low)}-{one(high)}"


def reference_energies(records: Sequence[EpisodeRecord], reference: str = INTERFACE) -> dict[tuple[str, int], float]:
    """(scenario digest, seed) -> energy gain (J/kg) of the flown ``reference`` records."""
    out = {}
    for r in records:
        if r.controller == reference and r.status in (Status.OK, Status.TERMINATED):
            out.setdefault((r.scenario_digest, int(r.seed)), float(r.metrics["energy_gain_J_per_kg"]))
    return out


@dataclass(frozen=True)
class ReferenceRunSummary:
    planned: int  # solves planned
    skipped: int  # every target already stored
    copied: int  # records copied from the same flight stored under another suite
    solved: int  # interface and airframe references solved (an NLP each); steady circling: ``computed``
    failures: int  # records stored with status solver_failure
    shipped: int = 0  # solves taken from the shipped file after re-flying their commands
    refused: tuple[str, ...] = ()  # one line per shipped entry that did not re-fly to its energy
    not_shipped: tuple[str, ...] = ()  # with solve_missing=False: the NLP solves left undone, one line each
    computed: int = 0  # steady-circling limits computed (not counted in ``solved``, the NLP references)


def run_references(entries: Sequence[tuple[str, Scenario, Sequence[int]]], store,
                   references: Sequence[str] = REFERENCES, jobs: int = 1, executor: str = "local", starts: int = 2,
                   on_task: Callable[[ReferenceTask], None] | None = None,
                   shipped: str | Path | None = SHIPPED_FILE, solve_missing: bool = True,
                   openmp: bool = False, progress: int = 0,
                   search_budget: int = SEARCH_BUDGET) -> ReferenceRunSummary:
    """Compute and store every reference of ``entries`` (suite, scenario, seeds) not stored yet.

    Resume = rerun: a task whose records are all in ``store`` is skipped; a record of the same flight
    (digest, reference, version, seed) stored under another suite is copied, not re-solved. A solve
    in the ``shipped`` file (:mod:`optimal.shipped`; None: solve everything) is taken from it once
    its commands re-fly to its energy, and refused (listed in ``refused``, nothing stored) otherwise.
    With ``solve_missing=False`` an interface or airframe reference that is not shipped is not solved
    either, only listed (``not_shipped``); the steady-circling limit (milliseconds) is always computed.
    ``openmp``: each NLP (interface and airframe) evaluates its nodes in parallel (faster where one solve
    runs at a time; through turbulence the nodes stay serial). ``progress``: each solve writes its estimate
    and a line every ``progress`` IPOPT iterations (:func:`solve`; 0: silent).
    """
    from soarbench.harness.executors import execute

    planned = plan(entries, references, starts, search_budget)
    tasks = [dataclasses.replace(task, openmp=openmp, progress=progress) for task in planned]
    stored = store.keys()
    by_flight = {(k.scenario_digest, k.controller, k.controller_version, k.seed): k for k in stored}
    todo, skipped, copied, solved, failures, from_file, refused, not_shipped = [], 0, 0, 0, 0, 0, [], []
    shipped_entries = {} if shipped is None else load_entries(shipped)
    for task in tasks:
        missing = [k for k in task.keys() if k not in stored]
        if not missing:
            skipped += 1
            if on_task is not None:
                on_task(task)
            continue
        names = {(suite, seed): name for suite, seed, name in task.targets}
        copies = []
        for key in missing:
            found = by_flight.get((key.scenario_digest, key.controller, key.controller_version, key.seed))
            if found is None:
                break
            source = store.records(suite=found.suite, controller=found.controller, with_trajectories=True)
            match = next(r for r in source if r.key == found)
            copies.append(dataclasses.replace(match, suite=key.suite, scenario_name=names[(key.suite, key.seed)]))
        if len(copies) == len(missing):
            store.write(copies)
            copied += len(copies)
            if on_task is not None:
                on_task(task)
            continue
        entry = shipped_entries.get(shipped_key(task))
        if entry is not None:
            try:
                records = from_shipped(task, entry)
            except RefusedReference as refusal:
                refused.append(str(refusal))
            else:
                store.write([r for r in records if r.key not in stored])
                from_file += 1
                failures += sum(r.status == Status.SOLVER_FAILURE for r in records)
            if on_task is not None:
                on_task(task)
            continue
        if not solve_missing and task.reference != CIRCLING:
            suite, seed, name = task.targets[0]
            seeds = "" if not is_clairvoyant(task.scenario) else f" seed {task.air_seed}"
            not_shipped.append(f"{task.reference} of {suite}/{name}{seeds}: not shipped, not solved")
            if on_task is not None:
                on_task(task)
            continue
        todo.append(task)

    task_of = {task.keys()[0]: task for task in todo}  # a solve's records come back in its targets' order

    computed = 0

    def keep(records: list[EpisodeRecord]) -> None:
        nonlocal solved, failures, computed
        store.write([r for r in records if r.key not in stored])
        if records[0].controller == CIRCLING:
            computed += 1
        else:
            solved += 1
        failures += sum(r.status == Status.SOLVER_FAILURE for r in records)
        if on_task is not None:
            on_task(task_of[records[0].key])

    # an interface flight whose mirror image or nearest neighbour is solved in this run waits for it,
    # then flies the mirror's optimum mirrored or starts from the neighbour's (_warm_started)
    nearest = neighbours(tasks)
    for level in _levels(todo, nearest):
        keys = store.keys()
        wave = [_warm_started(store, keys, task, nearest.get(id(task))) for task in level]
        task_of.update({task.keys()[0]: task for task in wave})
        execute(wave, solve, keep, jobs=jobs, executor=executor)
    return ReferenceRunSummary(len(tasks), skipped, copied, solved, failures, from_file, tuple(refused),
                               tuple(not_shipped), computed)


def _flight(task: ReferenceTask, scenario: Scenario) -> tuple[str, int | None]:
    """(digest, seed) of ``scenario`` flown as ``task`` flies: the seed only matters with turbulence."""
    return scenario.digest(), task.air_seed if is_clairvoyant(scenario) else None


def _mirror_waves(todo: Sequence[ReferenceTask]) -> tuple[list[ReferenceTask], list[tuple[ReferenceTask, ReferenceTask]]]:  # noqa: E501
    """(tasks to solve first, [(task, its mirror image's task solved first)]): one of each mirror pair waits."""
    interface = {_flight(t, t.scenario): t for t in todo if t.reference == INTERFACE}
    first, mirrors, solved_first = [], [], set()
    for task in todo:
        partner = interface.get(_flight(task, task.scenario.mirrored())) if task.reference == INTERFACE else None
        if partner is not None and id(partner) in solved_first:
            mirrors.append((task, partner))
        else:
            first.append(task)
            solved_first.add(id(task))
    return first, mirrors


def _levels(todo: Sequence[ReferenceTask], nearest: dict[int, ReferenceTask]) -> list[list[ReferenceTask]]:
    """``todo`` in waves: a task comes one wave after the task it starts from (its mirror image's, else
    its neighbour's, when that one is in ``todo``); every dependency is earlier in the plan."""
    first, mirrors = _mirror_waves(todo)
    depends = {id(task): partner for task, partner in mirrors}
    waiting = {id(task) for task in todo}
    for task in first:
        neighbour = nearest.get(id(task))
        if neighbour is not None and id(neighbour) in waiting:
            depends[id(task)] = neighbour
    level: dict[int, int] = {}
    for task in todo:  # in plan order, so a dependency's level is known first
        partner = depends.get(id(task))
        level[id(task)] = 0 if partner is None else level[id(partner)] + 1
    waves: list[list[ReferenceTask]] = [[] for _ in range(max(level.values(), default=-1) + 1)]
    for task in todo:
        waves[level[id(task)]].append(task)
    return waves


def _warm_started(store, keys, task: ReferenceTask, neighbour: ReferenceTask | None) -> ReferenceTask:
    """``task`` with its mirror image's stored optimum, and its ``neighbour``'s, where ``keys`` hold them."""
    if task.reference != INTERFACE:
        return task
    version = reference_version(INTERFACE)
    digest, seed = _flight(task, task.scenario.mirrored())
    if digest != task.scenario.digest():
        key = next((k for k in keys if k.scenario_digest == digest and k.controller == INTERFACE
                    and k.controller_version == version and (seed is None or k.seed == seed)), None)
        found = None if key is None else _stored_optimum(store, key)
        if found is not None:
            task = dataclasses.replace(task, mirror_commands=found[0], mirror_energy=found[1])
    if neighbour is not None and neighbour.keys()[0] in keys:
        found = _stored_optimum(store, neighbour.keys()[0])
        if found is not None:
            task = dataclasses.replace(task, warm_commands=found[0], warm_name=neighbour.targets[0][2])
    return task


def _stored_optimum(store, key: EpisodeKey) -> tuple[tuple[tuple[float, float], ...], float] | None:
    """(commands, energy gain in J/kg) of the stored interface reference ``key``; None unless it solved."""
    record = next((r for r in store.records(suite=key.suite, controller=INTERFACE) if r.key == key), None)
    if record is None or record.status != Status.OK:
        return None
    trajectory = store.trajectory(key)
    commands = tuple(zip(trajectory["pitch_cmd"][1:], trajectory["roll_cmd"][1:], strict=True))
    return commands, float(record.metrics["energy_gain_J_per_kg"])


def shipped_key(task: ReferenceTask) -> ShippedKey:
    """The key of ``task``'s solve in a shipped file (:mod:`optimal.shipped`)."""
    return ShippedKey(task.scenario.digest(), task.air_seed if is_clairvoyant(task.scenario) else None, FIDELITY,
                      task.reference, reference_version(task.reference), MODEL_VERSION)


def from_shipped(task: ReferenceTask, entry: dict) -> list[EpisodeRecord]:
    """The records of ``task`` from its shipped entry, its commands re-flown (raises RefusedReference)."""
    flight = task.scenario.with_seed(task.air_seed)
    result = result_of(entry, flight)
    tried = {"starts_tried": float(entry["starts_tried"]), "starts_converged": float(entry["starts_converged"])}
    if not result.ok:
        return [_record(task, target, Status.SOLVER_FAILURE, f"{entry['how']} (shipped reference)",
                        {**_solver_metrics(result), **tried}, {}, None) for target in task.targets]
    records = (_interface_records if task.reference == INTERFACE else _airframe_records)(task, flight, result)
    return [dataclasses.replace(r, metrics={**r.metrics, **tried}) for r in records]


@dataclass(frozen=True)
class Improvement:
    """One re-solve of a beaten interface reference from a better flight (J/kg)."""

    scenario_name: str
    seed: int
    beaten_by: str
    before: float
    flight: float
    after: float | None  # None: the re-solve did not converge (the flight itself is then not stored)


def improve_interface_references(store, tolerance: float = 1e-3,
                                 on_task: Callable[[Improvement], None] | None = None,
                                 flights: Collection[tuple[str, int]] | None = None,
                                 openmp: bool = False) -> list[Improvement]:
    """Re-solve every stored interface reference that a stored controller flight beats, from that flight.

    A local NLP optimum is not a proof (SPEC 2): when a controller (the clairvoyant ``optimal-mpc``,
    say) gains more than the reference on a deterministic scenario, its flight is a start the
    multi-start did not try. The NLP is solved again from it; a converged, re-simulated result above
    the old one replaces the reference in every suite that holds the flight (same key and version:
    the reference is the best flight the optimiser found). The mirror image's reference, mirrored, is a
    rival flight too. Under turbulence each seed is its own flight (the reference knows its gusts).
    Where this flight's stored airframe reference gains more than its interface reference, its path
    flown by the 6-DOF (:func:`optimal.guesses.tracking_guess`) is a rival too: through turbulence the
    interface reference is only the best flight IPOPT visited, and it can lie far below (the general
    suite's gedeon-dryden-light seed 1: interface 1297.0, airframe 2726.8, tracked 2065.4 J/kg).
    The stored optima of the other flights of the same air structure (:func:`neighbour_distance`), flown
    here, are rivals too: a sweep's neighbour can hold a better optimum (paper-t4: w_max = 4's optimum
    flies 1989.7 J/kg at w_max = 3, whose multi-start reference was 1973.6).
    A stored solver failure is re-solved the same way, from the best rival flight (every flight beats
    no reference), and for a failure the stored optima of every other flight with the same airframe,
    horizon and limits (any air), flown here, are rivals; a converged result replaces the failure record, a
    failed one leaves it stored. ``flights``: only the references of these (scenario digest, seed)
    pairs (the suites and seeds a command names; None: every stored one). ``openmp``: the re-solves
    evaluate their nodes in parallel. Returns what was tried.
    """
    records = store.records()
    references = [r for r in records if r.controller == INTERFACE and r.status == Status.OK]
    failures = [r for r in records if r.controller == INTERFACE and r.status == Status.SOLVER_FAILURE]
    airframe = {(r.scenario_digest, int(r.seed)): r for r in records  # this solver's, on this model
                if r.controller == AIRFRAME and r.status == Status.OK
                and r.controller_version == reference_version(AIRFRAME)}
    solved_flights = [(r, Scenario.from_dict(r.scenario)) for r in references]  # each parsed once, not once per flight
    by_flight: dict[tuple[str, int], list[EpisodeRecord]] = defaultdict(list)
    for r in references + failures:
        if flights is None or (r.scenario_digest, int(r.seed)) in flights:
            by_flight[(r.scenario_digest, int(r.seed))].append(r)
    done: list[Improvement] = []
    for (digest, seed), group in sorted(by_flight.items()):
        scenario = Scenario.from_dict(group[0].scenario)
        solved = group[0].status == Status.OK
        reference = group[0].metrics["energy_gain_J_per_kg"] if solved else -math.inf
        # rival flights: stored controllers on this flight, and the reference of its mirror image
        # (y -> -y; the dynamics are mirror-symmetric, so the mirrored flight gains the same energy)
        mirror = scenario.mirrored().digest()
        rivals = [_Rival(r.metrics["energy_gain_J_per_kg"], functools.partial(_commands_of, store, r), r.controller)
                  for r in records if r.scenario_digest == digest and int(r.seed) == seed
                  and r.fidelity == "sixdof" and r.status == Status.OK  # flew the whole horizon
                  and r.controller not in REFERENCES]
        rivals += [_Rival(r.metrics["energy_gain_J_per_kg"], functools.partial(_commands_of, store, r, mirrored=True),
                          f"{r.controller} of the mirror image")
                   for r in references if r.scenario_digest == mirror and int(r.seed) == seed]
        if not solved:  # a failure: every other stored optimum that can fly here is a start, flown here
            rivals += _transferred(store, scenario.with_seed(seed), references)
        else:  # a local optimum: the stored optima of flights of the same air structure, flown here
            rivals += _transferred(store, scenario.with_seed(seed), [
                r for r, other in solved_flights if neighbour_distance(scenario, other) is not None])
        path = airframe.get((digest, seed))
        if path is not None and path.metrics["energy_gain_J_per_kg"] > reference + tolerance:
            rivals += _tracked(store, scenario.with_seed(seed), path)
        rivals = [r for r in rivals if r.energy > reference + tolerance]
        if not rivals:
            continue
        best = max(rivals, key=lambda rival: rival.energy)
        commands, beaten_by = best.commands(), best.label
        flight = scenario.with_seed(seed)
        result = interface_optimal(flight, [_flown_guess(flight, commands, f"{beaten_by} flight")],
                                   openmp=_parallel_nodes(flight, openmp))
        after = result.energy_gain_J_per_kg if result.ok else None
        outcome = Improvement(group[0].scenario_name, seed, beaten_by, reference, best.energy, after)
        done.append(outcome)
        if after is not None and after > reference:  # a failure (-inf) is replaced by any converged solve
            targets = tuple((r.suite, int(r.seed), r.scenario_name) for r in group)
            task = ReferenceTask(scenario, INTERFACE, seed, targets)
            solver = _solver_metrics(result)
            new = []
            for target in task.targets:
                suite, _, name = target
                episode = run_episode(EpisodeTask(suite, dataclasses.replace(task.scenario, name=name), INTERFACE,
                                                  seed, "sixdof", REPLAY_BUDGET_S),
                                      controller=ReplayCommands(result.commands))
                gusts = "; clairvoyant: knows this seed's realised gusts" if result.clairvoyant else ""
                why = _why_replaced(reference)
                note = (f"IPOPT {result.ipopt_status}; re-simulated {after:.3f} J/kg{gusts}; re-solved from the"
                        f" flight of {beaten_by} ({outcome.flight:.3f} J/kg), {why}{_iterate_note(result)}")
                new.append(dataclasses.replace(episode, metrics={**episode.metrics, **solver}, message=note,
                                               controller_version=reference_version(INTERFACE)))
            store.write(new, replace=True)
        if on_task is not None:
            on_task(outcome)
    return done


def improve_airframe_references(store, tolerance: float = 1e-3,
                                on_task: Callable[[Improvement], None] | None = None,
                                flights: Collection[tuple[str, int]] | None = None,
                                openmp: bool = False) -> list[Improvement]:
    """Re-solve every stored airframe reference that its own interface reference beats, from that flight.

    The converse of the tracked rival of :func:`improve_interface_references`: the point mass flies nearly
    all the 6-DOF flies (not quite: it lacks the pitch-rate lift of a tight turn, so on paper-t2 from
    (-50, -50) it stays 0.4 % below even from the interface optimum's flight), so an interface reference
    far above the airframe one shows the airframe NLP stopped at a poorer local optimum (the general
    suite's bell-dryden-light seed 0: airframe 2325.7, interface 3537.8 J/kg, re-solved 3625.7). The
    6-DOF's flight, seen as the point mass (:func:`optimal.guesses.point_mass_path`), is the only start of
    a new solve; a result above the stored one by more than ``tolerance`` (J/kg; any
    result, for a stored failure) replaces it, and its record says where it came from: in most deterministic
    flights of the general suite the solve finds the stored optimum again. ``flights`` and ``openmp`` as
    there.
    """
    from optimal.airframe import DEFAULT_GRIDS, FlightStart, airframe_optimal

    records = store.records()
    interface = {(r.scenario_digest, int(r.seed)): r for r in records
                 if r.controller == INTERFACE and r.status == Status.OK
                 and r.controller_version == reference_version(INTERFACE)}
    by_flight: dict[tuple[str, int], list[EpisodeRecord]] = defaultdict(list)
    for r in records:
        if (r.controller == AIRFRAME and r.status in (Status.OK, Status.SOLVER_FAILURE)
                and r.controller_version == reference_version(AIRFRAME)
                and (flights is None or (r.scenario_digest, int(r.seed)) in flights)):
            by_flight[(r.scenario_digest, int(r.seed))].append(r)
    done: list[Improvement] = []
    for (digest, seed), group in sorted(by_flight.items()):
        rival = interface.get((digest, seed))
        solved = group[0].status == Status.OK
        before = group[0].metrics["energy_gain_J_per_kg"] if solved else -math.inf
        if rival is None or rival.metrics["energy_gain_J_per_kg"] <= before + tolerance:
            continue
        scenario = Scenario.from_dict(group[0].scenario)
        flight = scenario.with_seed(seed)
        plant = make_plant(Fidelity.SIXDOF, flight.air, flight.airframe)
        path, controls = point_mass_path(plant, flight, _commands_of(store, rival), DEFAULT_GRIDS[0])
        result = airframe_optimal(flight, 1, openmp=_parallel_nodes(flight, openmp),
                                  flights=[FlightStart(f"the flight of {INTERFACE}", path, controls)])
        after = result.energy_gain_J_per_kg if result.ok else None
        flown = rival.metrics["energy_gain_J_per_kg"]
        outcome = Improvement(group[0].scenario_name, seed, INTERFACE, before, flown, after)
        done.append(outcome)
        if after is not None and after > before + tolerance:  # not the same optimum found again
            why = _why_replaced(before)
            result = dataclasses.replace(result, notes=(*result.notes, f"re-solved from the flight of {INTERFACE}"
                                                        f" ({flown:.3f} J/kg), {why}"))
            targets = tuple((r.suite, int(r.seed), r.scenario_name) for r in group)
            store.write(_airframe_records(ReferenceTask(scenario, AIRFRAME, seed, targets), flight, result),
                        replace=True)
        if on_task is not None:
            on_task(outcome)
    return done


def _why_replaced(before: float) -> str:
    """Why a re-solve replaced a stored reference of ``before`` J/kg (-inf: a stored solver failure)."""
    return (f"which beat the multi-start reference ({before:.3f} J/kg)" if math.isfinite(before)
            else "the multi-start having stopped at IPOPT's cap")


@dataclass(frozen=True)
class _Rival:
    """A flight that may start a re-solve: its energy gain here (J/kg), its commands (2, N) when asked
    (read from the store only for the rival chosen), who flew it."""

    energy: float
    commands: Callable[[], np.ndarray]
    label: str


def _commands_of(store, record: EpisodeRecord, mirrored: bool = False) -> np.ndarray:
    """The (pitch, roll) commands (2, N) of a stored six-DOF flight; bank negated for its mirror image."""
    trajectory = store.trajectory(record.key)
    sign = -1.0 if mirrored else 1.0
    return np.array([trajectory["pitch_cmd"][1:], sign * np.asarray(trajectory["roll_cmd"][1:])])


def _transferred(store, flight: Scenario, references: Sequence[EpisodeRecord]) -> list[_Rival]:
    """The stored interface optima of other flights that this one's commands can fly (same airframe, horizon
    and limits; any air), each flown here through ``Plant.step``: those that stay within the limits.

    A failed solve's multi-start only tried simple flights; another scenario's optimum is often a far better
    start (wind-allen-drift, a thermal carried by a 3 m/s wind, is allen-moderate's flight in the air's frame).
    """
    plant = make_plant(Fidelity.SIXDOF, flight.air, flight.airframe)
    digest, rivals, seen = flight.digest(), [], set()
    for record in references:
        if record.scenario_digest == digest or (record.scenario_digest, int(record.seed)) in seen:
            continue
        if not _commands_fit(flight, Scenario.from_dict(record.scenario)):
            continue
        seen.add((record.scenario_digest, int(record.seed)))
        commands = _commands_of(store, record)
        gain, inside, _ = fly_commands(plant, flight, commands)
        if inside:
            rivals.append(_Rival(gain, lambda c=commands: c, f"the optimum of {record.scenario_name}, flown here"))
    return rivals


def _tracked(store, flight: Scenario, record: EpisodeRecord) -> list[_Rival]:
    """The stored airframe reference ``record`` of ``flight``, its path flown by the 6-DOF (none if no
    pursuit of it stays within the limits)."""
    from optimal.airframe import tracked_by_sixdof

    trajectory = store.trajectory(record.key)
    controls = np.array([trajectory["alpha"][1:], trajectory["bank"][1:]], dtype=float)
    guess = tracked_by_sixdof(flight, controls, float(trajectory["t"][1] - trajectory["t"][0]))
    if guess is None:
        return []
    return [_Rival(guess.energy_gain, lambda: guess.commands, f"{AIRFRAME} tracked by the 6-DOF ({guess.label})")]


@dataclass(frozen=True)
class Verification:
    """A fresh solve of a shipped reference (``soarbench optimal --verify``), energies in J/kg."""

    reference: str
    scenario_name: str
    seed: int | None
    shipped: float | None  # None: shipped as a solver failure
    solved: float | None  # None: the fresh solve failed
    agrees: bool
    verdict: str


def verify_shipped(entries: Sequence[tuple[str, Scenario, Sequence[int]]], references: Sequence[str],
                   starts: int = 2, shipped: str | Path = SHIPPED_FILE,
                   on_task: Callable[[Verification], None] | None = None,
                   openmp: bool = False, progress: int = 0,
                   search_budget: int = SEARCH_BUDGET) -> list[Verification]:
    """Solve every shipped reference of ``entries`` again from scratch and compare it with the file.

    A fresh solve agrees when it is within the file's stored relative tolerance of the shipped energy.
    A shipped ceiling that was re-solved from a better flight (``--improve``) may stand above a fresh
    multi-start: that is said, and agrees, as long as the fresh solve does not exceed it. The mirror
    image of a freshly solved scenario is that fresh optimum mirrored, and a neighbour's fresh optimum
    is its warm start, as in :func:`run_references`. ``openmp`` and ``progress`` as there. Nothing is stored.
    """
    from optimal.airframe import airframe_optimal

    file_entries = load_entries(shipped)
    tolerance = verify_tolerance(shipped)
    done = []
    tasks = [t for t in plan(entries, [r for r in references if r in (INTERFACE, AIRFRAME)], starts)
             if shipped_key(t) in file_entries]
    _, mirrors = _mirror_waves(tasks)
    partner_of = {id(task): partner for task, partner in mirrors}
    nearest = neighbours(tasks)
    fresh_results: dict[int, ReferenceResult] = {}
    for task in [task for level in _levels(tasks, nearest) for task in level]:
        entry = file_entries[shipped_key(task)]
        flight = task.scenario.with_seed(task.air_seed)
        # the mirror image and warm start of a fresh solve, as run_references does
        partner = fresh_results.get(id(partner_of.get(id(task))))
        result = None
        if partner is not None and partner.ok:
            result = mirror_result(flight, np.array(partner.commands).T, partner.energy_gain_J_per_kg)
        if result is None and task.reference == INTERFACE:
            neighbour = nearest.get(id(task))
            warm = fresh_results.get(id(neighbour))
            shown = dataclasses.replace(task, openmp=_parallel_nodes(flight, openmp),
                                        warm_commands=warm.commands if warm is not None and warm.ok else ())
            with _reported(shown, progress):
                if warm is not None and warm.ok:
                    result, _ = solve_interface(flight, starts, neighbour.targets[0][2], warm.commands, openmp,
                                                search_budget=search_budget)
                else:
                    result, _ = solve_interface(flight, starts, openmp=openmp, search_budget=search_budget)
        if result is None:
            with _reported(dataclasses.replace(task, openmp=_parallel_nodes(flight, openmp)), progress):
                result = airframe_optimal(flight, starts, openmp=_parallel_nodes(flight, openmp))
        fresh_results[id(task)] = result
        fresh, kept = result.energy_gain_J_per_kg, entry["energy_gain_J_per_kg"]
        seed = entry["seed"]
        if kept is None or fresh is None:
            agrees = kept is None and fresh is None
            verdict = ("both fail" if agrees else f"shipped {'failure' if kept is None else 'ceiling'}, fresh solve"
                       f" {'converges' if kept is None else 'fails'} ({result.status}, IPOPT {result.ipopt_status})")
        else:
            gap = fresh - kept
            allowed = tolerance * max(abs(kept), 1.0)
            improved = "re-solved from" in entry["how"]
            if abs(gap) <= allowed:
                agrees, verdict = True, f"agrees ({gap:+.3f} J/kg)"
            elif gap < 0 and improved:
                agrees, verdict = True, f"fresh multi-start {gap:+.1f} J/kg below; the shipped one was {entry['how']}"
            else:
                agrees = False
                verdict = f"DISAGREES: fresh solve {gap:+.3f} J/kg (tolerance {allowed:.3f})"
        outcome = Verification(task.reference, task.targets[0][2], seed, kept, fresh, agrees, verdict)
        done.append(outcome)
        if on_task is not None:
            on_task(outcome)
    return done

"""The plan of a references run: the solves that answer a run's (suite, scenario, seeds) entries, and their order.

Caching: a scenario without turbulence is solved once for all its seeds and every suite that holds it
(the digest is the same); with turbulence, once per seed: the reference knows that seed's realised
gusts (clairvoyant). A solve's records are keyed by its reference's version
(:func:`soarbench.optimal.names.reference_version`), so a stored one is reused only for the model it was solved on.

Warm starts (interface): the mirror image (y -> -y) of a solved flight flies its partner's optimum
mirrored, not solved again. Every other solve has a neighbour fixed by the plan: the nearest interface
flight before it with the same air structure, airframe, horizon and limits (:func:`neighbours`). Once
that one is solved, its optimum is flown here as one start more, before the cold multi-start's
simple flights (:func:`soarbench.optimal.guesses.candidate_guesses`, :func:`soarbench.optimal.guesses.pick_starts`),
so it
can only raise the reference above the one solved without it. A flight waits for the solve it
starts from (:func:`solve_waves`), so the result does not depend on how many jobs run or on a run being resumed.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from soarbench.atmosphere import thermals_of
from soarbench.harness.records import EpisodeKey
from soarbench.model.airframe import MODEL_VERSION
from soarbench.optimal.interface import is_clairvoyant
from soarbench.optimal.names import CIRCLING, FIDELITY, INTERFACE, REFERENCES, reference_version
from soarbench.optimal.shipped import ShippedKey
from soarbench.optimal.solve import SEARCH_BUDGET
from soarbench.scenarios import Scenario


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
                continue  # no thermal, no steady-circling climb: nothing to store
            for seed in seeds:
                groups[(digest, name, int(seed) if turbulent else None)].append((suite, int(seed), scenario.name))
    tasks = []
    for (digest, name, seed), targets in groups.items():
        air_seed = seed if seed is not None else targets[0][1]
        tasks.append(ReferenceTask(scenarios[digest], name, air_seed, tuple(dict.fromkeys(targets)), starts,
                                   search_budget))
    return tasks


def shipped_key(task: ReferenceTask) -> ShippedKey:
    """The key of ``task``'s solve in a shipped file (:mod:`soarbench.optimal.shipped`)."""
    return ShippedKey(task.scenario.digest(), task.air_seed if is_clairvoyant(task.scenario) else None, FIDELITY,
                      task.reference, reference_version(task.reference), MODEL_VERSION)


def commands_fit(a: Scenario, b: Scenario) -> bool:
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
    if a.air.structure() != b.air.structure() or not commands_fit(a, b):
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


def flight_key(task: ReferenceTask, scenario: Scenario) -> tuple[str, int | None]:
    """(digest, seed) of ``scenario`` flown as ``task`` flies: the seed only matters with turbulence."""
    return scenario.digest(), task.air_seed if is_clairvoyant(scenario) else None


def mirror_waves(todo: Sequence[ReferenceTask]) -> tuple[list[ReferenceTask], list[tuple[ReferenceTask, ReferenceTask]]]:  # noqa: E501
    """(tasks to solve first, [(task, its mirror image's task solved first)]): one of each mirror pair waits."""
    interface = {flight_key(t, t.scenario): t for t in todo if t.reference == INTERFACE}
    first, mirrors, solved_first = [], [], set()
    for task in todo:
        partner = interface.get(flight_key(task, task.scenario.mirrored())) if task.reference == INTERFACE else None
        if partner is not None and id(partner) in solved_first:
            mirrors.append((task, partner))
        else:
            first.append(task)
            solved_first.add(id(task))
    return first, mirrors


def solve_waves(todo: Sequence[ReferenceTask], nearest: dict[int, ReferenceTask]) -> list[list[ReferenceTask]]:
    """``todo`` in waves: a task comes one wave after the task it starts from (its mirror image's, else
    its neighbour's, when that one is in ``todo``); every dependency is earlier in the plan."""
    first, mirrors = mirror_waves(todo)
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

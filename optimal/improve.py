"""``soarbench optimal --improve``: re-solve a stored reference that a stored flight beats, from that flight.

:func:`improve_interface_references` tries the rival flights of each interface reference (stored controllers,
the mirror image, other flights' optima, its own airframe path flown by the 6-DOF);
:func:`improve_airframe_references` the interface reference of the same flight, seen as the point mass.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections import defaultdict
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass

import numpy as np

from soarbench.harness.records import EpisodeRecord, Status
from soarbench.harness.runner import EpisodeTask, run_episode
from soarbench.model.plant import Fidelity, make_plant
from soarbench.optimal.guesses import point_mass_path
from soarbench.optimal.interface import fly_commands, interface_optimal
from soarbench.optimal.names import AIRFRAME, INTERFACE, REFERENCES, reference_version
from soarbench.optimal.plan import ReferenceTask, commands_fit, neighbour_distance
from soarbench.optimal.records import REPLAY_BUDGET_S, ReplayCommands, airframe_records, iterate_note, solver_metrics
from soarbench.optimal.solve import flown_guess, parallel_nodes
from soarbench.scenarios import Scenario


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
    flown by the 6-DOF (:func:`soarbench.optimal.guesses.tracking_guess`) is a rival too: through turbulence the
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
        result = interface_optimal(flight, [flown_guess(flight, commands, f"{beaten_by} flight")],
                                   openmp=parallel_nodes(flight, openmp))
        after = result.energy_gain_J_per_kg if result.ok else None
        outcome = Improvement(group[0].scenario_name, seed, beaten_by, reference, best.energy, after)
        done.append(outcome)
        if after is not None and after > reference:  # a failure (-inf) is replaced by any converged solve
            targets = tuple((r.suite, int(r.seed), r.scenario_name) for r in group)
            task = ReferenceTask(scenario, INTERFACE, seed, targets)
            solver = solver_metrics(result)
            new = []
            for target in task.targets:
                suite, _, name = target
                episode = run_episode(EpisodeTask(suite, dataclasses.replace(task.scenario, name=name), INTERFACE,
                                                  seed, "sixdof", REPLAY_BUDGET_S),
                                      controller=ReplayCommands(result.commands))
                gusts = "; clairvoyant: knows this seed's realised gusts" if result.clairvoyant else ""
                why = _why_replaced(reference)
                note = (f"IPOPT {result.ipopt_status}; re-simulated {after:.3f} J/kg{gusts}; re-solved from the"
                        f" flight of {beaten_by} ({outcome.flight:.3f} J/kg), {why}{iterate_note(result)}")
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
    6-DOF's flight, seen as the point mass (:func:`soarbench.optimal.guesses.point_mass_path`), is the only start of
    a new solve; a result above the stored one by more than ``tolerance`` (J/kg; any
    result, for a stored failure) replaces it, and its record says where it came from: in most deterministic
    flights of the general suite the solve finds the stored optimum again. ``flights`` and ``openmp`` as
    there.
    """
    from soarbench.optimal.airframe import DEFAULT_GRIDS, FlightStart, airframe_optimal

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
        result = airframe_optimal(flight, 1, openmp=parallel_nodes(flight, openmp),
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
            store.write(airframe_records(ReferenceTask(scenario, AIRFRAME, seed, targets), flight, result),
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
        if not commands_fit(flight, Scenario.from_dict(record.scenario)):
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
    from soarbench.optimal.airframe import tracked_by_sixdof

    trajectory = store.trajectory(record.key)
    controls = np.array([trajectory["alpha"][1:], trajectory["bank"][1:]], dtype=float)
    guess = tracked_by_sixdof(flight, controls, float(trajectory["t"][1] - trajectory["t"][0]))
    if guess is None:
        return []
    return [_Rival(guess.energy_gain, lambda: guess.commands, f"{AIRFRAME} tracked by the 6-DOF ({guess.label})")]

"""The interface reference of one flight: a global search, then IPOPT from its best flight and every start.

:func:`solve_interface` runs :func:`global_search`, then :func:`soarbench.optimal.interface.interface_optimal` from
the search's best flight, a known optimum (a neighbour's, or this flight's own in its mean air:
:func:`mean_air_optimum`) and simple flights; the best of all is the reference. :func:`mirror_result` makes
a flight's reference of its mirror image's optimum instead, where that flies.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from soarbench.model.plant import Fidelity, make_plant
from soarbench.optimal._compile import report
from soarbench.optimal.guesses import candidate_guesses, fly, mean_air, pick_starts, rolled_guess
from soarbench.optimal.interface import fly_commands, interface_optimal, is_clairvoyant
from soarbench.optimal.result import ReferenceResult, model_version
from soarbench.optimal.search import SearchResult, search, search_runs
from soarbench.scenarios import Scenario

SEARCH_FAMILIES = ("orbit", "segments")
"""The global search before IPOPT [C]: the orbit law about each thermal and 10 s command segments
(:mod:`soarbench.optimal.search`); ``ramps`` is left to the attack, so that one family there is new to the solver."""
SEARCH_BUDGET = 3000  # flights per search (differential evolution alone; IPOPT polishes) [C]
SEARCH_SEED = 0  # the solver's search seed; the attack's default is another (soarbench.optimal.attack.DEFAULT_SEED)


def global_search(flight: Scenario, budget: int = SEARCH_BUDGET) -> list[SearchResult]:
    """The solver's global search on ``flight`` (its air as drawn): one differential evolution of
    ``budget`` flights per run of :data:`SEARCH_FAMILIES` (:func:`soarbench.optimal.search.search_runs`), through
    the batched plant, each best flight confirmed by :func:`soarbench.optimal.interface.fly_commands`."""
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
    given, then ``starts`` simple flights (:func:`soarbench.optimal.guesses.pick_starts`). Through turbulence (no
    neighbour: :func:`neighbour_distance`) the first of the ``starts`` is the flight's own optimum in its mean
    air (:func:`mean_air_optimum`), designed as a start for that flight. Where no IPOPT start ends above the
    search's flight, that flight is the reference. ``openmp``: the nodes in parallel
    (:func:`soarbench.optimal.interface.interface_optimal`), in air without turbulence. Returns (the result, whether a
    start was such a known optimum)."""
    plant = make_plant(Fidelity.SIXDOF, flight.air, flight.airframe)
    parallel = parallel_nodes(flight, openmp)
    found = global_search(flight, search_budget) if search_budget > 0 else []
    survivors = [r for r in found if r.survived]
    best_search = max(survivors, key=lambda r: r.energy_gain_J_per_kg) if survivors else None
    chosen = [flown_guess(flight, best_search.commands, f"search-{best_search.family}")] if best_search else []
    known = False
    if warm_commands:
        chosen.append(flown_guess(flight, np.array(warm_commands, dtype=float).T, f"warm-{warm_name}"))
        known = True
    elif is_clairvoyant(flight) and (starts > 0 or not chosen):
        # through turbulence: first the same flight's optimum in its mean air (continuation), then the
        # best starts-1 simple flights, as the airframe reference does. Flown through the gusts it may be
        # worse than a simple flight (paper-t6 seed 0: -929 J/kg against optimised TD3's -713, both
        # outside the limits) and still the better start: IPOPT climbs from it to a gain. With starts 0
        # the search's flight is polished alone, as --starts says
        calm = mean_air_optimum(flight, openmp=openmp)
        if calm is not None:
            chosen.append(flown_guess(flight, calm, "mean-air-optimum"))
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


def parallel_nodes(flight: Scenario, openmp: bool) -> bool:
    """``openmp`` for a flight without turbulence, for the interface and the airframe NLPs alike; through
    turbulence the nodes stay serial: parallel nodes were measured on a thermal's NLP only, and each
    seed's NLP would need its own -fopenmp build (~2 min each for paper-t6's interface NLP)."""
    return openmp and not is_clairvoyant(flight)


_MEAN_AIR_OPTIMA: dict[str, np.ndarray | None] = {}


def mean_air_optimum(flight: Scenario, starts: int = 2, openmp: bool = False) -> np.ndarray | None:
    """The interface optimum's commands (2, N) of ``flight`` in its mean air
    (:func:`soarbench.optimal.guesses.mean_air`),
    solved once per process for all the seeds of a scenario; None if that solve failed."""
    calm = mean_air(flight)
    digest = calm.digest()
    if digest not in _MEAN_AIR_OPTIMA:
        result = interface_optimal(calm, starts, openmp=openmp)
        _MEAN_AIR_OPTIMA[digest] = np.array(result.commands, dtype=float).T if result.ok else None
    return _MEAN_AIR_OPTIMA[digest]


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


def flown_guess(flight: Scenario, commands: np.ndarray, label: str):
    """A start for the interface NLP: ``commands`` (2, >= N) flown through the 6-DOF plant of ``flight``."""
    plant_commands = commands[:, : flight.steps]
    plant = make_plant(Fidelity.SIXDOF, flight.air, flight.airframe)
    rolled, states = fly(plant, flight, lambda state, k, c=plant_commands: c[:, k])
    direction = int(np.sign(np.mean(rolled[1]))) or 1
    return rolled_guess(plant, flight, label, direction, rolled, states)

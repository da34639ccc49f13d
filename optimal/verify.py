"""``soarbench optimal --verify``: every shipped reference solved again from scratch and compared with its file
(:func:`verify_shipped`); nothing is stored."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from soarbench.optimal.names import AIRFRAME, INTERFACE
from soarbench.optimal.plan import mirror_waves, neighbours, plan, shipped_key, solve_waves
from soarbench.optimal.records import solve_reporting
from soarbench.optimal.result import ReferenceResult
from soarbench.optimal.shipped import SHIPPED_FILE, load_entries, verify_tolerance
from soarbench.optimal.solve import SEARCH_BUDGET, mirror_result, parallel_nodes, solve_interface
from soarbench.scenarios import Scenario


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
    from soarbench.optimal.airframe import airframe_optimal

    file_entries = load_entries(shipped)
    tolerance = verify_tolerance(shipped)
    done = []
    tasks = [t for t in plan(entries, [r for r in references if r in (INTERFACE, AIRFRAME)], starts)
             if shipped_key(t) in file_entries]
    _, mirrors = mirror_waves(tasks)
    partner_of = {id(task): partner for task, partner in mirrors}
    nearest = neighbours(tasks)
    fresh_results: dict[int, ReferenceResult] = {}
    for task in [task for level in solve_waves(tasks, nearest) for task in level]:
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
            shown = dataclasses.replace(task, openmp=parallel_nodes(flight, openmp),
                                        warm_commands=warm.commands if warm is not None and warm.ok else ())
            with solve_reporting(shown, progress):
                if warm is not None and warm.ok:
                    result, _ = solve_interface(flight, starts, neighbour.targets[0][2], warm.commands, openmp,
                                                search_budget=search_budget)
                else:
                    result, _ = solve_interface(flight, starts, openmp=openmp, search_budget=search_budget)
        if result is None:
            with solve_reporting(dataclasses.replace(task, openmp=parallel_nodes(flight, openmp)), progress):
                result = airframe_optimal(flight, starts, openmp=parallel_nodes(flight, openmp))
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

"""The optimal-control references as results-store records, so every report scores against them.

Three references (SPEC 2), each stored under its own controller name, privileged (they know the air):
``optimal-interface``, ``optimal-airframe`` and ``steady-circling`` (:mod:`soarbench.optimal.records` says what
each record holds, and what a reference that did not solve stores). :func:`run_references` computes and
stores every reference of a run that is not stored yet. Its parts, each a module of its own (every
public name they define is importable from here too):

* :mod:`soarbench.optimal.names` — the references' names and the version that keys their records;
* :mod:`soarbench.optimal.plan` — the solves of a run: caching, mirror images, warm-start neighbours, waves;
* :mod:`soarbench.optimal.solve` — the interface reference of one flight: global search, then IPOPT's multi-start;
* :mod:`soarbench.optimal.records` — one planned solve, or its shipped entry re-flown, as records;
* :mod:`soarbench.optimal.estimate` — how long a solve should take;
* :mod:`soarbench.optimal.improve` — ``--improve``: re-solves of stored references that a stored flight beats;
* :mod:`soarbench.optimal.verify` — ``--verify``: fresh solves of the shipped references, compared with the file.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from soarbench.harness.records import EpisodeKey, EpisodeRecord, Status
from soarbench.optimal.estimate import estimate
from soarbench.optimal.improve import Improvement, improve_airframe_references, improve_interface_references
from soarbench.optimal.interface import is_clairvoyant
from soarbench.optimal.names import AIRFRAME, CIRCLING, FIDELITY, INTERFACE, REFERENCES, reference_version
from soarbench.optimal.plan import (
    ReferenceTask,
    flight_key,
    neighbour_distance,
    neighbours,
    plan,
    shipped_key,
    solve_waves,
)
from soarbench.optimal.records import REPLAY_BUDGET_S, ReplayCommands, from_shipped, solve_task
from soarbench.optimal.shipped import SHIPPED_FILE, RefusedReference, load_entries
from soarbench.optimal.solve import (
    SEARCH_BUDGET,
    SEARCH_FAMILIES,
    SEARCH_SEED,
    global_search,
    mean_air_optimum,
    mirror_result,
    search_note,
    search_result,
    solve_interface,
)
from soarbench.optimal.verify import Verification, verify_shipped
from soarbench.scenarios import Scenario

__all__ = [
    "AIRFRAME", "CIRCLING", "FIDELITY", "INTERFACE", "REFERENCES", "REPLAY_BUDGET_S", "SEARCH_BUDGET",
    "SEARCH_FAMILIES", "SEARCH_SEED", "Improvement", "ReferenceRunSummary", "ReferenceTask", "ReplayCommands",
    "Verification", "estimate", "from_shipped", "global_search", "improve_airframe_references",
    "improve_interface_references", "mean_air_optimum", "mirror_result", "neighbour_distance", "neighbours", "plan",
    "reference_energies", "reference_version", "run_references", "search_note", "search_result", "shipped_key",
    "solve_interface", "solve_task", "verify_shipped",
]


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
    computed: int = 0  # steady-circling climbs computed (not counted in ``solved``, the NLP references)
    held: int = 0  # solves another live run on the same store holds a lease on: left to it


def run_references(entries: Sequence[tuple[str, Scenario, Sequence[int]]], store,
                   references: Sequence[str] = REFERENCES, jobs: int = 1, executor: str = "local", starts: int = 2,
                   on_task: Callable[[ReferenceTask], None] | None = None,
                   shipped: str | Path | None = SHIPPED_FILE, solve_missing: bool = True,
                   openmp: bool = False, progress: int = 0,
                   search_budget: int = SEARCH_BUDGET) -> ReferenceRunSummary:
    """Compute and store every reference of ``entries`` (suite, scenario, seeds) not stored yet.

    Resume = rerun: a task whose records are all in ``store`` is skipped; a record of the same flight
    (digest, reference, version, seed) stored under another suite is copied, not re-solved. A solve
    in the ``shipped`` file (:mod:`soarbench.optimal.shipped`; None: solve everything) is taken from it once
    its commands re-fly to its energy, and refused (listed in ``refused``, nothing stored) otherwise.
    With ``solve_missing=False`` an interface or airframe reference that is not shipped is not solved
    either, only listed (``not_shipped``); the steady-circling climb (milliseconds) is always computed.
    ``openmp``: each NLP (interface and airframe) evaluates its nodes in parallel (faster where one solve
    runs at a time; through turbulence the nodes stay serial). ``progress``: each solve writes its estimate
    and a line every ``progress`` IPOPT iterations (:func:`soarbench.optimal.records.solve_task`; 0: silent).
    Several runs may share one store: each solve is leased (``store.claim``, as episodes are) before it starts,
    so two runs never solve the same one; a solve another live run holds is left to it (``held``), one whose
    run died is taken over.
    """
    from soarbench.harness.executors import execute

    planned = plan(entries, references, starts, search_budget)
    tasks = [dataclasses.replace(task, openmp=openmp, progress=progress) for task in planned]
    stored = store.keys()
    by_flight = {(k.scenario_digest, k.controller, k.controller_version, k.seed): k for k in stored}
    tally = _Tally()
    shipped_entries = {} if shipped is None else load_entries(shipped)
    todo = []
    for task in tasks:
        if _settled(task, store, stored, by_flight, shipped_entries, solve_missing, tally):
            if on_task is not None:
                on_task(task)
        else:
            todo.append(task)

    task_of = {task.keys()[0]: task for task in todo}  # a solve's records come back in its targets' order

    leased: set = set()

    def keep(records: list[EpisodeRecord]) -> None:
        store.write([r for r in records if r.key not in stored])
        for key in task_of[records[0].key].keys():
            if key in leased:
                store.release(key)
                leased.discard(key)
        if records[0].controller == CIRCLING:
            tally.computed += 1
        else:
            tally.solved += 1
        tally.failures += sum(r.status == Status.SOLVER_FAILURE for r in records)
        if on_task is not None:
            on_task(task_of[records[0].key])

    # an interface flight whose mirror image or nearest neighbour is solved in this run waits for it,
    # then flies the mirror's optimum mirrored or starts from the neighbour's (_warm_started)
    nearest = neighbours(tasks)
    try:
        for level in solve_waves(todo, nearest):
            keys = store.keys()
            mine = []
            for task in level:
                if _lease(store, task, keys, leased):
                    mine.append(task)
                else:
                    tally.held += 1
            wave = [_warm_started(store, keys, task, nearest.get(id(task))) for task in mine]
            task_of.update({task.keys()[0]: task for task in wave})
            execute(wave, solve_task, keep, jobs=jobs, executor=executor)
    finally:  # an interrupted or failed run gives back what it did not solve (a killed one leaves stale leases)
        for key in list(leased):
            store.release(key)
    return tally.summary(len(tasks))


def _lease(store, task: ReferenceTask, stored, leased: set) -> bool:
    """Whether this run took a lease on every record of ``task`` not ``stored`` yet (added to ``leased``); where
    another live run holds one, none is kept and the task is left to that run."""
    missing = [key for key in task.keys() if key not in stored]
    taken = store.claim(missing)
    if len(taken) == len(missing):
        leased.update(taken)
        return True
    for key in taken:
        store.release(key)
    return False


@dataclass
class _Tally:
    """What a run of :func:`run_references` has done so far: the counts of its :class:`ReferenceRunSummary`."""

    skipped: int = 0
    copied: int = 0
    solved: int = 0
    failures: int = 0
    shipped: int = 0
    refused: list[str] = field(default_factory=list)
    not_shipped: list[str] = field(default_factory=list)
    computed: int = 0
    held: int = 0

    def summary(self, planned: int) -> ReferenceRunSummary:
        return ReferenceRunSummary(planned, self.skipped, self.copied, self.solved, self.failures, self.shipped,
                                   tuple(self.refused), tuple(self.not_shipped), self.computed, self.held)


def _settled(task: ReferenceTask, store, stored, by_flight: dict, shipped_entries: dict, solve_missing: bool,
             tally: _Tally) -> bool:
    """Whether ``task`` needs no solve in this run, counted in ``tally``: its records are all ``stored``, or each
    is copied from the same flight stored under another suite (``by_flight``), or its shipped entry is taken
    (or refused), or it is not shipped and ``solve_missing`` is False (steady circling is always computed)."""
    missing = [k for k in task.keys() if k not in stored]
    if not missing:
        tally.skipped += 1
        return True
    copies = _copies(store, by_flight, task, missing)
    if copies is not None:
        store.write(copies)
        tally.copied += len(copies)
        return True
    entry = shipped_entries.get(shipped_key(task))
    if entry is not None:
        _take_shipped(store, stored, task, entry, tally)
        return True
    if not solve_missing and task.reference != CIRCLING:
        suite, seed, name = task.targets[0]
        seeds = "" if not is_clairvoyant(task.scenario) else f" seed {task.air_seed}"
        tally.not_shipped.append(f"{task.reference} of {suite}/{name}{seeds}: not shipped, not solved")
        return True
    return False


def _copies(store, by_flight: dict, task: ReferenceTask, missing: Sequence[EpisodeKey]) -> list[EpisodeRecord] | None:
    """``task``'s ``missing`` records, each copied from the record of the same flight (digest, reference, version,
    seed) stored under another suite; None unless every one of them is stored so."""
    names = {(suite, seed): name for suite, seed, name in task.targets}
    copies = []
    for key in missing:
        found = by_flight.get((key.scenario_digest, key.controller, key.controller_version, key.seed))
        if found is None:
            return None
        source = store.records(suite=found.suite, controller=found.controller, with_trajectories=True)
        match = next(r for r in source if r.key == found)
        copies.append(dataclasses.replace(match, suite=key.suite, scenario_name=names[(key.suite, key.seed)]))
    return copies


def _take_shipped(store, stored, task: ReferenceTask, entry: dict, tally: _Tally) -> None:
    """Store ``task``'s records from its shipped ``entry`` once its commands re-fly to its energy (those not
    ``stored`` yet); else the refusal's line goes to ``tally``."""
    try:
        records = from_shipped(task, entry)
    except RefusedReference as refusal:
        tally.refused.append(str(refusal))
    else:
        store.write([r for r in records if r.key not in stored])
        tally.shipped += 1
        tally.failures += sum(r.status == Status.SOLVER_FAILURE for r in records)


def _warm_started(store, keys, task: ReferenceTask, neighbour: ReferenceTask | None) -> ReferenceTask:
    """``task`` with its mirror image's stored optimum, and its ``neighbour``'s, where ``keys`` hold them."""
    if task.reference != INTERFACE:
        return task
    version = reference_version(INTERFACE)
    digest, seed = flight_key(task, task.scenario.mirrored())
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

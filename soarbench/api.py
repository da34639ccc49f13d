"""soarbench as a library: the harness without the command line.

``soarbench.run`` does what ``soarbench run`` does (the command is a thin layer printing what it returns),
``soarbench.load_results`` reads a results store into a pandas DataFrame (one row per episode, every metric,
the raw and the scored energy gain, survival, regret and the normalised score S of
:mod:`soarbench.report.analysis`), ``soarbench.evaluate`` flies one controller over a suite in this process
(a training script's evaluation, no store), ``soarbench.optimal_references`` stores the optimal-control
references of the ``optimal`` plug-in, looked up through the entry-point group ``soarbench.references``
(the core imports nothing of ``optimal/``: ``tests/test_design_rules.py`` checks it).

Bad input raises :class:`InputError` (a ``ValueError``) in one line naming the parameter and what is allowed,
before anything is flown or any store is created; an unknown or unbuildable controller raises
:class:`soarbench.controllers.ControllerLoadError` and a bad suite :class:`soarbench.suites.SuiteError`
(both ``ValueError``, one line). Same seed, same numbers: every task is fixed before anything flies.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import math
import os
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pandas, the store and the scenarios load on first call (import soarbench stays light)
    import pandas as pd

    from soarbench.controllers import Controller
    from soarbench.harness.records import EpisodeRecord
    from soarbench.harness.runner import EpisodeTask
    from soarbench.harness.store import ResultStore
    from soarbench.suites import Suite

MAX_JOBS = 1024  # worker processes of one run
REFERENCES_GROUP = "soarbench.references"  # entry point "run_references": soarbench.optimal.references.run_references


class InputError(ValueError):
    """A refused argument: one line naming the parameter and what is allowed.

    ``str(error)`` names the library's parameter (``jobs must be in [1, 1024], got 0``);
    :attr:`option_message` names the command line's option instead (``--jobs must be ...``).
    """

    def __init__(self, message: str, option_message: str | None = None) -> None:
        super().__init__(message)
        self.option_message = option_message if option_message is not None else message


def _refuse(parameter: str, option: str, text: str) -> InputError:
    return InputError(f"{parameter} {text}", f"{option} {text}")


# ------------------------------------------------------------------------------------------------ run


@dataclass(frozen=True)
class RunResult:
    """What :func:`run` did: the executor's counts, the notes and each controller's first message.

    Counts are episodes: ``planned`` = ``flown`` + ``skipped``; ``errors`` of the flown failed (``by_status``:
    failed status -> count); ``retried``: stored failed rows flown again. ``notes``: lines told before the
    flight (a version taken from the source hash, scenarios flown once). ``first_messages``: (controller,
    "status: message") of each controller's first episode just flown that failed or carries a warning.
    ``reused``: (controller, version, episodes) taken from the store instead of flown.
    """

    store: Path
    fidelity: str
    planned: int
    flown: int
    skipped: int
    errors: int
    by_status: Mapping[str, int] = field(default_factory=dict)
    retried: int = 0
    notes: tuple[str, ...] = ()
    first_messages: tuple[tuple[str, str], ...] = ()
    reused: tuple[tuple[str, str, int], ...] = ()
    suites: tuple[tuple[str, int], ...] = ()  # (suite as stored, scenarios)
    controllers: Mapping[str, str] = field(default_factory=dict)  # spec -> the name its records carry
    versions: Mapping[str, str] = field(default_factory=dict)  # spec -> version

    def lines(self) -> list[str]:
        """What ``soarbench run`` prints when the flight is over, line by line."""
        lines = [f"  {name}, first message: {message}" for name, message in self.first_messages]
        failures = ", ".join(f"{count} {status}" for status, count in sorted(self.by_status.items()))
        lines.append(f"{self.flown} episodes flown, {self.skipped} reused from the store (same scenario"
                     f" digest, controller version, seed, fidelity), {self.errors} failed"
                     f"{' (' + failures + ')' if failures else ''}"
                     f"{f', {self.retried} stored failures flown again' if self.retried else ''}"
                     f" -> {self.store}")
        lines += [f"  reused: {count} of {name} version {version} ({self.fidelity})"
                  for name, version, count in self.reused]
        lines.append(f"stored under suite{'s' if len(self.suites) > 1 else ''}: "
                     + ", ".join(f"{name} ({count} scenario{'s' if count != 1 else ''})"
                                 for name, count in self.suites))
        return lines


def _names(value: Any, parameter: str) -> list[Any]:
    """A comma-separated string or an iterable as a list of its non-blank items."""
    if isinstance(value, str | os.PathLike):
        return [n.strip() for n in os.fspath(value).split(",") if n.strip()] if isinstance(value, str) else [value]
    try:
        items = list(value)
    except TypeError:
        raise InputError(f"{parameter} must be a name, a comma-separated string or a list of names,"
                         f" got {value!r}") from None
    return [item.strip() if isinstance(item, str) else item for item in items
            if not (isinstance(item, str) and not item.strip())]


def load_suites(suites: Any, parameter: str = "suites", option: str = "--suite") -> list[Suite]:
    """The suites named (built-in names, suite files or :class:`Suite` objects), each split into its parts
    (:meth:`Suite.parts`: the paper suite is flown and stored as paper-t2 ... paper-t6)."""
    from soarbench.suites import Suite, load_suite

    out: list[Suite] = []
    for item in _names(suites, parameter):
        out.extend((item if isinstance(item, Suite) else load_suite(item)).parts())  # SuiteError: one line
    if not out:
        raise _refuse(parameter, option, "must name at least one suite (soarbench list suites)")
    return out


def _checked_store_path(results: Any, parameter: str, option: str) -> str:
    if not isinstance(results, str | os.PathLike) or not os.fspath(results).strip():
        raise _refuse(parameter, option, f"must name a results store (a folder or a .sqlite file), got {results!r}")
    return os.fspath(results)


def _open(results: Any, parameter: str, option: str, *, create: bool, readonly: bool = False) -> ResultStore:
    from soarbench.harness.store import ResultStore

    path = _checked_store_path(results, parameter, option)
    if not create and not Path(path).exists():
        raise InputError(f"results {path!r} does not exist")
    try:
        return ResultStore(path, readonly=readonly)
    except ValueError as error:  # a file that is no store, a damaged one, an unusable path: one line
        raise InputError(str(error)) from None


def _check_run_options(jobs: Any, executor: Any, fidelity: Any, time_budget: Any,
                       memory_limit: Any) -> tuple[float, int]:
    """The run's options, checked in the order ``soarbench run`` checks them: (time budget s, memory bytes)."""
    from soarbench.harness.runner import check_memory_limit, check_time_budget
    from soarbench.model.plant import check_fidelity

    try:
        check_fidelity(fidelity, field="fidelity")
    except ValueError as error:
        raise InputError(str(error), "--" + str(error)) from None
    if isinstance(jobs, bool) or not isinstance(jobs, int):
        raise _refuse("jobs", "--jobs", f"must be an integer in [1, {MAX_JOBS}], got {jobs!r}")
    if not 1 <= jobs <= MAX_JOBS:
        raise _refuse("jobs", "--jobs", f"must be in [1, {MAX_JOBS}], got {jobs}")
    checked = []
    for parameter, check, value in (("time_budget", check_time_budget, time_budget),
                                    ("memory_limit", check_memory_limit, memory_limit)):
        try:
            checked.append(check(value))
        except ValueError as error:  # the checks name the option (--time-budget ...): the parameter here
            option = "--" + parameter.replace("_", "-")
            raise InputError(str(error).replace(option, parameter, 1), str(error)) from None
    if not isinstance(executor, str) or not (executor in ("local", "ray") or executor.startswith("ray://")):
        raise _refuse("executor", "--executor", f"must be local, ray or ray://host:port, got {executor!r}")
    if executor != "local" and importlib.util.find_spec("ray") is None:
        text = f"{executor} needs the 'ray' package, which is not installed: pip install 'soarbench[ray]'"
        raise InputError(f"executor {text} (or use executor='local')", f"--executor {text} (or use --executor local)")
    return float(checked[0]), int(checked[1])


def _first_messages(path: Path, flown: Sequence[Any], versions: Mapping[str, str]) -> list[tuple[str, str]]:
    """(spec, "status: message") of each controller's first episode just flown that failed or carries a
    message (a warning of an episode that flew, such as commands clipped far outside the box)."""
    from soarbench.harness.executors import task_key
    from soarbench.harness.records import FAILED_STATUSES
    from soarbench.harness.store import ResultStore

    if not flown:
        return []
    wanted = {task_key(t, versions[t.controller]): t.controller for t in flown}
    first: dict[str, str] = {}
    with ResultStore(path, readonly=True) as reader:
        for record in reader.records():
            spec = wanted.get(record.key)
            if spec is not None and spec not in first and (record.status in FAILED_STATUSES or record.message):
                first[spec] = f"{record.status}: {record.message or 'no message'}"
    return sorted(first.items())


def _controller_specs(controllers: Any, on_note: Callable[[str], None]) -> list[str]:
    """The specs named, ``all`` replaced by every everyday controller where it stands and ``name@all`` by
    every training seed of a registered population; refused when none is left."""
    from soarbench.controllers import controllers_needing_extras, everyday_controllers, expand_population

    specs = [str(name) for name in _names(controllers, "controllers")]
    if "all" in specs:  # every everyday controller, in the place where "all" stands (with others beside it)
        at = specs.index("all")
        specs = specs[:at] + everyday_controllers() + [s for s in specs[at + 1:] if s != "all"]
        for reason in controllers_needing_extras().values():  # said, never left out silently
            on_note(f"not flown by 'all': {reason}")
    specs = expand_population(specs)  # name@all: every training seed of a registered population
    if not specs:
        raise _refuse("controllers", "--controller", "must name at least one controller (soarbench list controllers)")
    return specs


def _plan_tasks(flown_suites: Sequence[Suite], specs: Sequence[str], ids: Mapping[str, str], fidelity: str,
                time_budget_s: float, build_limit_s: float) -> tuple[list[EpisodeTask], list[str]]:
    """(every episode to fly, suite by suite, scenario by scenario, seed by seed, controller by controller;
    the "suite/scenario" names whose seeds fly once because their air is not seeded)."""
    from soarbench.harness.runner import EpisodeTask

    tasks: list[EpisodeTask] = []
    once: list[str] = []
    for suite in flown_suites:
        for scenario, seeds in suite.entries:
            if len(seeds) > 1 and not scenario.seeded:
                # no seeded air: every seed flies the same flight, so copies would only fake a spread
                once.append(f"{suite.name}/{scenario.name}")
                seeds = seeds[:1]
            tasks += [EpisodeTask(suite.name, scenario, name, seed, fidelity, time_budget_s, ids[name],
                                  build_limit_s=build_limit_s) for seed in seeds for name in specs]
    return tasks, once


def run(suites: Any, controllers: str | Iterable[str], results: str | os.PathLike[str] = "results", jobs: int = 1,
        executor: str = "local", fidelity: str = "sixdof", time_budget: float = 1.0, retry_failed: bool = False,
        progress: Callable[[int, int], None] | None = None, *, memory_limit: float = 4.0,
        build_timeout: float = 300.0, on_note: Callable[[str], None] | None = None) -> RunResult:
    """Fly every scenario x seed of ``suites`` with every controller into the store ``results``; resumes.

    ``suites``: built-in names, suite files or :class:`Suite` objects (a comma-separated string or a list).
    ``controllers``: registry names, ``module:attr`` or ``sb3:ALGO:PATH`` specs (``"all"``: every registered
    one not marked expensive; ``name@all``: every training seed), each built once in an isolated worker
    before the store is opened (a non-privileged controller flies in its own process).
    ``jobs``: worker processes in [1, 1024]; ``executor``: "local", "ray" or "ray://host:port";
    ``fidelity``: "sixdof" or "pointmass"; ``time_budget``: CPU s per decision in (0, 3600] (reset: 5x);
    ``memory_limit``: GiB of address space of each controller's process in (0, 1024]; ``build_timeout``: wall s
    building a controller may take, in (0, 86400], each time (before the run and in every episode); ``retry_failed``:
    fly stored controller_error, timeout and controller_crashed rows again (infrastructure_error rows
    always are). A scenario without seeded air flies once per controller (its first seed): the other
    seeds would be the same flight. Two specs of one controller (declared name and version) fly once.
    ``progress(done, total)``: called before the first episode (done 0) and after each one stored.
    ``on_note(line)``: each note as soon as it is known (they are in the result's ``notes`` too).
    """
    from soarbench.harness.executors import describe_controllers, episode_pool, pending_tasks, run_tasks
    from soarbench.harness.host import containment_note
    from soarbench.harness.records import ALWAYS_RETRIED, FAILED_STATUSES
    from soarbench.harness.runner import check_build_timeout

    time_budget_s, memory_limit_bytes = _check_run_options(jobs, executor, fidelity, time_budget, memory_limit)
    try:
        build_limit_s = check_build_timeout(build_timeout)
    except ValueError as error:
        raise InputError(str(error).replace("--build-timeout", "build_timeout", 1), str(error)) from None
    retry = FAILED_STATUSES if retry_failed else ALWAYS_RETRIED
    flown_suites = load_suites(suites)
    notes: list[str] = []

    def note(line: str) -> None:
        notes.append(line)
        if on_note is not None:
            on_note(line)

    specs = _controller_specs(controllers, note)
    # every controller is built once (in an isolated worker) before the store is opened: one that cannot
    # be built (unknown, unimportable, its constructor raises, hangs past the episodes' build limit or kills
    # its process) raises ControllerLoadError, and no store is created
    infos = describe_controllers(specs, build_limit_s=build_limit_s)
    versions = {spec: info.version for spec, info in infos.items()}
    for spec in specs:
        version_note = infos[spec].note
        if version_note:
            note(version_note)
    hosted_here = executor == "local" and not all(info.privileged for info in infos.values())
    line = containment_note() if hosted_here else None
    if line:
        note(line)  # a hosted controller flies on this machine, which cannot keep it off the filesystem or network
    by_id: dict[str, str] = {}  # two specs of one controller (same declared name and version) fly once
    for spec in specs:
        by_id.setdefault(infos[spec].id, spec)
    specs = list(by_id.values())
    tasks, once = _plan_tasks(flown_suites, specs, {spec: infos[spec].id for spec in specs}, fidelity,
                              time_budget_s, build_limit_s)
    if once:
        note(f"{len(once)} scenario{'s' if len(once) != 1 else ''} without seeded air (turbulence) fly once"
             f" per controller whatever their seeds say, seed {'their first' if len(once) != 1 else 'its first'}"
             f" (the other seeds would be the same flight): {', '.join(once)}")
    store = _open(results, "results", "--results", create=True)
    with store:
        todo = pending_tasks(tasks, store, versions, retry)
        # the workers start before a progress bar's thread does: forked, they start in milliseconds
        pool = episode_pool(min(jobs, len(todo))) if executor == "local" and todo else None
        done = 0
        if progress is not None:
            progress(0, len(todo))

        def stored(record: EpisodeRecord) -> None:
            nonlocal done
            done += 1
            if progress is not None:
                progress(done, len(todo))

        summary = run_tasks(tasks, store, jobs=jobs, executor=executor, versions=versions, on_record=stored,
                            retry=retry, pool=pool, memory_limit_bytes=memory_limit_bytes)
    reused = Counter(t.controller for t in tasks) - Counter(t.controller for t in todo)
    first = _first_messages(store.path, todo, versions)
    return RunResult(
        store=store.path, fidelity=fidelity, planned=summary.planned, flown=summary.flown, skipped=summary.skipped,
        errors=summary.errors, by_status=dict(summary.by_status), retried=summary.retried, notes=tuple(notes),
        first_messages=tuple((infos[spec].id, message) for spec, message in first),
        reused=tuple((infos[spec].id, versions[spec], reused[spec]) for spec in sorted(reused)),
        suites=tuple((suite.name, len(suite.entries)) for suite in flown_suites),
        controllers={spec: infos[spec].id for spec in specs}, versions={spec: versions[spec] for spec in specs})


# --------------------------------------------------------------------------------------------- results

# the columns every frame starts with, in this order; then every metric, then the scores
KEY_COLUMNS = ("suite", "scenario", "scenario_digest", "seed", "fidelity", "controller", "version", "privileged",
               "status", "end_reason", "message")
SCORE_COLUMNS = ("energy_gain_raw_J_per_kg", "energy_gain_scored_J_per_kg", "survived", "regret_J_per_kg", "S")
PROVENANCE_COLUMNS = ("soarbench_version", "git_commit")


def records_frame(records: Sequence[EpisodeRecord]) -> pd.DataFrame:
    """One row per record: :data:`KEY_COLUMNS`, every metric any record has (its own column, NaN where a
    record lacks it; ``energy_gain_J_per_kg`` is the stored raw metric), :data:`SCORE_COLUMNS` and
    :data:`PROVENANCE_COLUMNS`.

    ``energy_gain_raw_J_per_kg``: the gain at the flight's end, NaN unless flown (ok or terminated);
    ``energy_gain_scored_J_per_kg``: the scored gain (an early end charged the still-air minimum-sink loss for
    the rest of the horizon, never above the survival floor); ``survived``: reached the horizon;
    ``regret_J_per_kg``: E_opt - E; ``S``: (E - E_ref) / (E_opt - E_ref), NaN where the references are missing
    (all from :mod:`soarbench.report.analysis`, as ``soarbench results`` and the report compute them).
    """
    from soarbench.extras import require

    pd = require("pandas", "a results DataFrame")
    from soarbench.report.analysis import normalised_scores, raw_energy_gain, regrets, scored_energy_gain, survived

    records = list(records)
    scores = normalised_scores(records).scores
    regret = regrets(records)
    metric_names = sorted({name for record in records for name in record.metrics})
    taken = {*KEY_COLUMNS, *SCORE_COLUMNS, *PROVENANCE_COLUMNS} & set(metric_names)
    if taken:  # a plug-in metric named like a column would silently overwrite it
        raise ValueError(f"metric names {sorted(taken)} clash with soarbench.api's own columns")
    rows = []
    for index, record in enumerate(records):
        row: dict[str, Any] = {
            "suite": record.suite, "scenario": record.scenario_name, "scenario_digest": record.scenario_digest,
            "seed": record.seed, "fidelity": record.fidelity, "controller": record.controller,
            "version": record.controller_version, "privileged": record.privileged, "status": record.status,
            "end_reason": record.end_reason, "message": record.message}
        for name in metric_names:
            value = record.metrics.get(name, math.nan)
            row[name] = float(value) if isinstance(value, int | float) else math.nan
        row.update({"energy_gain_raw_J_per_kg": raw_energy_gain(record),
                    "energy_gain_scored_J_per_kg": scored_energy_gain(record), "survived": survived(record),
                    "regret_J_per_kg": regret.get(index, math.nan), "S": scores.get(index, math.nan),
                    "soarbench_version": record.soarbench_version, "git_commit": record.git_commit})
        rows.append(row)
    columns = [*KEY_COLUMNS, *metric_names, *SCORE_COLUMNS, *PROVENANCE_COLUMNS]
    frame = pd.DataFrame(rows, columns=columns)
    return frame.astype({"seed": "int64", "privileged": "bool", "survived": "bool"}) if rows else frame


def load_results(store: str | os.PathLike[str] = "results", suite: str | None = None,
                 controller: str | None = None) -> pd.DataFrame:
    """The episodes of the results store ``store`` (a folder or a .sqlite file), one row each
    (:func:`records_frame`), optionally of one suite and/or controller; the store is opened read-only."""
    with _open(store, "store", "store", create=False, readonly=True) as reader:
        try:
            records = reader.records(suite=suite, controller=controller)
        except ValueError as error:  # a damaged row: one line
            raise InputError(str(error)) from None
    return records_frame(records)


# -------------------------------------------------------------------------------------------- evaluate


def evaluate(controller: Controller | str, suite: Any, fidelity: str = "sixdof",
             seeds: Iterable[int] | None = None, time_budget: float = 1.0) -> pd.DataFrame:
    """Fly ``controller`` over every scenario of ``suite`` in this process and return the episodes
    (:func:`records_frame`; nothing is stored).

    ``controller``: an object with the :class:`soarbench.Controller` interface (reset per episode, the
    same object throughout) or a spec as ``soarbench run`` takes one (a fresh object per episode).
    ``suite``: as :func:`run`'s ``suites``. ``seeds``: the seeds of every scenario (default: each
    scenario's own); a scenario without seeded air flies once, its first seed (:func:`run`'s rule).
    NOT isolated: the controller runs beside the simulator, as in a training script; a non-privileged
    one gets the public scenario and seed 0, so the numbers are those ``soarbench run`` stores.
    """
    from soarbench.controllers import ControllerLoadError, make_controller
    from soarbench.harness.runner import EpisodeTask, check_time_budget, run_episode
    from soarbench.model.plant import check_fidelity

    try:
        check_fidelity(fidelity, field="fidelity")
        time_budget_s = check_time_budget(time_budget)
    except ValueError as error:
        raise InputError(str(error).replace("--time-budget", "time_budget", 1)) from None
    chosen: list[int] | None = None
    if seeds is not None:
        chosen = list(seeds) if not isinstance(seeds, int) else [seeds]
        bad = [s for s in chosen if isinstance(s, bool) or not isinstance(s, int) or s < 0]
        if bad or not chosen:
            raise InputError(f"seeds must be non-negative integers (at least one), got {bad[0] if bad else chosen!r}")
    if isinstance(controller, str):
        spec, handed = controller.strip(), None
        make_controller(spec)  # an unknown or unbuildable spec: ControllerLoadError before anything flies
    elif callable(getattr(controller, "act", None)) and callable(getattr(controller, "reset", None)):
        spec, handed = str(getattr(controller, "name", type(controller).__name__)), controller
    else:
        raise ControllerLoadError(f"controller must be a spec string or an object with reset() and act(),"
                                  f" got {type(controller).__name__}")
    records = []
    for part in load_suites(suite, "suite", "suite"):
        for scenario, own in part.entries:
            flown = list(own) if chosen is None else chosen
            if not scenario.seeded:
                flown = flown[:1]
            for seed in flown:
                task = EpisodeTask(part.name, scenario, spec, seed, fidelity, time_budget_s,
                                   controller_id=spec if handed is not None else "")
                records.append(run_episode(task, controller=handed, inline=handed is None))
    return records_frame(records)


# --------------------------------------------------------------------------------- optimal references


def optimal_references(suites: Any, results: str | os.PathLike[str] = "results", max_seeds: int | None = 5,
                       jobs: int = 1, executor: str = "local", solve_missing: bool = False, **options: Any) -> Any:
    """Store the optimal-control references of ``suites``' first ``max_seeds`` seeds in ``results``
    (``soarbench optimal``), through the plug-in that declares them (entry point ``run_references`` of
    the group ``soarbench.references``: ``soarbench.optimal.references.run_references``); returns its summary.

    ``solve_missing`` False (default): only the references shipped with that plug-in, re-flown and checked
    (seconds; ``soarbench optimal --shipped-only``); True solves every missing NLP (minutes to hours each).
    ``options`` go to ``run_references`` as they are (``references``, ``starts``, ``shipped``, ``openmp``,
    ``progress``, ``on_task``). Resume = rerun: stored references are skipped.
    """
    if max_seeds is not None and (isinstance(max_seeds, bool) or not isinstance(max_seeds, int) or max_seeds < 1):
        raise InputError(f"max_seeds must be an integer >= 1 or None, got {max_seeds!r}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or not 1 <= jobs <= MAX_JOBS:
        raise InputError(f"jobs must be an integer in [1, {MAX_JOBS}], got {jobs!r}")
    if not isinstance(executor, str) or not (executor in ("local", "ray") or executor.startswith("ray://")):
        raise InputError(f"executor must be local, ray or ray://host:port, got {executor!r}")
    found = [ep for ep in importlib.metadata.entry_points(group=REFERENCES_GROUP) if ep.name == "run_references"]
    if not found:
        raise RuntimeError(f"no installed plug-in provides the optimal references (entry point run_references"
                           f" in the group {REFERENCES_GROUP}: soarbench's own optimal package, pip install -e .)")
    run_references = found[0].load()
    flown_suites = load_suites(suites)
    entries = [(s.name, scenario, tuple(seeds)[:max_seeds]) for s in flown_suites for scenario, seeds in s.entries]
    with _open(results, "results", "results", create=True) as store:
        return run_references(entries, store, jobs=jobs, executor=executor, solve_missing=solve_missing, **options)


__all__ = ["InputError", "RunResult", "evaluate", "load_results", "load_suites", "optimal_references",
           "records_frame", "run"]

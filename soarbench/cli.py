"""The ``soarbench`` command line.

Bad input gets one line naming the field and what is allowed, and exit code 2 (no traceback).
Commands of plug-ins (``soarbench optimal`` from ``optimal``, ``soarbench train td3`` and ``... correction``
from ``baselines``) join through the entry-point group ``soarbench.commands`` (:mod:`soarbench.cli_support`):
the core imports no plug-in.
"""

from __future__ import annotations

import importlib.metadata
import math
import sys
from typing import TYPE_CHECKING

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from soarbench.cli_support import COMMANDS_GROUP, command_group, console, fail, training_output
from soarbench.cli_support import open_store as _open_store
from soarbench.extras import MissingExtra, require

if TYPE_CHECKING:
    from soarbench.harness.records import EpisodeRecord

app = typer.Typer(no_args_is_help=True, context_settings={"help_option_names": ["-h", "--help"]},
                  help="soarbench: autonomous thermal-soaring benchmark.")


def _finite_or_none(value: float) -> float | None:
    """JSON has no NaN: None for a value that is not a finite number."""
    return value if math.isfinite(value) else None


def _print_version(value: bool) -> None:
    if value:
        from soarbench import __version__

        print(f"soarbench {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True,
                                       help="print soarbench's version and exit")) -> None:
    """soarbench: autonomous thermal-soaring benchmark."""


@app.command()
def airframe() -> None:
    """Print the glider's polar (stall, minimum sink, best L/D) for the 6-DOF trim and the 3-DOF model."""
    from soarbench.model.airframe import DEFAULT_AIRFRAME, MODEL_VERSION
    from soarbench.model.polar import glide_polar, source_polar

    a = DEFAULT_AIRFRAME
    console.print(f"[bold]{a.name}[/bold]  m = {a.mass} kg, b = {a.span} m, S = {a.wing_area} m^2, "
                  f"AR = {a.aspect_ratio:.2f}, W/S = {a.wing_loading:.1f} N/m^2")
    console.print(f"source: {a.source}", highlight=False)
    table = Table("quantity", "6-DOF trim", "3-DOF", "3-DOF vs 6-DOF", "source (LADAC)", "6-DOF vs source")
    polars = [glide_polar("sixdof"), glide_polar("pointmass")]
    source = source_polar(a)
    rows = [
        ("slowest steady glide (m/s)", "stall_speed", 1.0),
        ("min-sink speed (m/s)", "min_sink_speed", 1.0),
        ("min-sink rate (m/s)", "min_sink_rate", 1.0),
        ("min-sink pitch (deg)", "min_sink_pitch", 180 / math.pi),
        ("best L/D", "best_glide_ratio", 1.0),
        ("best-L/D speed (m/s)", "best_glide_speed", 1.0),
    ]
    for label, field, scale in rows:
        six, three = (getattr(p, field) * scale for p in polars)
        diff = f"{100 * (three - six) / six:+.2f} %" if abs(six) > 1e-3 else f"{three - six:+.3f}"
        theirs = getattr(source, field, None)
        cited = ("-", "-") if theirs is None else (f"{theirs:.3f}", f"{100 * (six - theirs) / theirs:+.1f} %")
        table.add_row(label, f"{six:.3f}", f"{three:.3f}", diff, *cited)
    console.print(table)
    console.print(f"model v{MODEL_VERSION}. Source: its wing points (LADAC_WING_POINTS) with this airframe's parasite "
                  f"drag; its 'slowest steady glide' is the CL_max stall ({source.stall_speed:.2f} m/s), the plants' "
                  f"the end of the steady glides the pitch autopilot holds (theta_cmd = "
                  f"{math.degrees(polars[0].pitch.max()):.2f} deg; above it the wing stalls).", highlight=False)


@app.command()
def demo(
    fidelity: str = typer.Option("sixdof", help="sixdof or pointmass"),
    pitch_deg: float = typer.Option(0.0, help="held pitch command, deg"),
    roll_deg: float = typer.Option(30.0, help="held roll command, deg"),
) -> None:
    """Fly one paper-training episode at a fixed attitude and print the energy gain."""
    from soarbench.env import training_scenario
    from soarbench.flight import Flight
    from soarbench.model.plant import PITCH_MAX, PITCH_MIN, ROLL_LIMIT, check_fidelity

    try:
        check_fidelity(fidelity)
    except ValueError as error:
        fail(str(error))
    pitch, roll = math.radians(pitch_deg), math.radians(roll_deg)
    if not (math.isfinite(pitch) and PITCH_MIN <= pitch <= PITCH_MAX):
        fail(f"--pitch-deg must be in [{math.degrees(PITCH_MIN):g}, {math.degrees(PITCH_MAX):g}], got {pitch_deg}")
    if not (math.isfinite(roll) and abs(roll) <= ROLL_LIMIT):
        fail(f"--roll-deg must be in [-{math.degrees(ROLL_LIMIT):g}, {math.degrees(ROLL_LIMIT):g}], got {roll_deg}")
    flight = Flight(training_scenario(), fidelity, seed=0)
    reading = flight.reset()
    energy0, total = reading.energy, 0.0
    while not reading.done:
        reading = flight.step((pitch, roll))
        total += reading.reward
    console.print(f"{fidelity}: fixed attitude theta = {pitch_deg:g} deg, phi = {roll_deg:g} deg, "
                  f"{reading.time:.0f} s, end: {reading.end_reason}")
    console.print(f"energy gain {total:.1f} J/kg (from {energy0:.1f} J/kg), final altitude "
                  f"{reading.altitude:.1f} m, airspeed {reading.airspeed:.2f} m/s")


@app.command()
def run(
    suite: str = typer.Option(..., "--suite", help="suite name(s), comma separated, or a suite file path"),
    controller: str = typer.Option(..., "--controller", help="controller name(s) or module:attr, comma separated;"
                                   " 'all' = every registered one not marked expensive; NAME@all = every"
                                   " training seed of NAME"),
    results: str = typer.Option("results", "--results", help="results store (folder or .sqlite file)"),
    jobs: int = typer.Option(1, "-j", "--jobs", help="worker processes"),
    executor: str = typer.Option("local", help="local, ray, or ray://host:port"),
    fidelity: str = typer.Option("sixdof", help="sixdof or pointmass"),
    time_budget: float = typer.Option(1.0, help="CPU seconds a controller may take per decision (0 < s <= 3600);"
                                      " reset: 5x"),
    retry_failed: bool = typer.Option(False, "--retry-failed", help="fly stored controller_error, timeout and"
                                      " controller_crashed rows again (infrastructure_error rows always are)"),
    memory_limit: float = typer.Option(4.0, "--memory-limit", help="GiB of address space each controller's"
                                       " own process may use (0 < GiB <= 1024)"),
    build_timeout: float = typer.Option(300.0, "--build-timeout", help="wall seconds building a controller may"
                                        " take, each time it is built (0 < s <= 86400)"),
) -> None:
    """Fly every scenario x seed of the suites with every controller; resumes where a run stopped."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    from soarbench.api import InputError
    from soarbench.api import run as run_suites
    from soarbench.controllers import ControllerLoadError
    from soarbench.suites import SuiteError

    columns = ("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
    progress = Progress(*columns, console=console, transient=False)
    bar: list = []

    def advance(done: int, total: int) -> None:
        if not bar:  # the first call comes after the workers start: forked before the bar's thread exists
            progress.start()
            bar.append(progress.add_task("episodes", total=total))
        else:
            progress.advance(bar[0])

    try:
        result = run_suites(suite, controller, results=results, jobs=jobs, executor=executor, fidelity=fidelity,
                            time_budget=time_budget, retry_failed=retry_failed, progress=advance,
                            memory_limit=memory_limit, build_timeout=build_timeout,
                            on_note=lambda line: print(f"note: {line}", file=sys.stderr))
    except InputError as error:  # the refusal naming the option (--jobs ...), not the library's parameter
        fail(error.option_message)
    except (ControllerLoadError, SuiteError) as error:
        fail(str(error))
    finally:
        progress.stop()
    for line in result.lines():
        console.print(line, highlight=False, markup=False, soft_wrap=True)  # a long store path stays on its line


@app.command("list")
def list_(what: str = typer.Argument(..., help="suites or controllers"),
          as_json: bool = typer.Option(False, "--json", help="one JSON document: a list of suite names, or"
                                       " controller name -> module:attr")) -> None:
    """List the built-in suites or the registered controllers."""
    import json

    if what == "suites":
        from soarbench.suites import list_suites

        names = list_suites()
        if as_json:
            print(json.dumps(names))
            return
        for name in names:
            console.print(name, highlight=False)
    elif what == "controllers":
        from soarbench.controllers import ControllerLoadError, available_controllers, population

        registered = available_controllers()
        members = {}
        for name in registered:
            try:
                members[name] = population(name)
            except ControllerLoadError:  # a plug-in that does not load: listed, without a population
                members[name] = ()
        if as_json:
            listing = {**registered, **{f"{name}@{seed}": registered[name]
                                        for name, seeds in members.items() for seed in seeds}}
            print(json.dumps(listing, sort_keys=True))
            return
        for name, target in registered.items():
            seeds = members[name]
            also = f"; training seeds: {', '.join(f'{name}@{s}' for s in seeds)} ({name}@all)" if seeds else ""
            console.print(f"{name}  ({target}{also})", highlight=False, soft_wrap=True)
    else:
        fail(f"list takes 'suites' or 'controllers', got {what!r}")


def _print_unwrapped(table: Table, fit: Console | None = None) -> None:
    """Print ``table``: on a terminal it fits the terminal; piped (files, scripts, tests), each row stays one line.

    ``fit``: wrap the table to that console's width instead, wider only where a column that must not wrap
    (a controller's name) needs it.
    """
    from rich.measure import Measurement

    if fit is not None:
        def least(column) -> int:  # a no-wrap column at its full width; any other folds down to 6 characters
            if not column.no_wrap:
                return 6
            options = fit.options.update(width=100_000)
            return max(Measurement.get(fit, options, text).maximum for text in (column.header, *column.cells))

        needed = sum(least(column) + 2 for column in table.columns)  # + the padding
        target = fit if needed <= fit.width else Console(width=needed, force_terminal=fit.is_terminal)
        target.print(table)
        return
    if console.is_terminal:
        console.print(table)
        return
    needed = Measurement.get(console, console.options.update(width=100_000), table).maximum
    # print() clamps a width to the console's, so a console of the table's own width prints it
    Console(width=max(console.width, needed)).print(table)


def _recompute_metrics(store) -> None:
    """``results --recompute``: every registered metric from each stored trajectory, written back.

    Records without a trajectory (a solver failure, steady circling, a flight that never started) are
    left as they are; one (suite, controller) at a time, so only its trajectories are in memory.
    """
    import warnings

    from soarbench.harness.metrics import has_trajectory, recompute_record, registered_metrics

    with warnings.catch_warnings(record=True) as caught:  # a plug-in that cannot load: its one line, once
        warnings.simplefilter("always")
        specs = registered_metrics()
    for warning in caught:
        print(f"warning: {warning.message}", file=sys.stderr)
    groups = sorted({(r.suite, r.controller) for r in store.records()})
    changed = unchanged = left = 0
    for suite_name, controller in groups:
        updates = []
        for record in store.records(suite=suite_name, controller=controller, with_trajectories=True):
            if not has_trajectory(record):
                left += 1
                continue
            try:
                outcome = recompute_record(record)
            except (ValueError, KeyError) as error:  # a scenario this soarbench cannot rebuild (a missing plug-in)
                print(f"warning: {suite_name}/{record.scenario_name}/{controller}/{record.seed}: not recomputed"
                      f" ({' '.join(str(error).split())})", file=sys.stderr)
                left += 1
                continue
            assert outcome is not None
            new, failures = outcome
            for line in failures:
                print(f"warning: {suite_name}/{record.scenario_name}/{controller}/{record.seed}: metric {line};"
                      " stored as NaN", file=sys.stderr)
            if _same_metrics(new, record):
                unchanged += 1
            else:
                updates.append(new)
        changed += store.update_metrics(updates)
    print(f"recomputed {len(specs)} metrics from the stored trajectories: {changed} records changed,"
          f" {unchanged} unchanged, {left} without a trajectory left as they are", file=sys.stderr)


def _same_metrics(a, b) -> bool:
    """Whether two records hold the same metrics bit for bit (NaN equal to NaN) and the same versions."""
    return a.metrics_version == b.metrics_version and a.metrics.keys() == b.metrics.keys() and all(
        np.float64(a.metrics[name]).tobytes() == np.float64(b.metrics[name]).tobytes() for name in a.metrics)


def _json_number(value: object) -> float | None:
    """A stored metric for JSON: the number, or None for NaN, infinities and what is not a number."""
    try:
        return _finite_or_none(float(value))  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None


@app.command()
def results(
    path: str = typer.Argument(..., help="results store"),
    as_json: bool = typer.Option(False, "--json", help="JSON lines, one per episode, with every stored metric"),
    wide: bool = typer.Option(False, "--wide", help="every column of the report's summary (about 260 characters)"),
    recompute: bool = typer.Option(False, "--recompute",
                                   help="compute every registered metric again from the stored trajectories"
                                        " and store them (nothing is flown again)"),
) -> None:
    """Summarise a results store: a row per suite x controller x fidelity, or JSON lines with --json."""
    store = _open_store(path, create=False)
    with store:
        try:
            if recompute:
                _recompute_metrics(store)
            records = store.records()
        except ValueError as error:  # a damaged row (undecodable metrics_json, ...): one line
            fail(str(error))
    if as_json:
        _print_results_json(records)
    else:
        _print_results_table(records, wide)


def _print_results_json(records: list[EpisodeRecord]) -> None:
    """One JSON line per episode: its keys, the raw and the scored gain, S, regret, every stored metric."""
    import json

    from soarbench.report.analysis import normalised_scores, regrets, scored_energy_gain, survived
    from soarbench.report.build import in_sample, training_digests

    scores = normalised_scores(records)
    regret = regrets(records)
    trained = training_digests(records)
    for i, r in enumerate(records):
        print(json.dumps({
            "suite": r.suite, "controller": r.controller, "controller_version": r.controller_version,
            "privileged": r.privileged, "scenario": r.scenario_name, "seed": r.seed, "fidelity": r.fidelity,
            "energy_gain_J_per_kg": r.metrics.get("energy_gain_J_per_kg"),  # raw, at the flight's end
            # the scored gain (an early end charged, soarbench.report.analysis) and what it stands on
            "energy_gain_scored_J_per_kg": _finite_or_none(scored_energy_gain(r)), "survived": survived(r),
            **{name: _json_number(r.metrics.get(name, math.nan))
               for name in ("captured", "altitude_gain_m", "decision_time_ms")},
            "score_S": scores.scores.get(i), "regret_J_per_kg": regret.get(i),
            "status": r.status, "end_reason": r.end_reason, "message": r.message,
            # true: flown on a fidelity the controller does not declare it was trained for; null: it declares none
            "off_training_fidelity": (None if not math.isfinite(r.metrics.get("off_training_fidelity", math.nan))
                                      else r.off_training_fidelity),
            # true: a trained controller flown on its training scenario; null: no training scenario known
            "in_sample": in_sample(r, trained),
            "metrics": {name: _json_number(value) for name, value in sorted(r.metrics.items())},
        }, sort_keys=True))
    for line in scores.beats:
        print(f"warning: {line}", file=sys.stderr)


def _print_results_table(records: list[EpisodeRecord], wide: bool) -> None:
    """The report's summary table (brief, or ``wide``: every column) and its legend."""
    import os

    from rich import box

    from soarbench.report.context import IN_SAMPLE_MARK, OFF_FIDELITY_MARK, PRIVILEGED_MARK
    from soarbench.report.summary import summary

    result = summary(records)  # the report's own summary: one definition of every column
    out = console
    if not wide and not console.is_terminal:  # piped: COLUMNS wide, else 100
        columns = os.environ.get("COLUMNS", "")
        out = Console(width=int(columns) if columns.isdigit() and int(columns) > 0 else 100)
    if wide:
        table = Table(*result.full.header)
    else:
        table = Table(box=box.SIMPLE_HEAD, pad_edge=False)
        for index, name in enumerate(result.brief.header):
            # a controller's name is never cut, nor S and its interval: the other columns wrap instead
            table.add_column(name, no_wrap=index in (0, 4), overflow="fold", justify="left" if index < 3 else "right")
    for row in (result.full if wide else result.brief).rows:
        table.add_row(*(escape(c.text) for c in row))
    _print_unwrapped(table, fit=None if wide else out)

    def say(text: str) -> None:
        out.print(text, highlight=False, markup=False)

    if not wide:
        say("S: normalised score, IQM [95 % CI]; ΔE: mean scored energy gain (J/kg); regret: mean E_opt − E"
            " (J/kg); --wide: every column")
    say(f"{PRIVILEGED_MARK} privileged (reads the true air: a ceiling, not a competitor)")
    say(f"{OFF_FIDELITY_MARK} flown on a fidelity it was not trained for")
    say(f"{IN_SAMPLE_MARK} in-sample: some runs flew a scenario the controller was trained on")
    say("dE is scored: a flight ended at a limit is charged the still-air minimum-sink loss for the rest of the"
        " horizon (soarbench report has the legend)")
    for note in result.notes:
        say(note)
    if result.scores.missing:
        say("S and regret need the wings-level and optimal-interface records (soarbench run --controller"
            " wings-level; soarbench optimal):")
        for line in result.scores.missing:
            say(f"  {line}")
    for line in result.scores.beats:
        out.print(f"[bold red]REFERENCE BEATEN[/]: {escape(line)}", highlight=False)


@app.command()
def export(
    path: str = typer.Argument(..., help="results store"),
    out: str = typer.Option(..., "--out", help="output file"),
    fmt: str = typer.Option("csv", "--format", help="csv or parquet"),
) -> None:
    """Export a results store, one row per episode, to CSV or Parquet."""
    if fmt not in ("csv", "parquet"):
        fail(f"--format must be csv or parquet, got {fmt!r}")
    from soarbench.harness.export import export_store

    store = _open_store(path, create=False)
    with store:
        try:
            export_store(store, out, fmt)
        except ValueError as error:
            fail(str(error))
    console.print(f"wrote {out}", highlight=False)


# ------------------------------------------------------------------ report and IGC export


def _report_records(path: str, with_trajectories: bool, suite: str | None = None,
                    controller: str | None = None) -> list:
    """Records of an existing store, opened read-only (reporting never changes the file)."""
    from pathlib import Path

    from soarbench.harness.store import ResultStore

    if not path.strip():
        fail("RESULTS must name a results store (a folder or a .sqlite file), got ''")
    if not Path(path).exists():
        fail(f"results {path!r} does not exist")
    try:
        with ResultStore(path, readonly=True) as store:
            return store.records(suite=suite, controller=controller, with_trajectories=with_trajectories)
    except ValueError as error:
        fail(str(error))
    return []  # not reached: fail() exits


@app.command()
def report(
    results_path: str = typer.Argument(..., metavar="RESULTS", help="results store (folder or .sqlite file)"),
    out: str = typer.Option(..., "--out", help="output folder: index.html, report.md and figures/"),
    title: str = typer.Option("soarbench comparison report", help="page title"),
    load_controllers: bool = typer.Option(False, "--load-controllers", help="also import the module:attr"
                                          " controllers named in the store, for their policy maps (runs their"
                                          " code; by default only registered controllers are loaded)"),
) -> None:
    """Write the comparison report (offline HTML + Markdown, figures as PNG files) of a results store."""
    from pathlib import Path

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    for module in ("matplotlib", "jinja2"):  # before anything is read or written
        require(module, "soarbench report")
    from soarbench.report import write_report

    if out.startswith("-"):  # `report --out --help` must not write a folder named --help
        fail(f"--out must name a folder, not an option (it starts with '-'), got {out!r}; write ./{out} for such a"
             " folder")
    if Path(out).exists() and not Path(out).is_dir():
        fail(f"--out {out!r} is a file; give a folder for index.html, report.md and figures/")
    records = _report_records(results_path, with_trajectories=True)
    columns = ("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
               TextColumn("{task.fields[what]}", markup=False))
    with Progress(*columns, console=console, transient=False) as progress:
        bar = progress.add_task("figures", total=None, what="")

        def advance(done: int, total: int, what: str) -> None:
            progress.update(bar, completed=done, total=total, what=what)

        try:
            # a results file is data: names read from it are imported only when asked (--load-controllers)
            chosen = sorted({r.controller for r in records}) if load_controllers else True
            files = write_report(records, out, title, progress=advance, load_controllers=chosen)
        except OSError as error:
            fail(f"cannot write the report to {out!r}: {error.strerror or error}")
    console.print(f"{len(records)} episodes, {len(files.figures)} figures -> {files.index_html}"
                  f" and {files.report_md.name}", highlight=False)
    if files.problems:
        console.print(f"{len(files.problems)} missing or failed items: see the report's"
                      " 'Missing or failed' section", highlight=False)


@app.command("export-igc")
def export_igc_command(
    results_path: str = typer.Argument(..., metavar="RESULTS", help="results store (folder or .sqlite file)"),
    episode: str = typer.Option(..., "--episode", help="SUITE/SCENARIO/CONTROLLER/SEED"),
    out: str = typer.Option(..., "--out", help="the .igc file to write"),
    lat: float = typer.Option(46.0, "--lat", help="latitude of the local origin (thermal centre), deg N"),
    lon: float = typer.Option(8.0, "--lon", help="longitude of the local origin, deg E"),
) -> None:
    """Export one episode as an IGC file (marked simulated; flat-earth mapping around --lat/--lon)."""
    require("aerofiles", "soarbench export-igc")
    from soarbench.report import export_igc

    parts = episode.split("/")
    if len(parts) < 4 or not all(parts):
        fail(f"--episode must be SUITE/SCENARIO/CONTROLLER/SEED, got {episode!r}")
    # suite and scenario names hold no "/" (soarbench.scenario_checks' name rule); a controller may
    # (sb3:ALGO:dir/model.zip, a declared name): it is everything between the scenario and the seed
    suite, scenario, controller, seed_text = parts[0], parts[1], "/".join(parts[2:-1]), parts[-1]
    try:
        seed = int(seed_text)
    except ValueError:
        fail(f"--episode seed must be an integer, got {seed_text!r}")
    if not (math.isfinite(lat) and -89.0 <= lat <= 89.0):
        fail(f"--lat must be in [-89, 89] deg, got {lat}")
    if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
        fail(f"--lon must be in [-180, 180] deg, got {lon}")
    matches = [r for r in _report_records(results_path, True, suite=suite, controller=controller)
               if r.scenario_name == scenario and r.seed == seed]
    if not matches:
        stored = [f"{r.suite}/{r.scenario_name}/{r.controller}/{r.seed}"
                  for r in _report_records(results_path, with_trajectories=False)]
        near = [name for name in stored if name.startswith(f"{suite}/")] or stored
        shown = ", ".join(near[:8]) + (f" (and {len(near) - 8} more)" if len(near) > 8 else "")
        fail(f"episode {episode!r} is not in {results_path!r}; stored: {shown or 'no episodes'}")
    record = matches[0]
    try:
        fixes = export_igc(record, out, reference_lat=lat, reference_lon=lon)
    except (ValueError, ImportError) as error:
        fail(str(error))
    except OSError as error:
        fail(f"cannot write {out!r}: {error.strerror or error}")
    note = (f" (of {len(matches)} stored: fidelity {record.fidelity}, version {record.controller_version})"
            if len(matches) > 1 else "")
    console.print(f"wrote {out}: {fixes} fixes{note}", highlight=False)


def train_sb3(
    algo: str = typer.Option("SAC", "--algo", help="SAC, PPO or TD3 (stable-baselines3; SB3's default hyperparameters"
                             " unless --hyperparams)"),
    suite: str = typer.Option("paper-t2", "--suite",
                              help="built-in suite or suite file: each episode draws one of its scenarios"),
    seeds: int = typer.Option(5, "--seeds", help="agents to train (seeds 0 .. N-1)"),
    timesteps: int = typer.Option(20_000, "--timesteps", help="1 s environment steps per seed"),
    out: str = typer.Option(None, "--out", help="output folder (default: runs/sb3-<algo> under the working directory)"),
    fidelity: str = typer.Option("sixdof", help="sixdof or pointmass"),
    stop_rule: bool = typer.Option(False, "--stop-rule/--no-stop-rule",
                                   help="also stop at the paper's plateau: 40-episode mean return within 100 J/kg"),
    jobs: int = typer.Option(1, "-j", "--jobs", help="seeds trained side by side, each in its own process"),
    hyperparams: str = typer.Option(None, "--hyperparams", help="YAML file, rl-zoo style: ALGO: {batch_size: 256,"
                                    " policy_kwargs: \"dict(net_arch=[64, 64])\"}; recorded in manifest.json"),
    eval_suite: str = typer.Option("general", "--eval-suite", help="suite the printed evaluation command flies;"
                                   " checked disjoint from the training suite by scenario digest"),
    resume: bool = typer.Option(False, "--resume", help="keep the seeds already finished in --out with these"
                                " settings; train the rest"),
) -> None:
    """Train SB3 agents over a suite; write model_<seed>.zip, seed_<seed>_episodes.csv and manifest.json."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TimeRemainingColumn

    from soarbench.sb3 import train_sb3_command

    columns = ("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
               TimeRemainingColumn(), "{task.fields[note]}")
    with Progress(*columns, console=console) as progress:
        bars: dict[int, TaskID] = {}

        def update(event) -> None:
            if event.seed not in bars:
                bars[event.seed] = progress.add_task(f"seed {event.seed} steps", total=event.total, note="")
            last = "-" if event.last_return is None else f"{event.last_return:.0f}"
            # a finished seed fills its bar at the steps it took (the stop rule may end it early, PPO late)
            progress.update(bars[event.seed], completed=event.steps, total=event.steps if event.done else event.total,
                            note=f"episodes {event.episodes}, last return {last} J/kg")

        text = training_output(out, lambda: train_sb3_command(
            algo=algo, suite=suite, seeds=seeds, timesteps=timesteps, out=out, fidelity=fidelity,
            stop_rule=stop_rule, progress=update, jobs=jobs, hyperparams=hyperparams, eval_suite=eval_suite,
            resume=resume))
    console.print(text, highlight=False, markup=False)


def _add_plugin_commands(target: typer.Typer) -> None:
    """Let every installed plug-in of the entry-point group ``soarbench.commands`` register its commands.

    Each entry point names a callable that receives the root app (:mod:`soarbench.cli_support`). One
    that cannot be imported or raises gets one warning line on stderr; every other command still works.
    """
    for entry in sorted(importlib.metadata.entry_points(group=COMMANDS_GROUP), key=lambda ep: ep.name):
        try:
            entry.load()(target)
        except Exception as error:  # noqa: BLE001 - a broken plug-in must not take the core's commands down
            reason = " ".join(f"{type(error).__name__}: {error}".split())
            print(f"warning: commands of plug-in {entry.name!r} ({entry.value}) not loaded: {reason}",
                  file=sys.stderr)


_add_plugin_commands(app)
# the core's own training command joins the group after the plug-ins' (train td3, correction, sb3)
command_group(app, "train", "Train learned controllers.").command("sb3")(train_sb3)


_SIGNALLED: list[str] = []  # the signal that ended this process (SIGTERM), for main's one line


def _terminated(signum: int, frame: object) -> None:
    """SIGTERM ends a run like Ctrl-C: worker processes are stopped, stored records are kept."""
    import signal

    if not _SIGNALLED:
        _SIGNALLED.append(signal.Signals(signum).name)
    raise KeyboardInterrupt


def _stopped() -> None:
    """One line and exit 130 (128 + SIGINT, as a shell reports Ctrl-C), for Ctrl-C and SIGTERM alike."""
    what = _SIGNALLED[0] if _SIGNALLED else "Ctrl-C"
    print(f"error: interrupted ({what}); every record stored before it is kept", file=sys.stderr)
    sys.exit(130)


def _environment_failure(error: BaseException) -> tuple[str, int] | None:
    """(one line, exit code) for a failure of the machine, not of soarbench: a full disk or a file size limit
    (exit 1: what was stored is kept, SQLite rolled back the open transaction), a path too long (exit 2).
    None for anything else (a bug keeps its traceback)."""
    import errno
    import sqlite3

    seen: set[int] = set()
    current: BaseException | None = error
    while current is not None and id(current) not in seen:
        seen.add(id(current))
        notes = " ".join(getattr(current, "__notes__", ()))
        where = f" ({notes})" if notes else ""
        if isinstance(current, OSError) and current.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
            target = f" {current.filename}" if current.filename else ""
            return (f"cannot write{target}: {current.strerror or current}{where}; nothing stored before is lost, free"
                    " some space and run the command again (it resumes)", 1)
        if isinstance(current, OSError) and current.errno == errno.ENAMETOOLONG:
            name = str(current.filename or "")
            shown = f" {name[:60]}...({len(name)} characters)" if len(name) > 80 else f" {name}" if name else ""
            return f"path{shown}: {current.strerror}; give a shorter path", 2
        if isinstance(current, sqlite3.DatabaseError) and any(
                text in str(current).lower() for text in ("disk is full", "disk i/o error")):
            return (f"cannot write the results store{where}: {current} (a full disk or a file size limit); nothing"
                    " stored before is lost, free some space and run the command again (it resumes)", 1)
        current = current.__cause__ or current.__context__
    return None


def main() -> None:
    """Entry point: click's usage errors (unknown option, wrong type, missing argument) become one line, and so do
    an interrupt (SIGTERM, Ctrl-C: exit 130), a full disk (exit 1) and a path too long (exit 2)."""
    import signal

    signal.signal(signal.SIGTERM, _terminated)
    if hasattr(signal, "SIGXFSZ"):  # past RLIMIT_FSIZE a write fails with EFBIG (one line) instead of a core dump
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    # typer vendors click; its UsageError is the base of BadParameter, which typer exports
    usage_error = typer.BadParameter.__mro__[1]
    try:
        code = app(standalone_mode=False)
    except usage_error as error:  # type: ignore[misc]  # click's UsageError (an Exception), typed as a bare type
        message = " ".join(error.format_message().split())
        if not message:  # bare `soarbench`: the help was printed
            sys.exit(0)
        print(f"error: {message}", file=sys.stderr)
        sys.exit(2)
    except (typer.Abort, KeyboardInterrupt):
        _stopped()
    except MissingExtra as error:  # an optional dependency is not installed: which one, and the extra to install
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)
    except Exception as error:
        if _SIGNALLED:  # the interrupt came back as another error (CasADi wraps one raised inside an IPOPT callback)
            _stopped()
        failure = _environment_failure(error)
        if failure is None:
            raise
        print(f"error: {' '.join(failure[0].split())}", file=sys.stderr)
        sys.exit(failure[1])
    if code == 130:  # typer returns 130, silently, for a KeyboardInterrupt (Ctrl-C, or SIGTERM via _terminated)
        _stopped()
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()

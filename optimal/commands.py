"""``soarbench optimal``: the optimal-control references as a command of the CLI.

Registered through the entry-point group ``soarbench.commands`` (:mod:`soarbench.cli_support`), as a
user's package would register one; CasADi and the references are imported only when the command runs.
"""

from __future__ import annotations

import math
import os

import typer

from soarbench.cli_support import console, fail, load_suites, open_store

# One solve per seed of a turbulent scenario takes ~10-50 min on two cores: 10000 seeds is already years of
# solving, so a larger number is a typo (10^21 once started solving), refused before anything runs [C].
MAX_SEEDS = 10_000


def register(app: typer.Typer) -> None:
    """Add ``soarbench optimal`` and ``soarbench optimal export`` to the CLI (the ``soarbench.commands`` entry
    point)."""
    group = typer.Typer(help=optimal.__doc__)
    group.callback(invoke_without_command=True)(optimal)
    group.command("export")(export)
    app.add_typer(group, name="optimal")


_STORES = typer.Argument(..., help="results stores (folders or .sqlite files) holding the solves")


def export(
    stores: list[str] = _STORES,
    suites: str = typer.Option(..., "--suites", help="suite names, comma separated: their scenarios' references"),
    out: str = typer.Option(None, "--out", help="file to write [default: the package's shipped file]"),
) -> None:
    """Write the shipped references file from the references stored in STORES.

    The maintainers' step after make paper. It warns of every interface ceiling that a stored rival flight beats,
    and writes the file all the same.
    """
    from soarbench.harness.records import Status
    from soarbench.optimal.shipped import SHIPPED_FILE, export_references

    names = [name.strip() for name in suites.split(",") if name.strip()]
    if not names:
        fail("--suites must name at least one suite (soarbench list suites)")
    target = out or str(SHIPPED_FILE)
    try:
        done = export_references(stores, names, target)
    except ValueError as error:  # bad input: one line, exit 2, the file as it was
        fail(str(error))
    for line in done.beaten:
        console.print(f"warning: {line}", style="yellow", highlight=False, markup=False)
    failed = sum(entry["status"] != Status.OK for entry in done.entries)
    ceilings = "interface ceiling" if len(done.beaten) == 1 else "interface ceilings"
    below = f"; {len(done.beaten)} {ceilings} below a rival flight (warned above)" if done.beaten else ""
    console.print(f"{len(done.entries)} shipped references ({failed} solver failures){below} -> {target}",
                  highlight=False, markup=False)


def optimal(
    context: typer.Context,
    suite: str = typer.Option(None, "--suite", help="suite name(s), comma separated, or a suite file path"
                              " [required]"),
    results: str = typer.Option("results", "--results", help="results store (folder or .sqlite file)"),
    reference: str = typer.Option("all", "--reference",
                                  help="optimal-interface, optimal-airframe, steady-circling (comma separated) or all"),
    jobs: int = typer.Option(1, "-j", "--jobs", help="worker processes"),
    executor: str = typer.Option("local", help="local, ray, or ray://host:port"),
    starts: int = typer.Option(2, "--starts", help="simple flights per solve (both turn directions from 2; 0:"
                               " none, IPOPT polishes the global search's best only, and the airframe reference"
                               " takes one); a solved neighbour's optimum is one start more"),
    search_budget: int = typer.Option(3000, "--search-budget", help="flights per global search before IPOPT"
                                      " (the orbit law about each thermal, 10 s command segments; differential"
                                      " evolution through the batched plant; its best is IPOPT's first start);"
                                      " 0: none"),
    max_seeds: int = typer.Option(None, "--max-seeds", help="solve only the first N seeds of each scenario"
                                  " (turbulence: one solve per seed)"),
    improve: bool = typer.Option(False, "--improve", help="then re-solve every interface reference of these"
                                 " suites and seeds that a stored flight beats (a controller's, the mirror image's"
                                 " reference, a same-structure flight's optimum flown here, the airframe reference"
                                 " tracked by the 6-DOF), from that flight, and"
                                 " every airframe reference that its interface reference beats, from that flight"),
    shipped: str = typer.Option("builtin", "--shipped", help="shipped references to take after re-flying them:"
                                " builtin (the package's), a file, or none (solve everything)"),
    verify: bool = typer.Option(False, "--verify", help="solve the suite's shipped references again and compare"
                                " (stores nothing)"),
    shipped_only: bool = typer.Option(False, "--shipped-only", help="take the shipped references and solve no"
                                      " interface or airframe NLP: what is not shipped is listed, not solved (the"
                                      " steady-circling climbs, milliseconds each, are computed as always)"),
    scenario: str = typer.Option(None, "--scenario", help="only these scenarios of the suites (names, comma"
                                 " separated)"),
    attack: bool = typer.Option(False, "--attack", help="solve nothing: fly global searches the solver does not"
                                " use (command segments, an orbit law; differential evolution through the batched"
                                " plant) against the suite's shipped interface references and list any flight above"
                                " one; exit 1 if one is beaten"),
    budget: int = typer.Option(6000, "--budget", help="--attack: flights per search family and reference"),
    search_seed: int = typer.Option(1, "--search-seed", help="--attack: the searches' seed (the solver's own"
                                    " global search uses seed 0)"),
    openmp: bool = typer.Option(None, "--openmp/--no-openmp", help="evaluate an NLP's nodes in parallel (interface"
                                " and airframe; OpenMP threads; the same numbers), in air without turbulence."
                                " Default: on where one solve runs at a time (-j 1, local) on a machine with more"
                                " than one core"),
) -> None:
    """Compute the optimal-control references of every scenario x seed; cached by scenario and model version.

    References of the built-in suites ship with soarbench: each is taken after its commands re-fly to its
    energy through the simulator's own step (milliseconds), and refused, naming the scenario, otherwise.
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from soarbench.optimal._compile import PROGRESS_EVERY
    from soarbench.optimal.references import plan, run_references

    if context.invoked_subcommand:  # soarbench optimal export: the group's own options are not used
        return
    if suite is None:
        fail("--suite is required: suite name(s), comma separated, or a suite file path (soarbench list suites)")
    names = _checked_options(jobs, starts, search_budget, executor, reference)
    entries = _entries(suite, max_seeds, scenario)
    shipped_file = _shipped_file(shipped, shipped_only)
    if attack:
        _attack(suite, entries, max_seeds, budget, search_seed, shipped_file)
        return
    if openmp is None:
        openmp = parallel_nodes_by_default(jobs, executor)
    if verify:
        _verify(entries, names, starts, shipped_file, openmp, search_budget)
        return
    store = open_store(results, create=True)
    total = len(plan(entries, names, starts, search_budget))
    columns = ("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with store, Progress(*columns, console=console) as progress:
        bar = progress.add_task("references", total=total)

        def finished(task) -> None:
            progress.advance(bar)
            if not console.is_terminal:  # a log has no live bar: one line per finished solve instead
                done = int(progress.tasks[0].completed)
                console.print(f"{done}/{total} {task.reference} {task.scenario.name} seed {task.air_seed}"
                              f" done at {progress.tasks[0].elapsed:.0f} s", highlight=False, markup=False)

        summary = run_references(entries, store, names, jobs=jobs, executor=executor, starts=starts,
                                 search_budget=search_budget,
                                 on_task=finished, shipped=shipped_file, solve_missing=not shipped_only,
                                 openmp=openmp, progress=PROGRESS_EVERY)
    _print_summary(summary, shipped_only, store.path)
    if improve:
        _improve(results, entries, openmp)


def _checked_options(jobs: int, starts: int, search_budget: int, executor: str, reference: str) -> list[str]:
    """The reference names ``--reference`` asks for, after the numbers and the executor are checked (a bad one:
    :func:`fail`)."""
    from soarbench.optimal.references import REFERENCES

    if jobs < 1:
        fail(f"--jobs must be >= 1, got {jobs}")
    if starts < 0:
        fail(f"--starts must be >= 0, got {starts}")
    if not 0 <= search_budget <= MAX_ATTACK_BUDGET:
        fail(f"--search-budget must be in [0, {MAX_ATTACK_BUDGET}] flights, got {search_budget}")
    if starts == 0 and search_budget == 0:
        fail("--starts 0 needs a global search to start from (--search-budget > 0)")
    if not (executor in ("local", "ray") or executor.startswith("ray://")):
        fail(f"--executor must be local, ray or ray://host:port, got {executor!r}")
    names = list(REFERENCES) if reference.strip() == "all" else [n.strip() for n in reference.split(",") if n.strip()]
    for name in names:
        if name not in REFERENCES:
            fail(f"--reference must be one of {', '.join(REFERENCES)} or all, got {name!r}")
    return names


def _entries(suite: str, max_seeds: int | None, scenario: str | None) -> list:
    """The (suite, scenario, seeds) entries of ``--suite``, ``--max-seeds`` and ``--scenario`` (bad input:
    :func:`fail`)."""
    suites = load_suites(suite)
    if max_seeds is not None and not 1 <= max_seeds <= MAX_SEEDS:
        most = max((len(seeds) for s in suites for _, seeds in s.entries), default=0)
        fail(f"--max-seeds must be in [1, {MAX_SEEDS}], got {max_seeds} (these suites' scenarios have at most"
             f" {most} seeds)")
    entries = [(s.name, flight, seeds[:max_seeds]) for s in suites for flight, seeds in s.entries]
    if scenario is not None:
        entries = _only_scenarios(entries, scenario, suite)
    return entries


def _shipped_file(shipped: str, shipped_only: bool):
    """The shipped references file ``--shipped`` names (None: ``none``), checked to load as one (else
    :func:`fail`)."""
    from pathlib import Path

    from soarbench.optimal.shipped import SHIPPED_FILE

    shipped_file = None if shipped == "none" else SHIPPED_FILE if shipped == "builtin" else Path(shipped)
    if shipped_only and shipped_file is None:
        fail("--shipped-only needs shipped references (--shipped builtin or a file), got --shipped none")
    if shipped_file is not None and not shipped_file.is_file():
        fail(f"--shipped must be builtin, none or an existing file, got {shipped!r}")
    if shipped_file is not None:
        from soarbench.optimal.shipped import load_entries

        try:
            load_entries(shipped_file)
        except (ValueError, KeyError, TypeError) as error:  # json.JSONDecodeError is a ValueError
            fail(f"--shipped {shipped}: not a shipped references file ({error})")
    return shipped_file


def _print_summary(summary, shipped_only: bool, path) -> None:
    """What a run did, one line, then the references not shipped and those refused (a refusal: exit 1)."""
    # steady circling is a centred circle's trim (milliseconds), not one of the NLPs --shipped-only leaves out
    solved = "no interface or airframe NLP solved (--shipped-only)" if shipped_only else \
        f"{summary.solved} interface or airframe NLP{'' if summary.solved == 1 else 's'} solved"
    console.print(f"{summary.shipped} shipped (re-flown and checked), {solved}, {summary.failures} failure records,"
                  f" {summary.computed} steady-circling climb{'' if summary.computed == 1 else 's'} computed"
                  f" (a centred circle's trim, milliseconds each), {summary.copied} records copied from other suites,"
                  f" {summary.skipped} already stored -> {path}", highlight=False, soft_wrap=True)
    if summary.held:
        console.print(f"{summary.held} solve{'' if summary.held == 1 else 's'} left to another run on this store"
                      " (it holds the lease; run this command again once it is done to see them stored)",
                      highlight=False)
    if summary.not_shipped:
        console.print(f"{len(summary.not_shipped)} references not shipped and not solved (--shipped-only; without it"
                      " soarbench optimal solves them):", highlight=False)
        for line in summary.not_shipped:
            console.print(f"  {line}", highlight=False, markup=False)
    for line in summary.refused:
        console.print(f"[bold red]REFUSED[/]: {line}", highlight=False)
    if summary.refused:
        console.print("a refused reference is not stored; --shipped none solves it instead", highlight=False)
        raise typer.Exit(code=1)


def _improve(results: str, entries, openmp: bool) -> None:
    """``--improve``: the stored interface, then airframe references of ``entries`` re-solved where a stored
    flight beats them, one line per re-solve."""
    from soarbench.optimal.references import improve_airframe_references, improve_interface_references

    with open_store(results, create=False) as improving:
        flights = {(sc.digest(), int(seed)) for _, sc, seeds in entries for seed in seeds}
        # the interface references first: a raised one can then raise its airframe reference
        tried = {kind: improve(improving, flights=flights, openmp=openmp) for kind, improve in
                 (("interface", improve_interface_references), ("airframe", improve_airframe_references))}
    for kind, items in tried.items():
        for item in items:
            after = "did not converge" if item.after is None else f"{item.after:.1f} J/kg"
            before = f"reference {item.before:.1f} beaten by" if math.isfinite(item.before) else \
                "stored solver failure; best flight:"
            console.print(f"{item.scenario_name} seed {item.seed}: {kind} {before}"
                          f" {item.beaten_by} ({item.flight:.1f}); re-solved from its flight: {after}",
                          highlight=False, markup=False)
        if not items:
            console.print(f"no stored flight beats an {kind} reference", highlight=False)


def _only_scenarios(entries: list, names: str, suite: str) -> list:
    """The ``entries`` (suite, scenario, seeds) whose scenario ``--scenario`` names; an unknown name: :func:`fail`,
    naming the suite's scenarios."""
    wanted = [n.strip() for n in names.split(",") if n.strip()]
    known = list(dict.fromkeys(flight.name for _, flight, _ in entries))
    unknown = [n for n in wanted if n not in known]
    if not wanted or unknown:
        got = ", ".join(repr(n) for n in unknown) if unknown else repr(names)
        fail(f"--scenario must name scenarios of --suite {suite} ({', '.join(known)}), got {got}")
    return [entry for entry in entries if entry[1].name in wanted]


MAX_ATTACK_BUDGET = 10_000_000


def _attack(suite: str, entries, max_seeds: int | None, budget: int, search_seed: int, shipped_file) -> None:
    """``--attack``: :func:`soarbench.optimal.attack.attack_all` against the shipped references of ``entries``'
    scenarios."""
    from soarbench.optimal.attack import attack_all, table_lines
    from soarbench.ranges import check_integer

    try:
        check_integer("--budget", budget, 1)
        check_integer("--search-seed", search_seed, 0)
    except ValueError as error:
        fail(str(error))
    if budget > MAX_ATTACK_BUDGET:  # a day of flights on two cores: a larger number is a typo
        fail(f"--budget must be at most {MAX_ATTACK_BUDGET} flights, got {budget}")
    if shipped_file is None:
        fail("--attack needs shipped references to attack (--shipped builtin or a file), got --shipped none")
    suites = [name.strip() for name in suite.split(",") if name.strip()]  # loadable names or files
    names = sorted({scenario.name for _, scenario, _ in entries})

    def progress(finding) -> None:
        seed = "" if finding.seed is None else f" seed {finding.seed}"
        shipped = "failure" if finding.shipped is None else f"{finding.shipped:.1f}"
        console.print(f"  {finding.scenario_name}{seed} {finding.result.family}: {finding.found:.1f} J/kg against"
                      f" {shipped} ({finding.result.flights} flights, {finding.result.wall_s:.0f} s)",
                      highlight=False, markup=False)

    try:
        outcomes = attack_all(suites, max_seeds or 1, budget, search_seed, shipped=shipped_file,
                              scenario_names=names, progress=progress)
    except ValueError as error:
        fail(str(error).splitlines()[0])
    if not outcomes:
        console.print(f"no shipped interface reference in {suite} to attack", highlight=False)
        return
    for line in table_lines(outcomes):
        console.print(line, highlight=False, markup=False, soft_wrap=True)
    beaten = sorted({(f.scenario_name, f.seed) for f in outcomes if f.beats}, key=str)
    console.print(f"{len(beaten)} of {len({(f.scenario_digest, f.seed) for f in outcomes})} references beaten"
                  f" (budget {budget} flights per family, search seed {search_seed})", highlight=False)
    if beaten:
        console.print("[bold red]REFERENCE BEATEN[/]: a search flew above the shipped reference of "
                      + ", ".join(f"{name}{'' if seed is None else f' seed {seed}'}" for name, seed in beaten)
                      + "; soarbench optimal --improve re-solves from a stored flight", highlight=False)
        raise typer.Exit(code=1)


def parallel_nodes_by_default(jobs: int, executor: str, cores: int | None = None) -> bool:
    """Whether ``soarbench optimal`` evaluates an interface NLP's nodes in parallel when not told: where
    one solve runs at a time on this machine and a core is left for the threads. Measured on 2 cores
    (paper-t2, one start, idle): 82.5 s against 143.6 s serial, the same 141 iterations and energy to the
    bit. Two solves at once (-j 2) already take both cores, and a Ray worker's cores are not known here."""
    if cores is None:
        cores = os.cpu_count() or 1
    return jobs == 1 and executor == "local" and cores > 1


def _verify(entries, names, starts, shipped_file, openmp, search_budget) -> None:
    """``--verify``: a table of fresh solve vs shipped energy per shipped reference; exit 1 on a disagreement."""
    from rich.table import Table

    from soarbench.optimal._compile import PROGRESS_EVERY
    from soarbench.optimal.references import verify_shipped

    if shipped_file is None:
        fail("--verify needs shipped references to compare with (--shipped builtin or a file), got none")
    table = Table("reference", "scenario", "seed", "shipped (J/kg)", "fresh solve (J/kg)", "verdict")

    def show(value: float | None) -> str:
        return "failure" if value is None else f"{value:.3f}"

    def report(v) -> None:
        console.print(f"{v.reference} {v.scenario_name}: {v.verdict}", highlight=False, markup=False)
        table.add_row(v.reference, v.scenario_name, "any" if v.seed is None else str(v.seed), show(v.shipped),
                      show(v.solved), v.verdict)

    done = verify_shipped(entries, names, starts, shipped_file, on_task=report, openmp=openmp, progress=PROGRESS_EVERY,
                          search_budget=search_budget)
    if not done:
        fail("--verify: no shipped reference of these scenarios (nothing to compare); run soarbench optimal")
    console.print(table)
    disagreements = sum(not v.agrees for v in done)
    console.print(f"{len(done) - disagreements} of {len(done)} shipped references agree with a fresh solve",
                  highlight=False)
    if disagreements:
        raise typer.Exit(code=1)

"""``soarbench optimal``: the optimal-control references as a command of the CLI.

Registered through the entry-point group ``soarbench.commands`` (:mod:`soarbench.cli_support`), as a
user's package would register one; CasADi and the references are imported only when the command runs.
"""

from __future__ import annotations

import math

import typer

from soarbench.cli_support import console, fail, load_suites, open_store


def register(app: typer.Typer) -> None:
    """Add ``soarbench optimal`` to the CLI (the ``soarbench.commands`` entry point)."""
    app.command()(optimal)


def optimal(
    suite: str = typer.Option(..., "--suite", help="suite name(s), comma separated, or a suite file path"),
    results: str = typer.Option("results", "--results", help="results store (folder or .sqlite file)"),
    reference: str = typer.Option("all", "--reference",
                                  help="optimal-interface, optimal-airframe, steady-circling (comma separated) or all"),
    jobs: int = typer.Option(1, "-j", "--jobs", help="worker processes"),
    executor: str = typer.Option("local", help="local, ray, or ray://host:port"),
    starts: int = typer.Option(2, "--starts", help="initial guesses per solve (both turn directions from 2)"),
    max_seeds: int = typer.Option(None, "--max-seeds", help="solve only the first N seeds of each scenario"
                                  " (turbulence: one solve per seed)"),
    improve: bool = typer.Option(False, "--improve", help="then re-solve every interface reference a stored"
                                 " controller beats, from its flight"),
) -> None:
    """Compute the optimal-control references of every scenario x seed; cached by scenario and model version."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from optimal.references import REFERENCES, plan, run_references

    if jobs < 1:
        fail(f"--jobs must be >= 1, got {jobs}")
    if starts < 1:
        fail(f"--starts must be >= 1, got {starts}")
    if not (executor in ("local", "ray") or executor.startswith("ray://")):
        fail(f"--executor must be local, ray or ray://host:port, got {executor!r}")
    names = list(REFERENCES) if reference.strip() == "all" else [n.strip() for n in reference.split(",") if n.strip()]
    for name in names:
        if name not in REFERENCES:
            fail(f"--reference must be one of {', '.join(REFERENCES)} or all, got {name!r}")
    suites = load_suites(suite)
    if max_seeds is not None and max_seeds < 1:
        fail(f"--max-seeds must be >= 1, got {max_seeds}")
    entries = [(s.name, scenario, seeds[:max_seeds]) for s in suites for scenario, seeds in s.entries]
    store = open_store(results, create=True)
    total = len(plan(entries, names, starts))
    columns = ("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with store, Progress(*columns, console=console) as progress:
        bar = progress.add_task("references", total=total)
        summary = run_references(entries, store, names, jobs=jobs, executor=executor, starts=starts,
                                 on_task=lambda task: progress.advance(bar))
    console.print(f"{summary.solved} solved ({summary.failures} failure records), {summary.copied} records copied"
                  f" from other suites, {summary.skipped} already stored -> {store.path}", highlight=False)
    if improve:
        from optimal.references import improve_interface_references

        with open_store(results, create=False) as improving:
            tried = improve_interface_references(improving)
        for item in tried:
            after = "did not converge" if item.after is None else f"{item.after:.1f} J/kg"
            before = f"reference {item.before:.1f} beaten by" if math.isfinite(item.before) else \
                "stored solver failure; best flight:"
            console.print(f"{item.scenario_name} seed {item.seed}: {before}"
                          f" {item.beaten_by} ({item.flight:.1f}); re-solved from its flight: {after}",
                          highlight=False, markup=False)
        if not tried:
            console.print("no stored controller beats an interface reference", highlight=False)

"""``soarbench train td3`` and ``soarbench train correction``: the plain functions and their typer commands.

The plain functions (:func:`train_td3_command`, :func:`train_correction_command`) check their
arguments (a bad one raises ``ValueError`` with one line naming the option), run, and return a
plain-text summary. ``progress`` is an optional callable; see :class:`soarbench.baselines.td3.train.ProgressUpdate`
and :func:`soarbench.baselines.td3.optimised.train_correction`. :func:`register` adds the typer commands that
call them to the CLI: it is the ``soarbench.commands`` entry point of ``baselines``
(:mod:`soarbench.cli_support`), so the core CLI imports nothing of ``baselines``. torch and
stable-baselines3 are imported only when a command runs.
"""

from __future__ import annotations

from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import typer

from soarbench.cli_support import command_group, console, training_output
from soarbench.ranges import check_integer


def default_out_dir(kind: str, now: datetime | None = None) -> Path:
    """Where a training run writes without ``--out``: ``./policies/<kind>-<UTC time>`` in the working directory.

    Never the shipped policies inside the package (in site-packages for a wheel install); a folder
    that exists already gets ``-2``, ``-3``, ... so no earlier run is overwritten.
    """
    stamp = (now or datetime.now(UTC)).strftime("%Y%m%d-%H%M%S")
    base = Path.cwd() / "policies" / f"{kind}-{stamp}"
    candidate, number = base, 1
    while candidate.exists():
        number += 1
        candidate = base.with_name(f"{base.name}-{number}")
    return candidate


def _check_fidelity(fidelity: Any) -> str:
    from soarbench.model.plant import check_fidelity  # here: the CLI starts without CasADi

    return str(check_fidelity(fidelity))


def train_td3_command(seeds: int = 5, jobs: int = 1, fidelity: str = "sixdof", max_steps: int = 60_000,
                      out: str | None = None, progress: Callable[[Any], None] | None = None,
                      resume: bool = False) -> str:
    """``soarbench train td3 [--seeds 5] [-j N] [--fidelity] [--max-steps] [--out] [--resume]``.

    Trains seeds 0 .. seeds-1 (:func:`soarbench.baselines.td3.train.train_td3`; with ``resume`` a seed already
    finished in ``out`` with this configuration is kept) and returns the per-seed table and where the
    files went.
    """
    if resume and not out:
        raise ValueError("--resume needs --out: the folder of the run to continue")
    check_integer("--seeds", seeds, 1)
    check_integer("-j/--jobs", jobs, 1)
    check_integer("--max-steps", max_steps, 1)
    fidelity = _check_fidelity(fidelity)
    from soarbench.baselines.td3.train import train_td3  # torch: after the checks, so a bad option fails at once

    out_dir = Path(out) if out else default_out_dir("td3")
    summary = train_td3(seeds=tuple(range(seeds)), fidelity=fidelity, max_steps=max_steps, out_dir=out_dir,
                        jobs=jobs, progress=progress, resume=resume)
    return (f"TD3 ({fidelity}, cap {max_steps} steps, {seeds} seed{'s' if seeds > 1 else ''}, "
            f"{summary.wall_s:.0f} s)\n{summary.table()}\n"
            f"chosen: seed {summary.chosen_seed} -> {summary.chosen_path}\n"
            f"logs: {out_dir}/seed_<s>_episodes.csv, seed_<s>_evals.csv, summary.json")


def train_correction_command(policy: str | None = None, out: str | None = None, fidelity: str = "sixdof",
                             jobs: int = 1, seed: int = 0,
                             progress: Callable[[int, int], None] | None = None) -> str:
    """``soarbench train correction [--policy PATH] [-j N] [--fidelity] [--out] [--seed]``.

    Sweeps k with the frozen actor (default the shipped ``chosen``) and fits the strong and weak
    correction networks (:func:`soarbench.baselines.td3.optimised.train_correction`).
    """
    check_integer("-j/--jobs", jobs, 1)
    check_integer("--seed", seed, 0)
    fidelity = _check_fidelity(fidelity)
    if policy is not None and not Path(policy).with_suffix(".json").is_file():
        raise ValueError(f"--policy {policy!r}: no policy manifest (.json) there")
    from soarbench.baselines.td3.optimised import train_correction  # torch: after the checks, as above

    summary = train_correction(policy=policy, out_dir=Path(out) if out else default_out_dir("correction"),
                               fidelity=fidelity,
                               seed=seed, jobs=jobs, progress=progress)
    return (f"correction module ({fidelity}): {summary.starts} starts, {summary.informative} informative; "
            f"strong {summary.strong_pairs} pairs, weak {summary.weak_pairs} pairs; {summary.wall_s:.0f} s\n"
            f"strong: {summary.strong_path}\nweak: {summary.weak_path}\nsweep: {summary.sweep_csv}")


# ------------------------------------------------------------------ the typer commands


TRAIN_HELP = "Train the learned baselines (TD3 and its correction module)."


def register(app: typer.Typer) -> None:
    """Add ``soarbench train td3`` and ``soarbench train correction`` (the ``soarbench.commands`` entry point)."""
    train_app = command_group(app, "train", TRAIN_HELP)
    train_app.command("td3")(train_td3_cli)
    train_app.command("correction")(train_correction_cli)


def train_td3_cli(
    seeds: int = typer.Option(5, "--seeds", help="agents to train (seeds 0 .. N-1; the paper trains five)"),
    jobs: int = typer.Option(1, "-j", "--jobs", help="seeds trained side by side"),
    fidelity: str = typer.Option("sixdof", help="sixdof (the paper's) or pointmass"),
    max_steps: int = typer.Option(60_000, "--max-steps", help="step cap per seed when the stop rule does not fire"),
    out: str = typer.Option(None, "--out", help="output folder (default: a new ./policies/td3-<UTC time>;"
                            " never the shipped policies)"),
    resume: bool = typer.Option(False, "--resume", help="keep the seeds already finished in --out with this"
                                " configuration; train the rest"),
) -> None:
    """Train TD3 agents by the paper's brief protocol; write each seed's policy, logs and the chosen one."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    columns = ("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
               TimeRemainingColumn(), "{task.fields[note]}")
    with Progress(*columns, console=console) as progress:
        bars: dict[int, int] = {}

        def update(event) -> None:
            if event.seed not in bars:
                bars[event.seed] = progress.add_task(f"seed {event.seed}", total=event.max_steps, note="")
            ma = "-" if event.ma40 is None else f"{event.ma40:.0f}"
            progress.update(bars[event.seed], completed=event.max_steps if event.done else event.steps,
                            note=f"episodes {event.episodes}, MA40 {ma} J/kg")

        text = training_output(out, lambda: train_td3_command(
            seeds=seeds, jobs=jobs, fidelity=fidelity, max_steps=max_steps, out=out, progress=update,
            resume=resume))
    console.print(text, highlight=False, markup=False)


def train_correction_cli(
    policy: str = typer.Option(None, "--policy", help="frozen actor manifest (default: the shipped chosen TD3)"),
    out: str = typer.Option(None, "--out", help="output folder (default: a new ./policies/correction-<UTC time>;"
                            " never the shipped policies)"),
    fidelity: str = typer.Option("sixdof", help="sixdof (the paper's) or pointmass"),
    jobs: int = typer.Option(1, "-j", "--jobs", help="worker processes for the k sweep"),
    seed: int = typer.Option(0, "--seed", help="seed of the networks' initial weights"),
) -> None:
    """Sweep k with the frozen TD3 actor and fit the strong/weak correction networks w -> k."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    columns = ("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
               TimeRemainingColumn())
    with Progress(*columns, console=console) as progress:
        bars: list[int] = []  # the bar appears with the sweep's first start: a bad option shows no bar

        def update(done: int, total: int) -> None:
            if not bars:
                bars.append(progress.add_task("k sweep", total=total))
            progress.update(bars[0], completed=done, total=total)

        text = training_output(out, lambda: train_correction_command(
            policy=policy, out=out, fidelity=fidelity, jobs=jobs, seed=seed, progress=update))
    console.print(text, highlight=False, markup=False)

"""The learning curves: the TD3 seeds' training logs (``seed_<n>_episodes.csv``) read as data, and the
report's section that draws them."""

from __future__ import annotations

import hashlib
import math
import re
from pathlib import Path

import numpy as np

from soarbench.report import figures as fg
from soarbench.report.context import Context
from soarbench.report.document import Bullets, Paragraph, Section, Table, cell
from soarbench.report.formatting import fmt, seed_ranges
from soarbench.report.training import shipped_learning_curves

LEARNING_COLUMNS = ("episode", "last_step", "return_J_per_kg", "counted", "ma40")
_EPISODES_FILE = re.compile(r"seed_(\d+)_episodes\.csv")


def read_learning_curves(folder: Path) -> tuple[list[fg.LearningCurve], list[str], str]:
    """The ``seed_<n>_episodes.csv`` files of ``folder`` (by seed), the problems met, and a digest of the
    files' bytes (the figure's name depends on what was read, not on where it lay)."""
    import csv

    curves, problems = [], []
    digest = hashlib.sha256()
    files = sorted((int(match.group(1)), path) for path in folder.glob("seed_*_episodes.csv")
                   if (match := _EPISODES_FILE.fullmatch(path.name)))
    for seed, path in files:
        data = path.read_bytes()
        digest.update(path.name.encode("utf-8") + b"\x1f" + data)
        rows = list(csv.DictReader(data.decode("utf-8", errors="replace").splitlines()))
        missing = [name for name in LEARNING_COLUMNS if not rows or name not in rows[0]]
        if missing:
            problems.append(f"learning curve {path.name}: no column {', '.join(missing)}" if rows
                            else f"learning curve {path.name}: no episodes")
            continue

        def number(text: str | None) -> float:
            try:
                return float(text) if text not in (None, "") else math.nan
            except ValueError:
                return math.nan

        steps = np.array([number(row["last_step"]) for row in rows])
        returns = np.array([number(row["return_J_per_kg"]) for row in rows])
        average = np.array([number(row["ma40"]) for row in rows])
        if not np.isfinite(steps).any():
            problems.append(f"learning curve {path.name}: no readable step numbers")
            continue
        curves.append(fg.LearningCurve(seed, steps, returns, average))
    return curves, problems, digest.hexdigest()


def learning_section(context: Context, learning_curves: str | Path | bool) -> Section | None:
    if learning_curves is False:
        return None
    if learning_curves is True:
        # the shipped logs are the TD3 actor's training: shown only where the records hold a controller of it
        if not context.trained:
            return None
        folder = shipped_learning_curves()
    else:
        folder = Path(learning_curves)
    if folder is None:
        return None  # the baselines are not installed: nothing shipped to show
    section = Section("learning", "Learning curves: the TD3 training seeds", [
        Paragraph("The training logs of the TD3 seeds (seed_<n>_episodes.csv, written by soarbench train"
                  " td3): every episode's return (J/kg, faint) against the environment steps at its end, and"
                  " the trainer's moving average over the last 40 counted episodes (bold), the quantity of its"
                  " stop rule. A return is the training environment's, not a benchmark score.")])
    curves, problems, digest = read_learning_curves(folder) if folder.is_dir() else ([], [], "")
    context.problems += problems
    if problems:
        section.blocks.append(Bullets(tuple(problems)))
    if not curves:
        section.blocks.append(Paragraph(f"no readable seed_<n>_episodes.csv in the folder {folder.name}.",
                                        lead="Missing:"))
        return section
    rows = []
    for curve in curves:
        finite = curve.moving_average[np.isfinite(curve.moving_average)]
        rows.append((cell(curve.seed, "num"), cell(len(curve.steps), "num"),
                     cell(fmt(float(np.nanmax(curve.steps)), 0), "num"),
                     cell(fmt(float(finite[-1]), 1) if finite.size else "—", "num"),
                     cell(fmt(float(np.max(finite)), 1) if finite.size else "—", "num")))
    section.blocks.append(Table("learning-seeds", ("seed", "episodes", "environment steps",
                                                   "final moving average (J/kg)", "best moving average (J/kg)"),
                                tuple(rows), caption="One row per training seed, from its episodes file."))
    seeds = seed_ranges(curve.seed for curve in curves)
    section.blocks.append(context.figure(
        "learning", ("learning", digest[:16]), "learning curves",
        f"TD3 learning curves, seeds {seeds}: episode return against environment steps; bold, the"
        " 40-episode moving average of the counted episodes.",
        lambda: fg.learning_curve_figure(f"TD3 training, seeds {seeds}", curves)))
    return section

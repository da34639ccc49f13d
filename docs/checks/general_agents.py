"""Agents trained on the randomised distribution against those trained on the paper's one flight, seed by seed.

For each suite of a results store and each pair (``td3-general@N`` against ``td3@N``, ``sac-general@N`` against
``sac@N``), this prints one Markdown row per seed: the mean scored energy gain over the suite's episodes (J/kg), the
IQM of S where the suite's references are stored, the episodes each pair has in common, and "holds for k/5" for
"the general agent gains more". Only episodes both agents flew (same scenario digest, seed, fidelity) are compared,
so a missing row makes a smaller common set, never a pooled one.

Run: ``.venv/bin/python docs/checks/general_agents.py RESULTS`` after ``soarbench run --suite paper,general
--controller td3@all,sac@all,td3-general@all,sac-general@all``.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np
import typer

from soarbench.cli_support import open_store
from soarbench.report import analysis as an
from soarbench.report import stats as st

PAIRS = (("td3-general", "td3"), ("sac-general", "sac"))


def _by_seed(records: list) -> dict[tuple[str, str, int], dict[tuple, tuple[float, float]]]:
    """(suite, agent, training seed) -> {(scenario digest, air seed, fidelity): (scored gain, S)}."""
    scores = an.normalised_scores(records).scores
    found: dict[tuple[str, str, int], dict[tuple, tuple[float, float]]] = defaultdict(dict)
    for index, record in enumerate(records):
        base, at, seed = record.controller.rpartition("@")
        if not at or not seed.isdigit() or not an.is_flown(record):
            continue
        key = (record.scenario_digest, record.seed, record.fidelity)
        found[(record.suite, base, int(seed))][key] = (an.scored_energy_gain(record), scores.get(index, math.nan))
    return found


def comparison_rows(records: list) -> list[str]:
    found = _by_seed(records)
    suites = sorted({suite for suite, _, _ in found})
    lines = ["| suite | general agent | against | seed | episodes | ΔE general | ΔE paper-trained | S general |"
             " S paper-trained |", "|---|---|---|---|---|---|---|---|---|"]
    for suite in suites:
        for general, trained in PAIRS:
            seeds = sorted({s for (su, agent, s) in found if su == suite and agent == general})
            held = 0
            for seed in seeds:
                mine, theirs = found[(suite, general, seed)], found.get((suite, trained, seed), {})
                common = sorted(set(mine) & set(theirs))
                if not common:
                    continue
                gain_g = float(np.mean([mine[k][0] for k in common]))
                gain_t = float(np.mean([theirs[k][0] for k in common]))
                s_g = [mine[k][1] for k in common if math.isfinite(mine[k][1])]
                s_t = [theirs[k][1] for k in common if math.isfinite(theirs[k][1])]
                held += gain_g > gain_t
                shown_g = f"{st.iqm(np.asarray(s_g)):.2f} ({len(s_g)})" if s_g else "—"
                shown_t = f"{st.iqm(np.asarray(s_t)):.2f} ({len(s_t)})" if s_t else "—"
                lines.append(f"| {suite} | {general}@{seed} | {trained}@{seed} | {seed} | {len(common)} |"
                             f" {gain_g:.1f} | {gain_t:.1f} | {shown_g} | {shown_t} |")
            if seeds:
                lines.append(f"| {suite} | {general} | {trained} | all | | gains more for {held}/{len(seeds)} seeds |"
                             " | | |")
    return lines


def main(results: str) -> None:
    with open_store(results, create=False) as store:
        records = store.records()
    print("\n".join(comparison_rows(records)))


if __name__ == "__main__":
    typer.run(main)

"""The paper's findings over the five TD3 training seeds, as the Markdown tables of docs/reproduction.md.

For a results store that holds the paper suites flown by every seed's agents (``td3@all``,
``optimised-td3@all``, ...), this prints (1) every check of Tables 2-6 per seed with "holds for k/5" and the
verdict by :data:`soarbench.report.paper.POPULATION_RULE`, (2) the selected agent's table verdicts, and
(3) each seed's scored energy gain per paper scenario for td3@N and optimised-td3@N.

Run: ``.venv/bin/python docs/checks/population_tables.py RESULTS`` (e.g. after ``soarbench run --suite paper
--controller all,td3@all,td3-symmetry@all,td3-correction@all,optimised-td3@all``).
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import typer

from soarbench.cli_support import open_store
from soarbench.report import analysis as an
from soarbench.report import paper


def population_table(records: list) -> list[str]:
    findings = paper.population_findings(records)
    seeds = paper.population_seeds(records)
    mark = {True: "Y", False: "n", None: "?"}
    lines = [f"| table | where | check | {' | '.join(f's{s}' for s in seeds)} | holds for | verdict |",
             "|" + "---|" * (len(seeds) + 5)]
    for item in findings:
        cells = " | ".join(mark[value] for _, value in item.per_seed)
        lines.append(f"| {item.table[1:]} | {item.where} | {item.check} | {cells} | {item.held}/{len(item.per_seed)}"
                     f" | {item.verdict} |")
    return lines


def selected_table(records: list) -> list[str]:
    lines = ["| table | verdict of the selected agents (td3, optimised-td3) |", "|---|---|"]
    for table in paper.paper_tables(records):
        if table.fidelity == "sixdof":
            lines.append(f"| {table.finding.number} | {table.verdict.text} |")
    return lines


def gains_table(records: list, role: str) -> list[str]:
    seeds = paper.population_seeds(records)
    gains: dict[tuple[str, str], dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    order: list[tuple[str, str]] = []
    for r in records:
        base, at, seed = r.controller.rpartition("@")
        if at and base == role and seed.isdigit() and r.suite.startswith("paper-") and r.fidelity == "sixdof":
            key = (r.suite, r.scenario_name)
            if key not in order:
                order.append(key)
            gains[key][int(seed)].append(an.scored_energy_gain(r))
    lines = [f"| suite | scenario | {' | '.join(f'{role}@{s}' for s in seeds)} |", "|" + "---|" * (len(seeds) + 2)]
    for suite, scenario in sorted(order):
        cells = " | ".join(f"{np.mean(gains[(suite, scenario)][s]):.0f}" if gains[(suite, scenario)][s] else "—"
                           for s in seeds)
        lines.append(f"| {suite} | {scenario} | {cells} |")
    return lines


def main(results: str = typer.Argument(..., help="results store")) -> None:
    with open_store(results, create=False) as store:
        records = store.records(with_trajectories=True)
    print("\n".join(population_table(records)), end="\n\n")
    print("\n".join(selected_table(records)), end="\n\n")
    for role in ("td3", "optimised-td3"):
        print("\n".join(gains_table(records, role)), end="\n\n")


if __name__ == "__main__":
    typer.run(main)

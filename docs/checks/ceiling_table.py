"""The paper suite's ceilings against the controllers, as the Markdown table of docs/reproduction.md.

For a results store that holds the paper suites' references (``soarbench optimal --suite paper --max-seeds 5``)
and their controllers (``soarbench run --suite paper --controller all,td3@all,...``), this prints one row per
scenario and seed that has an interface reference: the interface reference (J/kg) and how it was found (the
global search's flight, IPOPT's KKT point, or the best flight among IPOPT's iterates), the airframe
reference (the 3-DOF point mass, an independent estimate, not a bound), the best non-privileged controller,
the highest S of any stored non-privileged flight (above 1: the reference is beaten), and S of the selected
td3 and optimised-td3, on the same air (digest and seed).

Run: ``.venv/bin/python docs/checks/ceiling_table.py RESULTS``.
"""

from __future__ import annotations

import math

import pandas as pd
import typer

import soarbench
from soarbench.report.ceilings import how_found

INTERFACE, AIRFRAME = "optimal-interface", "optimal-airframe"


def _number(value: float, digits: int = 1) -> str:
    return "—" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def ceiling_rows(frame: pd.DataFrame) -> list[str]:
    sixdof = frame[frame.fidelity == "sixdof"]
    references = sixdof[(sixdof.controller == INTERFACE) & (sixdof.status == "ok")]
    lines = ["| suite | scenario | seed | interface (J/kg) | found as | airframe (J/kg) | best controller (J/kg) |"
             " max S | S td3 | S optimised-td3 |", "|" + "---|" * 10]
    seen = set()
    for row in references.sort_values(["suite", "scenario", "seed"]).itertuples():
        key = (row.scenario_digest, row.seed)
        if key in seen:
            continue  # a scenario stored under several suites (t2-start-sw = t3-x0-m50 = t4-wmax-8): once
        seen.add(key)
        # the same air: the same digest and seed (a reference through turbulence knows its seed's gusts)
        seeded = sixdof[(sixdof.scenario_digest == row.scenario_digest) & (sixdof.seed == row.seed)]
        airframe = seeded[seeded.controller == AIRFRAME].energy_gain_J_per_kg
        rivals = seeded[~seeded.privileged & seeded.status.isin(["ok", "terminated"])]
        best = rivals.loc[rivals.energy_gain_scored_J_per_kg.idxmax()] if len(rivals) else None
        chosen = {name: seeded[seeded.controller == name].S.mean() for name in ("td3", "optimised-td3")}
        lines.append(
            f"| {row.suite} | {row.scenario} | {row.seed} | {row.energy_gain_J_per_kg:.1f} | {how_found(row.message)}"
            f" | {_number(airframe.max() if len(airframe) else math.nan)}"
            f" | {'—' if best is None else f'{best.controller} {best.energy_gain_scored_J_per_kg:.1f}'}"
            f" | {_number(rivals.S.max() if len(rivals) else math.nan, 2)}"
            f" | {_number(chosen['td3'], 2)} | {_number(chosen['optimised-td3'], 2)} |")
    return lines


def main(results: str = typer.Argument(..., help="results store (folder or .sqlite file)")) -> None:
    print("\n".join(ceiling_rows(soarbench.load_results(results))))


if __name__ == "__main__":
    typer.run(main)

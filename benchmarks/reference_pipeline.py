"""How long a user's own interface reference takes, and what each way of solving it finds: ratios in one run.

One deterministic 100 s scenario (a bell thermal abeam of the start, a flight no shipped reference
covers) is solved three ways in this one process, after its NLP is built (the build is timed apart):

* ``multi-start``: IPOPT from 2 simple flights, no global search (``--starts 2 --search-budget 0``);
* ``search+polish``: the global search, then IPOPT from its best flight alone (``--starts 0``);
* ``search+multi-start``: both (``soarbench optimal``'s default, what the shipped references use).

Each row gives wall and CPU seconds, the energy gain (J/kg) and the ratios to the multi-start of the same
run. ``--turbulent`` adds paper-t6 seed 0 (Dryden, moderate) solved by search+polish only: tens of minutes.
Writes ``benchmarks/results/reference_pipeline.json`` with the machine's description (``_machine.Recording``)::

    .venv/bin/python benchmarks/reference_pipeline.py [--turbulent]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from soarbench.atmosphere import Air, BellThermal
from soarbench.optimal.references import SEARCH_BUDGET, solve_interface
from soarbench.scenarios import Scenario, StartState
from soarbench.suites import load_suite

sys.path.insert(0, str(Path(__file__).parent))
from _machine import Recording  # noqa: E402  (benchmarks/ is not a package)

USER_SCENARIO = Scenario("user-bell-abeam", air=Air((BellThermal(w_max=3.0, radius=60.0, x=80.0, y=120.0),)),
                         start=StartState(x=0.0, y=0.0, h=120.0), horizon=100.0)
WAYS = {"multi-start": (2, 0), "search+polish": (0, SEARCH_BUDGET), "search+multi-start": (2, SEARCH_BUDGET)}


def timed(flight: Scenario, starts: int, budget: int) -> dict:
    wall, cpu = time.perf_counter(), time.process_time()
    result, _ = solve_interface(flight, starts, search_budget=budget)
    return {"starts": starts, "search_budget": budget, "status": result.status,
            "energy_gain_J_per_kg": result.energy_gain_J_per_kg, "wall_s": time.perf_counter() - wall,
            "cpu_s": time.process_time() - cpu, "ipopt_status": result.ipopt_status,
            "starts_solved": [[s.label, s.guess_energy_gain, s.energy_gain, s.iterations] for s in result.starts],
            "notes": list(result.notes)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--turbulent", action="store_true", help="also paper-t6 seed 0 by search+polish")
    args = parser.parse_args()
    with Recording("reference_pipeline") as recording:
        wall = time.perf_counter()
        solve_interface(USER_SCENARIO, 1, search_budget=0)  # builds (or loads) the 100-node NLP
        recording.figures["nlp_build_or_load_and_one_start_s"] = time.perf_counter() - wall
        recording.figures["scenario"] = USER_SCENARIO.to_dict()
        rows = {name: timed(USER_SCENARIO, starts, budget) for name, (starts, budget) in WAYS.items()}
        base = rows["multi-start"]
        for row in rows.values():
            row["wall_ratio_to_multi_start"] = row["wall_s"] / base["wall_s"]
            row["energy_minus_multi_start_J_per_kg"] = (row["energy_gain_J_per_kg"] or 0.0) - (
                base["energy_gain_J_per_kg"] or 0.0)
        if args.turbulent:
            t6 = load_suite("paper-t6").entries[0].scenario.with_seed(0)
            rows["turbulent search+polish"] = timed(t6, 0, SEARCH_BUDGET)
        recording.figures["ways"] = rows
        recording.notes.append("the three ways run one after another in this process, after the NLP is built; the"
                               " ratios are to the multi-start of the same run")
    recording.save()
    for name, row in rows.items():
        print(f"{name:24s} {row['energy_gain_J_per_kg'] or float('nan'):9.1f} J/kg  {row['wall_s']:7.0f} s wall"
              f"  {row['cpu_s']:7.0f} s CPU  x{row.get('wall_ratio_to_multi_start', float('nan')):.2f}")


if __name__ == "__main__":
    main()

"""Energy gains of the TD3 controllers on the paper's round-thermal scenarios (used for docs/reproduction.md).

Scenarios (round thermal R = 50 m at the origin, h0 = 100 m, V0 = 8 m/s, heading +x; Tables 2-4 and
Fig. 11 of Aerospace 10(10):895):

* ``train``: the training flight, start (-50, -50) m, w_max = 8 m/s;
* ``t2``: starts (+-50, +-50) m (Table 2);
* ``t3``: starts (x0, -50) m, x0 in -40 -50 -70 -90 -100 (Table 3), -500 and -780 (Fig. 11);
* ``t4``: start (-50, -50) m, w_max in 2 3 4 6 8 m/s (Table 4 sweeps 2 ... 8).

Every flight goes through :func:`soarbench.harness.runner.run_episode` (seed 0; the air is still, so
the seed changes nothing). Run: ``python -m baselines.td3.evaluate [--fidelity sixdof]``.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

from soarbench.atmosphere import Air, BellThermal
from soarbench.controllers import make_controller
from soarbench.harness.runner import EpisodeTask, run_episode
from soarbench.scenarios import Scenario, StartState

CONTROLLERS = ("td3", "optimised-td3", "td3-symmetry", "td3-correction", "wings-level")
T3_X0 = (-40.0, -50.0, -70.0, -90.0, -100.0, -500.0, -780.0)
T4_WMAX = (2.0, 3.0, 4.0, 6.0, 8.0)


def round_thermal(name: str, x: float, y: float, w_max: float = 8.0) -> Scenario:
    """The paper's round thermal (R = 50 m [I]) with a start at (x, y) m."""
    return Scenario(name=name, air=Air((BellThermal(w_max=w_max, radius=50.0),)), start=StartState(x=x, y=y))


def paper_scenarios() -> list[tuple[str, Scenario]]:
    """(table label, scenario) for every flight in the module docstring."""
    flights = [("train", round_thermal("train", -50.0, -50.0))]
    for x, y in ((-50.0, -50.0), (-50.0, 50.0), (50.0, -50.0), (50.0, 50.0)):
        flights.append(("t2", round_thermal(f"t2({x:+.0f},{y:+.0f})", x, y)))
    for x0 in T3_X0:
        flights.append(("t3", round_thermal(f"t3({x0:.0f},-50)", x0, -50.0)))
    for w in T4_WMAX:
        flights.append(("t4", round_thermal(f"t4(wmax={w:g})", -50.0, -50.0, w)))
    return flights


def turn_direction(trajectory: dict[str, list[float]], window_s: float = 30.0) -> str:
    """'cw' (right turns, seen from above: roll > 0) or 'ccw' from the mean roll over the last window."""
    roll = np.asarray(trajectory["roll"], dtype=float)
    t = np.asarray(trajectory["t"], dtype=float)
    mean = float(np.mean(roll[t >= t[-1] - window_s]))
    return "cw" if mean > 0.05 else ("ccw" if mean < -0.05 else "straight")


def evaluate(controllers: tuple[str, ...] = CONTROLLERS, fidelity: str = "sixdof",
             flights: list[tuple[str, Scenario]] | None = None,
             instances: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """One row per (flight, controller): energy gain (J/kg), end, capture, turn direction.

    ``instances`` (label -> controller object) flies given objects instead of registered names,
    e.g. ``{"td3-seed0": TD3Controller("baselines/policies/td3/seed_0.json")}``.
    """
    rows = []
    built = instances if instances is not None else {name: make_controller(name) for name in controllers}
    for label, scenario in flights or paper_scenarios():
        for name, controller in built.items():
            record = run_episode(EpisodeTask("td3-doc", scenario, name, 0, fidelity), controller=controller)
            m = record.metrics
            rows.append({
                "table": label, "scenario": scenario.name, "controller": name,
                "version": record.controller_version, "status": record.status, "end": record.end_reason,
                "energy_gain": m["energy_gain_J_per_kg"], "altitude_gain": m["altitude_gain_m"],
                "captured": m["captured"], "time_to_centre": m["time_to_centre_s"],
                "turn": turn_direction(record.trajectory),
                "final_distance": float(math.hypot(record.trajectory["x"][-1], record.trajectory["y"][-1])),
            })
    return rows


def markdown(rows: list[dict[str, Any]], controllers: tuple[str, ...] = CONTROLLERS) -> str:
    """Energy gain table (J/kg; 'c' = captured, cw/ccw turn direction; 'x' = episode terminated early)."""
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    lines = ["| scenario | " + " | ".join(controllers) + " |", "|---|" + "---|" * len(controllers)]
    for s in scenarios:
        cells = []
        for c in controllers:
            r = next(r for r in rows if r["scenario"] == s and r["controller"] == c)
            flags = []
            if r["captured"] == 1.0:
                flags.append("c")
            if r["turn"] != "straight":
                flags.append(r["turn"])
            if r["status"] != "ok":
                flags.append(f"x:{r['end']}")
            gain = f"{r['energy_gain']:.0f}"
            cells.append(f"{gain} ({', '.join(flags)})" if flags else gain)
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fidelity", default="sixdof", choices=("sixdof", "pointmass"))
    args = parser.parse_args()
    rows = evaluate(fidelity=args.fidelity)
    print(markdown(rows))
    versions = {r["controller"]: r["version"] for r in rows}
    print("\nversions: " + ", ".join(f"{k} {v}" for k, v in versions.items()))


if __name__ == "__main__":
    _main()

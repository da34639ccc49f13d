"""How often the interface-optimal references ride the command box (model v2, issue 14).

Model v1's pitch box [-10, 0] deg stopped at the wings-level minimum-sink pitch, and its stored
interface references held the pitch command at the top, 0 deg, in 96-97 of 100 steps: the ceiling
measured the box. Model v2's box is [-10, +10] deg, its top a recoverable stall. For every stored
``optimal-interface`` record of a results store this prints the fraction of the 100 commands at a
bound (within 1e-4 rad): pitch at the top, pitch at the bottom, bank at +-45 deg, and any of them.

Run: ``.venv/bin/python docs/checks/box_bounds.py RESULTS`` (a store with references, e.g. after
``soarbench optimal --suite paper-t2``). The figures in docs/reproduction.md come from it.
"""

from __future__ import annotations

import sys

import numpy as np
import typer

from soarbench.cli_support import open_store
from soarbench.model.plant import PITCH_MAX, PITCH_MIN, ROLL_LIMIT

AT_BOUND = 1e-4  # rad


def bound_fractions(pitch: np.ndarray, roll: np.ndarray) -> dict[str, float]:
    """Fractions of the commands at each bound of the box (arrays in rad, one per step)."""
    top = np.abs(pitch - PITCH_MAX) < AT_BOUND
    bottom = np.abs(pitch - PITCH_MIN) < AT_BOUND
    bank = np.abs(np.abs(roll) - ROLL_LIMIT) < AT_BOUND
    return {"pitch top": float(top.mean()), "pitch bottom": float(bottom.mean()),
            "bank limit": float(bank.mean()), "any bound": float((top | bottom | bank).mean())}


def main(path: str) -> None:
    try:  # an existing store only: a mistyped path (or --help) is one error line, exit 2, not a new empty store
        store = open_store(path, create=False)
    except typer.Exit as refused:
        sys.exit(refused.exit_code)
    print("| suite | scenario | seed | ΔE (J/kg) | pitch at top | pitch at bottom | bank at ±45° | any bound |")
    print("|---|---|---|---|---|---|---|---|")
    for record in store.records(controller="optimal-interface", with_trajectories=True):
        if not record.trajectory:
            continue
        pitch = np.asarray(record.trajectory["pitch_cmd"][1:], dtype=float)
        roll = np.asarray(record.trajectory["roll_cmd"][1:], dtype=float)
        f = bound_fractions(pitch, roll)
        print(f"| {record.suite} | {record.scenario_name} | {record.seed} |"
              f" {record.metrics['energy_gain_J_per_kg']:.0f} | {f['pitch top']:.0%} | {f['pitch bottom']:.0%} |"
              f" {f['bank limit']:.0%} | {f['any bound']:.0%} |")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "results")

"""Where the energy goes in Table 6's turbulence: a check of the wings-level glide, by both plants.

In paper-t6 (Dryden moderate, sigma_w = 1.5 m/s, no thermal) wings level loses ~785 J/kg and never
reaches the horizon, and its airspeed climbs from 8 to ~14 m/s at theta_cmd = 0. This script asks
whether that is the 6-DOF plant's PID autopilot or the air itself:

* the same commands (theta = phi = 0) flown by the 6-DOF plant and by the 3-DOF point mass (no
  autopilot, no rotational dynamics: first-order attitude lags), in the same seeded gusts;
* the energy budget of each hold split by ``Plant.budget_step`` into aerodynamic work (drag), updraft
  work (g w) and gust work (-V_air . dW/dt) — exact terms of d(gh + V^2/2)/dt;
* the angle of attack and pitch at every RK4 sub-step: how much of the flight is past the stall
  angle, when the first stall comes and where the nose goes after it.

Run: ``.venv/bin/python docs/checks/dryden_energy.py [--seeds N]`` (20 seeds: ~25 s). Prints one
table; the figures in docs/reproduction.md come from it.
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

from soarbench.atmosphere import Air
from soarbench.env import ThermalSoaringEnv, end_reasons
from soarbench.model.plant import READING_NAMES
from soarbench.suites import load_suite

ALPHA = READING_NAMES.index("alpha")
PITCH = READING_NAMES.index("pitch")
AIRSPEED = READING_NAMES.index("airspeed")
WINGS_LEVEL = np.array([0.0, 0.0])  # (theta_cmd, phi_cmd) rad


@dataclasses.dataclass
class Flight:
    """One glide to the horizon or the episode's end: energy terms in J/kg, speeds in m/s."""

    seconds: int
    energy_change: float
    aero_work: float
    updraft_work: float
    gust_work: float
    mean_airspeed: float
    final_airspeed: float
    alpha: np.ndarray  # rad, at every RK4 sub-step
    pitch: np.ndarray  # rad, at every RK4 sub-step
    dt: float  # s, the sub-step


def fly(scenario, fidelity: str, seed: int) -> Flight:
    """Wings level from the scenario's start, ending where the environment would (env.end_reasons)."""
    env = ThermalSoaringEnv(scenario, fidelity=fidelity)
    _, info = env.reset(seed=seed)
    plant, air = env.plant, env.flight_scenario.air.parameter_vector()
    state = np.array(list(info["state"].values()))
    energy0 = plant.read(state, air)["energy"]
    budget = np.zeros(3)
    alphas, pitches, speeds = [], [], []
    seconds = 0
    while seconds < scenario.steps:
        seconds += 1
        next_state, work = (np.asarray(v, dtype=float).ravel() for v in plant.budget_step(state, WINGS_LEVEL, air))
        sub = state
        for _ in range(plant.substeps):  # the same RK4 sub-steps, read one by one
            sub = np.asarray(plant.substep(sub, WINGS_LEVEL, air), dtype=float).ravel()
            readings = np.asarray(plant.readings(sub, air), dtype=float).ravel()
            alphas.append(readings[ALPHA])
            pitches.append(readings[PITCH])
            speeds.append(readings[AIRSPEED])
        budget += work
        state = next_state
        readings = np.asarray(plant.readings(state, air), dtype=float).reshape(-1, 1)
        if end_reasons(scenario, plant, state[:, None], readings)[0] is not None:
            break
    energy = plant.read(state, air)["energy"]
    return Flight(seconds, energy - energy0, *budget, float(np.mean(speeds)), speeds[-1], np.array(alphas),
                  np.array(pitches), plant.dt)


def after_first_stall(flight: Flight, alpha_stall: float) -> tuple[float, float]:
    """(time of the first sub-step past the stall angle (s), mean pitch from then on (rad)); NaN if none."""
    past = np.flatnonzero(flight.alpha > alpha_stall)
    if past.size == 0:
        return math.nan, math.nan
    return (past[0] + 1) * flight.dt, float(np.mean(flight.pitch[past[0]:]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    args = parser.parse_args()
    gusty = load_suite("paper-t6").scenarios[0]
    calm = dataclasses.replace(gusty, name="calm", air=Air())
    print("| plant | air | s flown | ΔE/m | aero work | updraft work | gust work | mean / final V (m/s) |"
          " α mean ± std (deg) | time past α_stall | first stall (s) | pitch after it (deg) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for fidelity in ("sixdof", "pointmass"):
        for label, scenario, seeds in (("calm", calm, [0]), ("Dryden moderate", gusty, range(args.seeds))):
            flights = [fly(scenario, fidelity, seed) for seed in seeds]
            alpha = np.concatenate([f.alpha for f in flights])
            mean = {f.name: np.mean([getattr(flight, f.name) for flight in flights])
                    for f in dataclasses.fields(Flight) if f.name not in ("alpha", "pitch")}
            stall = scenario.airframe.alpha_cl_max - scenario.airframe.wing_incidence  # body alpha of CL_max
            first, pitch = np.array([after_first_stall(flight, stall) for flight in flights]).T
            stalled = ~np.isnan(first)
            print(f"| {fidelity} | {label} | {mean['seconds']:.0f} | {mean['energy_change']:.0f} |"
                  f" {mean['aero_work']:.0f} | {mean['updraft_work']:.0f} | {mean['gust_work']:.0f} |"
                  f" {mean['mean_airspeed']:.1f} / {mean['final_airspeed']:.1f} |"
                  f" {np.degrees(alpha.mean()):.1f} ± {np.degrees(alpha.std()):.1f} |"
                  f" {np.mean(alpha > stall):.0%} |"
                  + (f" {np.mean(first[stalled]):.1f} ({stalled.sum()} of {len(flights)}) |"
                     f" {np.degrees(np.mean(pitch[stalled])):.0f} |" if stalled.any() else " none | - |"))


if __name__ == "__main__":
    main()

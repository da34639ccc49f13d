"""The glide polar of a plant, from its own equations: steady wings-level glides in still air.

For each commanded pitch theta the plant's ``derivative`` Function is solved for a steady state
(6-DOF: body velocities and the elevator integrator with q = 0; 3-DOF: airspeed and flight-path
angle). The sweep gives sink rate against airspeed; from it the stall speed (the slowest steady
glide), the minimum sink and the best glide ratio. Both plants go through the same code, so
``soarbench airframe`` and the tests compare exactly what the simulator flies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from soarbench.atmosphere.base import Air
from soarbench.model.airframe import AIR_DENSITY, DEFAULT_AIRFRAME, LADAC_WING_POINTS, Airframe
from soarbench.model.plant import Fidelity, Plant, initial_state, make_plant


@dataclass(frozen=True)
class Polar:
    """A swept polar and its summary numbers (SI units)."""

    fidelity: Fidelity
    pitch: np.ndarray  # rad, commanded and held
    airspeed: np.ndarray  # m/s
    sink_rate: np.ndarray  # m/s, positive down
    stall_speed: float  # m/s, slowest steady glide
    min_sink_rate: float  # m/s
    min_sink_speed: float  # m/s
    min_sink_pitch: float  # rad
    best_glide_ratio: float  # horizontal distance per height lost
    best_glide_speed: float  # m/s


def _steady_6dof(plant: Plant, pitch: float, guess: np.ndarray) -> tuple[np.ndarray, bool]:
    air = np.zeros(0)
    iu, iw, ii = plant.index("u_body"), plant.index("w_body"), plant.index("pitch_integral")

    def full(z: np.ndarray) -> np.ndarray:
        state = np.zeros(plant.n_state)
        state[plant.index("h")] = 100.0
        state[plant.index("pitch")] = pitch
        state[[iu, iw, ii]] = z
        return state

    def residual(z: np.ndarray) -> np.ndarray:
        dot = np.asarray(plant.derivative(full(z), [pitch, 0.0], air)).ravel()
        return dot[[iu, iw, plant.index("q")]]

    from scipy.optimize import root  # here: importing scipy costs every controller host 0.35 s at start

    sol = root(residual, guess, method="hybr", options={"xtol": 1e-12})
    return full(sol.x), bool(sol.success) and np.max(np.abs(sol.fun)) < 1e-8


def _steady_3dof(plant: Plant, pitch: float, guess: np.ndarray) -> tuple[np.ndarray, bool]:
    air = np.zeros(0)

    def full(z: np.ndarray) -> np.ndarray:
        return np.array([0.0, 0.0, 100.0, z[0], z[1], 0.0, 0.0, pitch, 0.0])

    def residual(z: np.ndarray) -> np.ndarray:
        dot = np.asarray(plant.derivative(full(z), [pitch, 0.0], air)).ravel()
        return dot[[3, 4]]

    from scipy.optimize import root  # here: importing scipy costs every controller host 0.35 s at start

    sol = root(residual, guess, method="hybr", options={"xtol": 1e-12})
    return full(sol.x), bool(sol.success) and np.max(np.abs(sol.fun)) < 1e-8


def glide_polar(fidelity: Fidelity | str, plant: Plant | None = None,
                pitch_deg: np.ndarray | None = None) -> Polar:
    """Sweep steady glides from a steep dive up to the stall (module docstring)."""
    fidelity = Fidelity(fidelity)
    plant = plant or make_plant(fidelity, Air())
    pitches = np.radians(pitch_deg if pitch_deg is not None else np.arange(-12.0, 12.0, 0.05))
    start = initial_state(plant, Air(), 0.0, 0.0, 100.0, 12.0)
    if fidelity is Fidelity.SIXDOF:
        guess = start[[plant.index("u_body"), plant.index("w_body"), plant.index("pitch_integral")]]
    else:
        guess = np.array([12.0, -0.1])
    speeds, sinks, kept = [], [], []
    for pitch in pitches:
        solve = _steady_6dof if fidelity is Fidelity.SIXDOF else _steady_3dof
        state, ok = solve(plant, float(pitch), guess)
        if not ok:
            if speeds:  # past the stall the steady branch ends
                break
            continue
        reading = plant.read(state, np.zeros(0))
        dot = np.asarray(plant.derivative(state, [pitch, 0.0], np.zeros(0))).ravel()
        if speeds and reading["airspeed"] > speeds[-1] + 1e-9:
            break  # the branch turned back: past the stall (back side of the lift curve)
        speeds.append(reading["airspeed"])
        sinks.append(-dot[plant.index("h")])
        kept.append(pitch)
        if fidelity is Fidelity.SIXDOF:
            guess = state[[plant.index("u_body"), plant.index("w_body"), plant.index("pitch_integral")]]
        else:
            guess = state[[3, 4]]
    airspeed, sink, pitch_kept = np.array(speeds), np.array(sinks), np.array(kept)
    horizontal = np.sqrt(np.maximum(airspeed**2 - sink**2, 0.0))
    glide_ratio = horizontal / sink
    i_sink, i_glide = int(np.argmin(sink)), int(np.argmax(glide_ratio))
    return Polar(
        fidelity=fidelity, pitch=pitch_kept, airspeed=airspeed, sink_rate=sink,
        stall_speed=float(airspeed.min()),
        min_sink_rate=float(sink[i_sink]), min_sink_speed=float(airspeed[i_sink]),
        min_sink_pitch=float(pitch_kept[i_sink]),
        best_glide_ratio=float(glide_ratio[i_glide]), best_glide_speed=float(airspeed[i_glide]),
    )


@dataclass(frozen=True)
class SourcePolar:
    """The cited source's own glide figures (SI units): its wing points plus the parasite drag."""

    min_sink_rate: float  # m/s
    min_sink_speed: float  # m/s
    best_glide_ratio: float
    best_glide_speed: float  # m/s
    stall_speed: float  # m/s, at the source's CL_max


def source_polar(airframe: Airframe = DEFAULT_AIRFRAME) -> SourcePolar:
    """Glide figures of LADAC's wing points (``LADAC_WING_POINTS``) with ``airframe``'s parasite drag.

    Level-flight lift equals weight (cos gamma ~ 1, small angles): V = sqrt(2 W / (rho S CL)),
    sink = V CD / CL. Only the attached points up to CL_max count (past it the glide is not steady).
    """
    points = [(cl, cd + airframe.CD_parasite) for alpha, cl, cd in LADAC_WING_POINTS
              if 0 < alpha <= math.degrees(airframe.alpha_cl_max) and cl > 0]
    cl = np.array([p[0] for p in points])
    cd = np.array([p[1] for p in points])
    speed = np.sqrt(2 * airframe.wing_loading / (AIR_DENSITY * cl))
    sink = speed * cd / cl
    i_sink, i_glide = int(np.argmin(sink)), int(np.argmax(cl / cd))
    return SourcePolar(float(sink[i_sink]), float(speed[i_sink]), float(cl[i_glide] / cd[i_glide]),
                       float(speed[i_glide]), float(np.sqrt(2 * airframe.wing_loading / (AIR_DENSITY * cl.max()))))

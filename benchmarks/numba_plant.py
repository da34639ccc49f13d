"""A numba reference of the point-mass plant in the bell thermal, for ``benchmarks/sim_speed.py``.

The same equations as ``soarbench.model.pointmass.dynamics`` with one :class:`BellThermal` (the plant's
``step``: ``SUBSTEPS`` classic RK4 sub-steps of a 1 s hold, command and air held), written again by
hand as plain loops that numba compiles (``njit``, no fastmath: IEEE arithmetic, libm's functions),
one glider after another. Only the airframe's numbers (polar knots, coefficients, the elevator's alpha
range) come from soarbench; every equation is typed here. Its purpose is a rate to compare with:
:func:`check` first flies it against ``Plant.native_step`` (to ~1e-12; the order of a few operations
differs, e.g. the bell's gradient, which the plant takes by automatic differentiation).

numba is no dependency of soarbench: :func:`available` is False where it cannot be imported, and
``sim_speed.py`` then says so. ``sim_speed.py --numba-site DIR`` appends a throwaway environment's
site-packages (one with numba for this Python) to ``sys.path``.
"""

from __future__ import annotations

import importlib.util
import math
from typing import Any

import numpy as np

N_STATE = 9  # x, y, h, airspeed, flight_path, heading, roll, pitch, t
N_AIR = 6  # bell thermal: w_max, radius, x0, y0, drift_north, drift_east

# indices of the scalar constants in the array ``constants`` returns
(C_RHO, C_AREA, C_MASS, C_G, C_INCIDENCE, C_CL0, C_CLALPHA, C_CM0, C_CMALPHA, C_PITCH_BREAK, C_CMDE, C_CLDE,
 C_CDPARASITE, C_K, C_LOW, C_HIGH, C_SHARPNESS, C_TAU_ROLL, C_TAU_PITCH, C_COUNT) = range(20)


def available() -> bool:
    return importlib.util.find_spec("numba") is not None


def constants(plant: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(scalars, lift knots, drag knots) of the point-mass ``plant``'s airframe and response, as arrays."""
    from soarbench.model import airframe as af
    from soarbench.model.pointmass import ALPHA_CLAMP_SHARPNESS

    a, response = plant.airframe, plant.settings
    low, high = af.elevator_alpha_range(a)
    scalars = np.zeros(C_COUNT)
    scalars[[C_RHO, C_AREA, C_MASS, C_G, C_INCIDENCE, C_CL0, C_CLALPHA, C_CM0, C_CMALPHA, C_PITCH_BREAK,
             C_CMDE, C_CLDE, C_CDPARASITE, C_K, C_LOW, C_HIGH, C_SHARPNESS, C_TAU_ROLL, C_TAU_PITCH]] = [
        af.AIR_DENSITY, a.wing_area, a.mass, af.GRAVITY, a.wing_incidence, a.CL0, a.CL_alpha, a.Cm0, a.Cm_alpha,
        a.pitch_break, a.Cm_de, a.CL_de, a.CD_parasite, a.induced_drag_factor, low, high, ALPHA_CLAMP_SHARPNESS,
        response.roll_time_constant, response.pitch_time_constant]
    return scalars, np.array(af._lift_knots(a)), np.array(af._drag_knots(a))


# ---- the equations, as numba-compilable Python ------------------------------------------------------

def hermite(x, knots):
    """The C1 piecewise cubic through knots (x_i, value_i, slope_i): the last piece whose x_i <= x (the
    first below them all)."""
    i = 0
    for j in range(1, knots.shape[0] - 1):
        if x >= knots[j, 0]:
            i = j
    x0, y0, m0 = knots[i, 0], knots[i, 1], knots[i, 2]
    x1, y1, m1 = knots[i + 1, 0], knots[i + 1, 1], knots[i + 1, 2]
    h = x1 - x0
    t = (x - x0) / h
    t2 = t * t
    t3 = t * t2
    return ((2.0 * t3 - 3.0 * t2 + 1.0) * y0 + (t3 - 2.0 * t2 + t) * h * m0
            + (-2.0 * t3 + 3.0 * t2) * y1 + (t3 - t2) * h * m1)


def softplus(z, sharpness):
    return max(z, 0.0) + math.log1p(math.exp(-sharpness * abs(z))) / sharpness


def _make_derivative(hermite, softplus):
    """The derivative below, calling these ``hermite`` and ``softplus`` (numba's compiled ones, or Python's)."""

    def derivative(s, u, p, c, lift_knots, drag_knots, out):
        """d(state)/dt of the point mass in the bell thermal (soarbench.model.pointmass.dynamics)."""
        x, y, _h, speed, gamma, chi, phi, theta, t = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8]
        # angle of attack from pitch, flight path and bank, clamped smoothly to the elevator's range
        a = math.sin(gamma)
        b = math.cos(gamma) * math.cos(phi)
        amplitude = math.sqrt(a * a + b * b)
        ratio = min(max(math.sin(theta) / amplitude, -0.999), 0.999)
        alpha = math.asin(ratio) - math.atan2(a, b)
        k = c[C_SHARPNESS]
        upper = c[C_HIGH] - softplus(c[C_HIGH] - alpha, k)
        alpha = c[C_LOW] + softplus(upper - c[C_LOW], k)
        # the trimmed airframe's lift and drag
        wing_alpha = alpha + c[C_INCIDENCE]
        half = math.pi / 2
        folded = math.pi - wing_alpha if wing_alpha > half else (-math.pi - wing_alpha if wing_alpha < -half
                                                                 else wing_alpha)
        sign = -1.0 if abs(wing_alpha) > half else 1.0
        wing_lift = sign * hermite(folded, lift_knots)
        linear_lift = c[C_CL0] + c[C_CLALPHA] * (alpha + c[C_INCIDENCE])
        moment = c[C_CM0] + c[C_CMALPHA] * alpha + c[C_PITCH_BREAK] * (wing_lift - linear_lift)
        elevator = -moment / c[C_CMDE]
        lift_coefficient = wing_lift + c[C_CLDE] * elevator
        drag_coefficient = (hermite(folded, drag_knots) + c[C_CDPARASITE]
                            + c[C_K] * (lift_coefficient * lift_coefficient - wing_lift * wing_lift))
        # the bell thermal's updraft and its gradient
        w_max, radius, x0, y0, drift_n, drift_e = p[0], p[1], p[2], p[3], p[4], p[5]
        north = x - (x0 + drift_n * t)
        east = y - (y0 + drift_e * t)
        radius2 = radius * radius
        bell = math.exp(-((north * north + east * east) / radius2))
        updraft = w_max * bell
        slope = -w_max * bell / radius2  # d updraft / d (north^2 + east^2)
        dw_dx = slope * (2.0 * north)
        dw_dy = slope * (2.0 * east)
        dw_dt = slope * (2.0 * north * -drift_n + 2.0 * east * -drift_e)
        # air-relative translational dynamics
        cg, sg, cx, sx = math.cos(gamma), math.sin(gamma), math.cos(chi), math.sin(chi)
        e_speed0, e_speed1, e_speed2 = cg * cx, cg * sx, sg
        e_climb0, e_climb1, e_climb2 = -sg * cx, -sg * sx, cg
        e_right0, e_right1 = -sx, cx
        v0, v1, v2 = speed * e_speed0, speed * e_speed1, speed * e_speed2
        pressure_area = 0.5 * c[C_RHO] * speed * speed * c[C_AREA]
        lift = pressure_area * lift_coefficient
        drag = pressure_area * drag_coefficient
        cb, sb = math.cos(phi), math.sin(phi)
        f0 = lift * (cb * e_climb0 + sb * e_right0) - drag * e_speed0
        f1 = lift * (cb * e_climb1 + sb * e_right1) - drag * e_speed1
        f2 = lift * (cb * e_climb2) - drag * e_speed2
        i0, i1, i2 = v0, v1, v2 + updraft
        wind_rate = dw_dt + (dw_dx * i0 + dw_dy * i1)
        a0 = f0 / c[C_MASS]
        a1 = f1 / c[C_MASS]
        a2 = f2 / c[C_MASS] - c[C_G] - wind_rate
        out[0], out[1], out[2] = i0, i1, i2
        out[3] = a0 * e_speed0 + a1 * e_speed1 + a2 * e_speed2
        out[4] = (a0 * e_climb0 + a1 * e_climb1 + a2 * e_climb2) / speed
        out[5] = (a0 * e_right0 + a1 * e_right1) / (speed * cg)
        out[6] = (u[1] - phi) / c[C_TAU_ROLL]
        out[7] = (u[0] - theta) / c[C_TAU_PITCH]
        out[8] = 1.0

    return derivative


def _make_step(derivative_fn):
    def step(states, commands, params, c, lift_knots, drag_knots, substeps, out):
        """``substeps`` RK4 sub-steps of 1/substeps s for every glider (columns), command and air held."""
        dt = 1.0 / substeps
        n = states.shape[1]
        s = np.empty(N_STATE)
        stage = np.empty(N_STATE)
        k1, k2, k3, k4 = np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE)
        u = np.empty(2)
        p = np.empty(N_AIR)
        for j in range(n):
            for i in range(N_STATE):
                s[i] = states[i, j]
            u[0], u[1] = commands[0, j], commands[1, j]
            for i in range(N_AIR):
                p[i] = params[i, j]
            for _ in range(substeps):
                derivative_fn(s, u, p, c, lift_knots, drag_knots, k1)
                for i in range(N_STATE):
                    stage[i] = s[i] + dt / 2 * k1[i]
                derivative_fn(stage, u, p, c, lift_knots, drag_knots, k2)
                for i in range(N_STATE):
                    stage[i] = s[i] + dt / 2 * k2[i]
                derivative_fn(stage, u, p, c, lift_knots, drag_knots, k3)
                for i in range(N_STATE):
                    stage[i] = s[i] + dt * k3[i]
                derivative_fn(stage, u, p, c, lift_knots, drag_knots, k4)
                for i in range(N_STATE):
                    s[i] = s[i] + dt / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
            for i in range(N_STATE):
                out[i, j] = s[i]
    return step


_compiled: dict[str, Any] = {}


def compiled_step():
    """The step, compiled by numba (once per process); ImportError where numba is missing."""
    if "step" not in _compiled:
        import numba

        jit = numba.njit(cache=False, fastmath=False, error_model="numpy")
        _compiled["step"] = jit(_make_step(jit(_make_derivative(jit(hermite), jit(softplus)))))
    return _compiled["step"]


def python_step():
    """The same step in plain Python (slow; for checking this file's equations without numba)."""
    return _make_step(_make_derivative(hermite, softplus))


class NumbaPlant:
    """``step(states, commands, params) -> next states`` (columns = gliders) of the point mass in the bell
    thermal, through numba (or ``python=True``: the same code uncompiled)."""

    def __init__(self, plant: Any, python: bool = False) -> None:
        if plant.fidelity.value != "pointmass" or plant.air_structure != (("bell_thermal", N_AIR),):
            raise ValueError("the numba reference is the point mass in one bell thermal")
        self.scalars, self.lift_knots, self.drag_knots = constants(plant)
        self.substeps = plant.substeps
        self._step = python_step() if python else compiled_step()

    def __call__(self, states: np.ndarray, commands: np.ndarray, params: np.ndarray) -> np.ndarray:
        states = np.ascontiguousarray(states, dtype=float)
        out = np.empty_like(states)
        self._step(states, np.ascontiguousarray(commands, dtype=float), np.ascontiguousarray(params, dtype=float),
                   self.scalars, self.lift_knots, self.drag_knots, self.substeps, out)
        return out


def check(reference: NumbaPlant, plant: Any, air: Any, n: int = 64, holds: int = 20, seed: int = 0) -> dict:
    """Fly ``reference`` against ``plant.native_step`` from scattered states near trim: the largest
    relative difference per element (to max(|value|, 1e-2)) after one hold from the same state, and
    after ``holds`` chained holds."""
    from soarbench.model.plant import initial_state

    rng = np.random.default_rng(seed)
    states = np.tile(initial_state(plant, air, -50.0, -50.0, 100.0, 8.0)[:, None], (1, n))
    states[0:2] += rng.uniform(-80.0, 80.0, (2, n))
    states[3:8] += 0.05 * rng.standard_normal((5, n))
    commands = np.vstack([rng.uniform(-0.15, 0.15, n), rng.uniform(-0.7, 0.7, n)])
    params = np.tile(air.parameter_vector()[:, None], (1, n))

    def scalar(x: np.ndarray) -> np.ndarray:
        return np.column_stack([np.asarray(plant.native_step(x[:, j], commands[:, j], params[:, j])).ravel()
                                for j in range(n)])

    def relative(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-2)))

    one = relative(reference(states, commands, params), scalar(states))
    mine, theirs = states, states
    for _ in range(holds):
        mine, theirs = reference(mine, commands, params), scalar(theirs)
    return {"one_hold_max_relative": one, f"after_{holds}_holds_max_relative": relative(mine, theirs),
            "floor": 1e-2, "gliders": n}

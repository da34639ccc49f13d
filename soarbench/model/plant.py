"""The plant: one frozen object holding the named CasADi Functions every client uses.

``make_plant(fidelity, air)`` returns a :class:`Plant` whose Functions are

* ``derivative(state, command, air) -> state_dot``,
* ``substep(state, command, air) -> next_state``: one RK4 sub-step of ``Plant.dt`` seconds,
* ``step(state, command, air) -> next_state``: one 1 s command hold [P], integrated with a fixed
  number of classic RK4 sub-steps (``SUBSTEPS``, chosen by the convergence test in
  ``tests/model/test_integration.py`` and documented in the README),
* ``budget_step(state, command, air) -> (next_state, budget)``: the same step with the energy budget
  integrated alongside: budget = [aero work, updraft work, gust work] in J/kg over the hold, where
  d(g h + V^2/2)/dt = F_aero.V_air/m + g w_up - V_air.dW/dt (exact identity of the equations of motion),
* ``readings(state, air) -> readings``: airspeed, angles, winds at the centre and wing tips, energy.

The environment, the batched simulator and the optimiser all call these; none re-types the physics.
Functions are cached per (fidelity, airframe, controller settings, air *structure*): scenarios that
differ only in numbers share one Function.
"""

from __future__ import annotations

import enum
import functools
import os
import threading
from dataclasses import dataclass, field
from typing import Any, Literal, overload

import casadi as ca
import numpy as np

from soarbench.atmosphere.base import Air
from soarbench.command_box import PITCH_MAX as PITCH_MAX  # re-exported: the plant's command box
from soarbench.command_box import PITCH_MIN as PITCH_MIN
from soarbench.command_box import ROLL_LIMIT as ROLL_LIMIT
from soarbench.model import pointmass, sixdof, vectorised
from soarbench.model.airframe import DEFAULT_AIRFRAME, GRAVITY, Airframe
from soarbench.model.compiled import compile_function
from soarbench.model.frames import body_to_ned, specific_energy

COMMAND_NAMES = ("pitch_cmd", "roll_cmd")

# The command box: soarbench.command_box (the controller contract of every plant)
HOLD_SECONDS = 1.0  # agent step [P]

READING_NAMES = (
    "airspeed", "alpha", "beta", "roll", "pitch", "yaw", "energy",
    "updraft", "updraft_left", "updraft_right", "climb_rate",
)


class Fidelity(enum.StrEnum):
    """Which plant flies the glider."""

    SIXDOF = "sixdof"
    POINTMASS = "pointmass"


FIDELITIES = tuple(f.value for f in Fidelity)  # ("sixdof", "pointmass")


def check_fidelity(value: object, field: str = "--fidelity") -> Fidelity:
    """``value`` as a :class:`Fidelity`, or ValueError in one line naming ``field`` and what is allowed."""
    if not isinstance(value, str) or value not in FIDELITIES:
        raise ValueError(f"{field} must be {' or '.join(FIDELITIES)}, got {value!r}")
    return Fidelity(value)


# RK4 sub-steps per 1 s hold (dt = 1/SUBSTEPS s); see tests/model/test_integration.py.
SUBSTEPS = {Fidelity.SIXDOF: 50, Fidelity.POINTMASS: 20}


@dataclass(frozen=True)
class Plant:
    """A glider plant as named CasADi Functions (module docstring)."""

    fidelity: Fidelity
    airframe: Airframe
    settings: Any  # AttitudeAutopilot (6-DOF) or PointMassResponse (3-DOF)
    air_structure: tuple[tuple[str, int], ...]
    n_air: int
    substeps: int
    state_names: tuple[str, ...]
    state_units: tuple[str, ...]
    derivative: ca.Function = field(repr=False)
    substep: ca.Function = field(repr=False)
    step: ca.Function = field(repr=False)
    budget_step: ca.Function = field(repr=False)
    readings: ca.Function = field(repr=False)

    @property
    def n_state(self) -> int:
        return len(self.state_names)

    @property
    def dt(self) -> float:
        """Integration sub-step, s."""
        return HOLD_SECONDS / self.substeps

    @functools.cached_property
    def native_step(self) -> ca.Function:
        """``step`` compiled to native code (bit-identical; see :mod:`soarbench.model.compiled`)."""
        return compile_function(self.step)

    @functools.cached_property
    def native_readings(self) -> ca.Function:
        return compile_function(self.readings)

    @overload
    def batch_step(self, n: int, fast: bool = ..., buffered: Literal[False] = ...) -> ca.Function: ...

    @overload
    def batch_step(self, n: int, fast: bool = ..., *, buffered: Literal[True]) -> vectorised.Buffered: ...

    def batch_step(self, n: int, fast: bool = False, buffered: bool = False) -> ca.Function | vectorised.Buffered:
        """``step`` over ``n`` gliders at once (columns), threaded over the machine's cores.

        One glider per SIMD lane where this machine builds that (:mod:`soarbench.model.vectorised`), else
        ``native_step`` mapped. By default the lanes call the scalar libm for sines, exponentials, ...: the
        numbers are ``native_step``'s bit for bit, so a batch flight and its single-glider replay (the
        harness's, a search's confirmation) agree exactly. ``fast``: libmvec's vector functions instead,
        about 3x faster again and within 1e-12 relative of ``native_step`` per sub-step, but not
        bit-identical: a long 6-DOF flight's energy can part from its replay's by ~3e-9 J/kg in a thermal
        and by far more in turbulence. Either way a glider's numbers do not depend on the others in the batch.

        ``buffered``: instead of the Function, a callable ``step(states, commands, air) -> np.ndarray`` of the
        same Function through a CasADi function buffer (:class:`soarbench.model.vectorised.Buffered`): the
        same numbers to the bit, without converting numpy arrays to CasADi matrices and back at each call
        (a third of a fast call's CPU time at N = 512; ``benchmarks/sim_speed.py``, ``call_overhead``).
        """
        function = _batch_step(self, n, fast)
        return vectorised.buffered(function) if buffered else function

    @overload
    def batch_readings(self, n: int, buffered: Literal[False] = ...) -> ca.Function: ...

    @overload
    def batch_readings(self, n: int, *, buffered: Literal[True]) -> vectorised.Buffered: ...

    def batch_readings(self, n: int, buffered: bool = False) -> ca.Function | vectorised.Buffered:
        """``readings`` over ``n`` gliders (columns), threaded; ``buffered`` as :meth:`batch_step`'s."""
        function = _batched(self.native_readings, n)
        return vectorised.buffered(function) if buffered else function

    def index(self, name: str) -> int:
        return self.state_names.index(name)

    def read(self, state: np.ndarray, air_params: np.ndarray) -> dict[str, float]:
        """Numeric readings of one state, by name."""
        values = np.asarray(self.readings(state, air_params), dtype=float).ravel()
        return dict(zip(READING_NAMES, values.tolist(), strict=True))


def available_cores() -> int:
    """The cores this process may run on: its CPU affinity mask (taskset, cpusets), not the machine's count.

    ``os.cpu_count()`` counts every core of the machine, so threading by it oversubscribes a process
    confined to fewer (a CI job pinned to one core would run two threads on it).
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # no affinity call on this platform (macOS, Windows)
        return max(1, os.cpu_count() or 1)


def _batch_step(plant: Plant, n: int, fast: bool) -> ca.Function:
    vector = vectorised.batch_step(plant, n, exact=False) if fast else None
    if vector is None:  # the exact lanes need no libmvec: where the fast ones do not build, they may
        vector = vectorised.batch_step(plant, n, exact=True)
    return vector if vector is not None else _batched(plant.native_step, n)


@functools.lru_cache(maxsize=64)
def _batched(function: ca.Function, n: int) -> ca.Function:
    threads = max(1, min(n, available_cores()))
    return function.map(n, "thread", threads) if threads > 1 else function.map(n)


def _dynamics(fidelity: Fidelity, airframe: Airframe, settings: Any, air: Air,
              state: Any, command: Any, air_params: Any) -> tuple[Any, dict[str, Any]]:
    if fidelity is Fidelity.SIXDOF:
        return sixdof.dynamics(airframe, settings, air, state, command, air_params)
    return pointmass.dynamics(airframe, settings, air, state, command, air_params)


def _rk4(f: ca.Function, state: Any, command: Any, air_params: Any, dt: float) -> Any:
    k1 = f(state, command, air_params)
    k2 = f(state + dt / 2 * k1, command, air_params)
    k3 = f(state + dt / 2 * k2, command, air_params)
    k4 = f(state + dt * k3, command, air_params)
    return state + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _hold(substep: ca.Function, n_state: int, n_air: int, substeps: int, name: str) -> ca.Function:
    """Repeat ``substep`` ``substeps`` times with the command held (a loop in generated code)."""
    state = ca.MX.sym("state", n_state)
    command = ca.MX.sym("command", 2)
    air_params = ca.MX.sym("air", n_air)
    repeated = substep.fold(substeps)
    final = repeated(state, ca.repmat(command, 1, substeps), ca.repmat(air_params, 1, substeps))
    return ca.Function(name, [state, command, air_params], [final],
                       ["state", "command", "air"], ["next_state"])


def _build(fidelity: Fidelity, airframe: Airframe, settings: Any, air: Air) -> Plant:
    names = sixdof.STATE_NAMES if fidelity is Fidelity.SIXDOF else pointmass.STATE_NAMES
    units = sixdof.STATE_UNITS if fidelity is Fidelity.SIXDOF else pointmass.STATE_UNITS
    n_state, n_air = len(names), air.n_parameters
    substeps = SUBSTEPS[fidelity]
    dt = HOLD_SECONDS / substeps

    state = ca.SX.sym("state", n_state)
    command = ca.SX.sym("command", 2)
    air_params = ca.SX.sym("air", n_air)
    state_dot, extras = _dynamics(fidelity, airframe, settings, air, state, command, air_params)
    options = {"cse": True}
    derivative = ca.Function("derivative", [state, command, air_params], [state_dot],
                             ["state", "command", "air"], ["state_dot"], options)

    substep = ca.Function("substep", [state, command, air_params],
                          [_rk4(derivative, state, command, air_params, dt)],
                          ["state", "command", "air"], ["next_state"], options)
    step = _hold(substep, n_state, n_air, substeps, "step")

    # Energy budget: the three power terms appended as quadrature states of the same RK4.
    wind_centre = extras["wind_centre"]
    wind_rate = ca.jtimes(wind_centre, state, state_dot)  # dW/dt along the trajectory
    power = ca.vertcat(extras["aero_power"], GRAVITY * wind_centre[2],
                       -ca.dot(extras["v_air_neu"], wind_rate))
    augmented = ca.SX.sym("augmented", n_state + 3)
    aug_dot = ca.substitute(ca.vertcat(state_dot, power), state, augmented[:n_state])
    aug_derivative = ca.Function("budget_derivative", [augmented, command, air_params], [aug_dot], options)
    aug_substep = ca.Function("budget_substep", [augmented, command, air_params],
                              [_rk4(aug_derivative, augmented, command, air_params, dt)], options)
    aug_hold = _hold(aug_substep, n_state + 3, n_air, substeps, "budget_hold")
    s = ca.MX.sym("state", n_state)
    u = ca.MX.sym("command", 2)
    p = ca.MX.sym("air", n_air)
    final = aug_hold(ca.vertcat(s, ca.MX.zeros(3)), u, p)
    budget_step = ca.Function("budget_step", [s, u, p], [final[:n_state], final[n_state:]],
                              ["state", "command", "air"], ["next_state", "budget"])

    if fidelity is Fidelity.SIXDOF:
        roll, pitch, yaw = state[6], state[7], state[8]
    else:
        roll, pitch, yaw = state[6], state[7], state[5]
    readings_expr = ca.vertcat(
        extras["airspeed"], extras["alpha"], extras["beta"], roll, pitch, yaw,
        specific_energy(state[2], extras["airspeed"], GRAVITY),
        wind_centre[2], extras["wind_left"][2], extras["wind_right"][2],
        state_dot[2],
    )
    readings = ca.Function("readings", [state, air_params], [readings_expr],
                           ["state", "air"], ["readings"], options)
    return Plant(fidelity, airframe, settings, air.structure(), n_air, substeps, names, units,
                 derivative, substep, step, budget_step, readings)


_CACHE: dict[tuple, Plant] = {}
_LOCK = threading.Lock()


def default_settings(fidelity: Fidelity) -> Any:
    if fidelity is Fidelity.SIXDOF:
        return sixdof.AttitudeAutopilot()
    return pointmass.PointMassResponse()


def make_plant(fidelity: Fidelity | str, air: Air | None = None, airframe: Airframe = DEFAULT_AIRFRAME,
               settings: Any = None) -> Plant:
    """The cached plant for this fidelity, airframe, controller settings and air structure."""
    fidelity = Fidelity(fidelity)
    air = air if air is not None else Air()
    settings = settings if settings is not None else default_settings(fidelity)
    key = (fidelity, airframe, settings, air.structure())
    with _LOCK:
        plant = _CACHE.get(key)
        if plant is None:
            plant = _build(fidelity, airframe, settings, air)
            _CACHE[key] = plant
    return plant


# jac_penalty of the called wind Function and of its reverse derivative [C]: below CasADi's default (2),
# so that a derivative in many directions (16 for the Lagrangian's Hessian, 30 for the Jacobian) is taken
# through the wind's 3 x 4 Jacobian rather than direction by direction (benchmarks/optimal_speed.py).
_CALLED_WIND_JAC_PENALTY = 0.5


class _CapturedWind:
    """Stands in for an :class:`Air` while the 6-DOF equations are built: each wind it is asked for is a
    fresh symbol, and the point (and time) it was asked at is kept, so that the winds can be called."""

    def __init__(self) -> None:
        self.points: list[Any] = []
        self.winds: list[Any] = []

    def wind(self, params: Any, position: Any, t: Any) -> Any:
        symbol = ca.SX.sym(f"wind_{len(self.winds)}", 3)
        self.points.append(ca.vertcat(position, t))
        self.winds.append(symbol)
        return symbol

    def wind_span(self, params: Any, position: Any, offset: Any, t: Any, max_offset: float) -> tuple[Any, ...]:
        # captured centre, left, right: the order of the points realisation_step calls the wind at
        centre = self.wind(params, position, t)
        left, right = self.wind(params, position - offset, t), self.wind(params, position + offset, t)
        return centre, left, right, right - left


def realisation_wind(air: Air, gradient: bool = False) -> ca.Function:
    """``wind(point = (x, y, h, t)) -> W`` (north, east, up; m/s) of this one ``air``, its numbers constants,
    for optimisers to call; with ``gradient``, also dW/d(x, y, h) (3 x 3, 1/s) and dW/dt (3, m/s^2)."""
    point = ca.SX.sym("point", 4)
    wind = air.wind(ca.DM(air.parameter_vector()), point[:3], point[3])
    outputs = [wind, ca.jacobian(wind, point[:3]), ca.jacobian(wind, point[3])] if gradient else [wind]
    penalty = {"jac_penalty": _CALLED_WIND_JAC_PENALTY}
    return ca.Function("wind_and_gradient" if gradient else "wind", [point], outputs,
                       {"cse": True, **penalty, "forward_options": penalty, "reverse_options": penalty})


def realisation_step(plant: Plant, air: Air) -> ca.Function:
    """``plant.step`` for this one ``air`` (its numbers fixed), built for optimisers that differentiate it.

    Same arguments and the same arithmetic as ``plant.step`` (its ``air`` argument is ignored: the numbers
    are constants), but every wind the 6-DOF equations evaluate (centre and both wing tips, in each RK4
    stage) is a call of one ``wind(position, t)`` Function instead of being written out. Through Dryden
    turbulence (64 Fourier modes per point) the written-out step's derivatives are what make its NLP
    ~120 MB of C: the Lagrangian's Hessian propagates 16 directions through every cosine. Called, the
    wind's derivatives go through its own 3 x 4 Jacobian and Hessian, built once. Only the 6-DOF plant
    (the interface reference's).
    """
    if plant.fidelity is not Fidelity.SIXDOF:
        raise ValueError(f"realisation_step is for the 6-DOF plant, got {plant.fidelity.value}")
    if air.structure() != plant.air_structure:
        raise ValueError("realisation_step: the air's structure is not the plant's")
    n_state = plant.n_state
    state = ca.SX.sym("state", n_state)
    command = ca.SX.sym("command", 2)
    captured = _CapturedWind()
    state_dot, _ = sixdof.dynamics(plant.airframe, plant.settings, captured, state, command, ca.SX(0, 1))
    options = {"cse": True}
    points = ca.Function("wind_points", [state], [ca.horzcat(*captured.points)], options)
    rates = ca.Function("rates_given_winds", [state, command, ca.horzcat(*captured.winds)], [state_dot], options)
    wind = realisation_wind(air)
    s, u = ca.MX.sym("state", n_state), ca.MX.sym("command", 2)
    unused = ca.MX.sym("air", plant.n_air)
    at = points(s)
    winds = ca.horzcat(*[wind(at[:, i]) for i in range(at.shape[1])])
    derivative = ca.Function("derivative_called_wind", [s, u, unused], [rates(s, u, winds)])
    substep = ca.Function("substep_called_wind", [s, u, unused], [_rk4(derivative, s, u, unused, plant.dt)])
    return _hold(substep, n_state, plant.n_air, plant.substeps, "step_called_wind")


def initial_state(plant: Plant, air: Air, x: float, y: float, h: float, airspeed: float,
                  heading: float = 0.0, roll: float = 0.0, pitch: float = 0.0) -> np.ndarray:
    """State at rest in the air: flying at ``airspeed`` along the body x axis (alpha = beta = 0) [P].

    The paper starts at h0 = 100 m, V0 = 8 m/s with theta = phi = psi = 0 [P]. In the 6-DOF plant the
    inertial body velocity adds the wind at the start point, so that the *airspeed* is V0.
    """
    if plant.fidelity is Fidelity.POINTMASS:
        # the air-relative velocity along the nose: gamma = pitch for alpha = 0
        return np.array([x, y, h, airspeed, pitch, heading, roll, pitch, 0.0])
    state = np.zeros(plant.n_state)
    state[0:3] = (x, y, h)
    state[6:9] = (roll, pitch, heading)
    wind = air.wind_at((x, y, h), 0.0)
    rotation = np.asarray(ca.DM(body_to_ned(roll, pitch, heading)), dtype=float)
    wind_body = rotation.T @ np.array([wind[0], wind[1], -wind[2]])
    state[3:6] = np.array([airspeed, 0.0, 0.0]) + wind_body
    return state

"""One glider's flight: the loop the gymnasium environments wrap and the harness drives.

A :class:`Flight` is one episode of one scenario on the shared plant (:mod:`soarbench.model.plant`)::

    flight = Flight(scenario, "sixdof", seed=0)
    observation = flight.reset()                  # the glider at the scenario's start, t = 0
    while not observation.done:
        observation = flight.step((theta_cmd, phi_cmd))   # rad, held 1 s [P]

A command is clipped to the plant's box, theta_cmd in [PITCH_MIN, PITCH_MAX] and phi_cmd in
[-ROLL_LIMIT, ROLL_LIMIT]; each step returns a :class:`FlightObservation`: the paper's [tau, w], the
readings a real glider has, the command flown, the reward and why the episode ended (:func:`end_reasons`,
or "horizon"). Actions in [-1, 1] are the gymnasium environments' business (:mod:`soarbench.env`),
never this module's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from soarbench.command_box import TORQUE_SCALE
from soarbench.controllers import GliderReading
from soarbench.model import pointmass
from soarbench.model.plant import (
    PITCH_MAX,
    PITCH_MIN,
    READING_NAMES,
    ROLL_LIMIT,
    Fidelity,
    Plant,
    initial_state,
    make_plant,
)
from soarbench.scenarios import Scenario

__all__ = [
    "LIMIT_REASONS", "PITCH_MAX", "PITCH_MIN", "ROLL_LIMIT", "TORQUE_SCALE", "Flight", "FlightObservation",
    "broken_limits", "clip_command", "end_reasons", "inside_limits", "limit_bounds", "observation",
]

COMMAND_LOW = np.array([PITCH_MIN, -ROLL_LIMIT])  # (theta_cmd, phi_cmd) lower bounds, rad
COMMAND_HIGH = np.array([PITCH_MAX, ROLL_LIMIT])  # upper bounds, rad

_READING = {name: i for i, name in enumerate(READING_NAMES)}


class _Calls:
    """One glider's ``Plant.native_step`` and ``native_readings`` through CasADi function buffers.

    The same compiled code as calling the Functions (so the same numbers to the bit), without converting
    numpy arrays to and from CasADi matrices at each call, which costs a single glider's step about as
    much as the physics. The buffers point into this object's arrays: fill ``state`` and ``command``,
    call, read ``next_state`` or ``readings``.
    """

    def __init__(self, plant: Plant, air_params: np.ndarray) -> None:
        self.state = np.zeros(plant.n_state)
        self.command = np.zeros(2)
        self.air = np.array(air_params, dtype=float)
        self.next_state = np.zeros(plant.n_state)
        self.readings = np.zeros(len(READING_NAMES))
        self._step_buffer, self.step = plant.native_step.buffer()
        for i, array in enumerate((self.state, self.command, self.air)):
            self._step_buffer.set_arg(i, memoryview(array))
        self._step_buffer.set_res(0, memoryview(self.next_state))
        self._read_buffer, self.read = plant.native_readings.buffer()
        for i, array in enumerate((self.state, self.air)):
            self._read_buffer.set_arg(i, memoryview(array))
        self._read_buffer.set_res(0, memoryview(self.readings))


# the end reasons of broken_limits' tests, in the order they are tested: the first broken names the end
LIMIT_REASONS = ("non_finite_state", "altitude_below_minimum", "airspeed_below_minimum", "airspeed_above_maximum",
                 "flight_path_beyond_point_mass")


def broken_limits(scenario: Scenario, altitude: Any, airspeed: Any, finite: Any = True,
                  flight_path: Any = None) -> tuple[Any, ...]:
    """Which of the episode's limits a glider or node breaks, one test per :data:`LIMIT_REASONS`, in order.

    The limits: a non-finite state or reading (``finite`` False), h < ``scenario.min_altitude`` (m),
    airspeed outside [``min_airspeed``, ``max_airspeed``] (m/s) [P], and for the point mass a flight
    path angle ``flight_path`` (rad) steeper than ``pointmass.MAX_FLIGHT_PATH``, where it stops being
    a model of the glider [C]; ``flight_path`` None (the 6-DOF) has no such limit. Elementwise: floats
    give booleans, arrays boolean arrays (broadcast together). A NaN breaks no comparison: ``finite``
    is what catches it.
    """
    steep = False if flight_path is None else abs(flight_path) > pointmass.MAX_FLIGHT_PATH
    return (np.logical_not(finite), altitude < scenario.min_altitude, airspeed < scenario.min_airspeed,
            airspeed > scenario.max_airspeed, steep)


def flight_path_of(plant: Plant, states: Any) -> Any:
    """The flight-path angle (rad) row of ``states`` (a state, or states as columns) that
    :func:`broken_limits` tests: the point mass's; None for the 6-DOF, which has no such limit."""
    return states[plant.index("flight_path")] if plant.fidelity is Fidelity.POINTMASS else None


def inside_limits(scenario: Scenario, altitude: Any, airspeed: Any, finite: Any = True,
                  flight_path: Any = None) -> np.ndarray:
    """Whether each glider or node breaks none of :func:`broken_limits` (same arguments; a boolean array)."""
    return ~np.logical_or.reduce(np.broadcast_arrays(*broken_limits(scenario, altitude, airspeed, finite,
                                                                    flight_path)))


def limit_bounds(scenario: Scenario, altitude_margin: float = 0.0,
                 airspeed_margin: float = 0.0) -> tuple[float, float, float]:
    """(lowest altitude in m, lowest and highest airspeed in m/s) that break none of :func:`broken_limits`'
    scenario limits, each moved ``altitude_margin`` m or ``airspeed_margin`` m/s inside: an optimiser's
    bounds, kept strictly inside by a positive margin."""
    return (scenario.min_altitude + altitude_margin, scenario.min_airspeed + airspeed_margin,
            scenario.max_airspeed - airspeed_margin)


def _end_reason(scenario: Scenario, plant: Plant, state: list[float], readings: list[float]) -> str | None:
    """:func:`end_reasons` of one glider, on its state and readings as Python floats (the same tests, in
    the same order, on the same float64 values: the same answer, without the arrays)."""
    finite = all(map(math.isfinite, state)) and all(map(math.isfinite, readings))
    flight_path = flight_path_of(plant, state)
    broken = broken_limits(scenario, state[plant.index("h")], readings[_READING["airspeed"]], finite, flight_path)
    for reason, hit in zip(LIMIT_REASONS, broken, strict=True):  # a loop: half a generator's cost, per step
        if hit:
            return reason
    return None


def observation(readings: np.ndarray, torque_scale: float = TORQUE_SCALE) -> np.ndarray:
    """[tau, w] from readings (columns = gliders): tau = k (w_L - w_R), w the updraft at the glider [P].

    float32, as the gymnasium environments' observation space is.
    """
    tau = torque_scale * (readings[_READING["updraft_left"]] - readings[_READING["updraft_right"]])
    return np.stack([tau, readings[_READING["updraft"]]]).astype(np.float32)


def end_reasons(scenario: Scenario, plant: Plant, state: np.ndarray, readings: np.ndarray) -> list[str | None]:
    """Why each glider's episode ended (columns), or None; termination only, truncation is apart.

    The first limit each glider breaks, in :func:`broken_limits`' order (:data:`LIMIT_REASONS`).
    """
    finite = np.all(np.isfinite(state), axis=0) & np.all(np.isfinite(readings), axis=0)
    flight_path = flight_path_of(plant, state)
    broken = np.array(np.broadcast_arrays(*broken_limits(scenario, state[plant.index("h")],
                                                         readings[_READING["airspeed"]], finite, flight_path)))
    first = np.argmax(broken, axis=0).tolist()  # the first True of each column
    return [LIMIT_REASONS[k] if ended else None for k, ended in zip(first, broken.any(axis=0).tolist(), strict=True)]


def clip_command(command: Sequence[float] | np.ndarray) -> np.ndarray:
    """(theta_cmd, phi_cmd) in rad as float64, clipped to the plant's box; a wrong shape or NaN/inf
    raises ``ValueError``."""
    array = np.asarray(command, dtype=float)
    if array.shape != (2,):
        raise ValueError(f"command must be (theta_cmd, phi_cmd) in rad, shape (2,), got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"command must be finite, got {array.tolist()}")
    return np.clip(array, COMMAND_LOW, COMMAND_HIGH)


@dataclass(frozen=True)
class FlightObservation(GliderReading):
    """What one glider reads after a reset or a step: its :class:`soarbench.controllers.GliderReading`
    (``tau`` and ``updraft`` float32 values, 0 after a non-finite state; ``tau``'s k the flight's
    ``torque_scale``), its energy, the plant state, the command flown over the step and how the
    episode stands.
    """

    energy: float  # g h + V^2/2, J/kg
    reward: float  # energy gain over the step, J/kg [P]; 0 at a reset and after a non-finite state
    command: tuple[float, float]  # (theta_cmd, phi_cmd) flown over the step, rad; (nan, nan) at a reset
    state: dict[str, float]  # the plant state by name (Plant.state_names)
    terminated: bool  # a limit ended the episode (end_reason names it)
    truncated: bool  # the horizon ended it (end_reason "horizon")
    end_reason: str | None  # None while flying

    @property
    def done(self) -> bool:
        """Whether the episode has ended (terminated or truncated)."""
        return self.terminated or self.truncated

    @property
    def paper_observation(self) -> np.ndarray:
        """[tau, w] as float32, the gymnasium environments' observation [P]."""
        return np.array([self.tau, self.updraft], dtype=np.float32)


class Flight:
    """One episode of ``scenario`` on the ``fidelity`` plant, the air seeded with ``seed``.

    ``seed`` None flies the scenario's own seed; otherwise ``scenario.with_seed(seed)`` (the
    harness's episode seed). ``torque_scale`` is k of tau = k (w_L - w_R). The glider stands at the
    scenario's start from construction; :meth:`reset` returns its first observation and must come
    before :meth:`step`. Stepping on after the episode ended integrates on (the environments'
    behaviour); the harness stops at the first end.
    """

    def __init__(self, scenario: Scenario, fidelity: str | Fidelity = "sixdof", seed: int | None = None,
                 torque_scale: float = TORQUE_SCALE) -> None:
        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario must be a soarbench Scenario, got {type(scenario).__name__}")
        self.scenario = scenario.with_seed(int(seed)) if seed is not None else scenario
        self.fidelity = Fidelity(fidelity)
        self.torque_scale = float(torque_scale)
        self.plant = make_plant(self.fidelity, self.scenario.air, self.scenario.airframe)
        self.air_params = self.scenario.air.parameter_vector()
        self._state = self.start_state()
        self._steps = 0
        self._energy = math.nan
        self._started = False

    def start_state(self) -> np.ndarray:
        """The plant state at the scenario's start (:func:`soarbench.model.plant.initial_state`)."""
        s = self.scenario.start
        return initial_state(self.plant, self.scenario.air, s.x, s.y, s.h, s.airspeed, s.heading, s.roll, s.pitch)

    @property
    def state(self) -> np.ndarray:
        """The plant state now (a copy; names: ``plant.state_names``)."""
        return self._state.copy()

    @property
    def steps(self) -> int:
        """1 s steps flown since the reset."""
        return self._steps

    def reset(self) -> FlightObservation:
        """Put the glider back at the scenario's start; its observation at t = 0."""
        self._state = self.start_state()
        self._steps = 0
        readings = self._read()
        self._energy = float(readings[_READING["energy"]])
        self._started = True
        return self._observe(readings, (math.nan, math.nan), 0.0, None, False, False)

    def step(self, command: Sequence[float] | np.ndarray) -> FlightObservation:
        """Hold ``command`` = (theta_cmd, phi_cmd) in rad, clipped to the plant's box, for 1 s [P].

        Raises ``ValueError`` for a command of the wrong shape or not finite, ``RuntimeError``
        before :meth:`reset`.
        """
        if not self._started:
            raise RuntimeError("Flight.step() before reset()")
        flown = clip_command(command)
        calls = self._calls()
        calls.state[:] = self._state
        calls.command[:] = flown
        calls.step()
        self._state = calls.next_state.copy()
        self._steps += 1
        readings = self._read()
        energy = float(readings[_READING["energy"]])
        reward = energy - self._energy
        self._energy = energy
        reason = _end_reason(self.scenario, self.plant, self._state.tolist(), readings.tolist())
        terminated = reason is not None
        truncated = not terminated and self._steps >= self.scenario.steps
        if truncated:
            reason = "horizon"
        if reason == "non_finite_state":
            reward = 0.0
        return self._observe(readings, (float(flown[0]), float(flown[1])), float(reward), reason,
                             terminated, truncated)

    def _calls(self) -> _Calls:
        """The plant's buffered calls for this glider, made on first use (not copied with the flight)."""
        calls = self.__dict__.get("_buffered")
        if calls is None:
            calls = self._buffered = _Calls(self.plant, self.air_params)
        return calls

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state.pop("_buffered", None)  # CasADi buffers point into memory: a copy makes its own
        return state

    def _read(self) -> np.ndarray:
        calls = self._calls()
        calls.state[:] = self._state
        calls.read()
        return calls.readings.copy()

    def _observe(self, readings: np.ndarray, command: tuple[float, float], reward: float, reason: str | None,
                 terminated: bool, truncated: bool) -> FlightObservation:
        state: dict[str, Any] = dict(zip(self.plant.state_names, self._state.tolist(), strict=True))
        values = readings.tolist()
        if reason == "non_finite_state":
            tau = updraft = 0.0
        else:  # observation()'s float64 arithmetic and float32 rounding, on one glider's floats
            tau = float(np.float32(self.torque_scale * (values[_READING["updraft_left"]]
                                                        - values[_READING["updraft_right"]])))
            updraft = float(np.float32(values[_READING["updraft"]]))
        return FlightObservation(
            time=state["t"], tau=tau, updraft=updraft,
            updraft_left=values[_READING["updraft_left"]],
            updraft_right=values[_READING["updraft_right"]],
            airspeed=values[_READING["airspeed"]],
            altitude=state["h"], x=state["x"], y=state["y"], roll=state["roll"], pitch=state["pitch"],
            heading=state["yaw"] if "yaw" in state else state["heading"],
            climb_rate=values[_READING["climb_rate"]],
            energy=values[_READING["energy"]],
            reward=reward, command=command, state=state,
            terminated=terminated, truncated=truncated, end_reason=reason,
        )

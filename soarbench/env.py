"""Gymnasium environments: the paper's thermal-soaring task on the shared plant.

``gymnasium.make("soarbench/ThermalSoaring-v0", fidelity="sixdof" | "pointmass", scenario=...)`` and
``gymnasium.make_vec("soarbench/ThermalSoaring-v0", num_envs=N, vectorization_mode="vector_entry_point")``
both step the same compiled ``Plant.step`` Function (the vector env maps it over N gliders).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from soarbench.atmosphere import Air, BellThermal
from soarbench.model import pointmass
from soarbench.model.plant import READING_NAMES, Fidelity, Plant, initial_state, make_plant
from soarbench.scenarios import Scenario, StartState

# Action ranges [C] (the paper's ranges were lost): the EasyGlider's wings-level minimum-sink glide is
# flown at theta = 0.0 deg (soarbench airframe), so the top of the pitch range holds it there and never
# commands a stall; -10 deg reaches ~15 m/s. Bank up to 45 deg (SPEC: 45..60 deg).
PITCH_MIN = math.radians(-10.0)
PITCH_MAX = math.radians(0.0)
ROLL_LIMIT = math.radians(45.0)
TORQUE_SCALE = 100.0  # k in tau = k (w_L - w_R) [P]

_READING = {name: i for i, name in enumerate(READING_NAMES)}


def training_scenario() -> Scenario:
    """The paper's training flight: round thermal w_max = 8 m/s, R = 50 m at the origin [P/I];
    start (-50, -50) m [I], h0 = 100 m, V0 = 8 m/s, heading +x [P]."""
    return Scenario(name="paper-training", air=Air((BellThermal(w_max=8.0, radius=50.0),)),
                    start=StartState())


def action_to_command(action: np.ndarray) -> np.ndarray:
    """Map actions in [-1, 1]^2 (rows: pitch, roll) linearly onto (theta_cmd, phi_cmd) in rad."""
    action = np.asarray(action, dtype=float)
    pitch = PITCH_MIN + (action[0] + 1.0) * 0.5 * (PITCH_MAX - PITCH_MIN)
    roll = action[1] * ROLL_LIMIT
    return np.stack([pitch, roll])


def command_to_action(command: np.ndarray) -> np.ndarray:
    """Inverse of :func:`action_to_command`."""
    command = np.asarray(command, dtype=float)
    pitch = 2.0 * (command[0] - PITCH_MIN) / (PITCH_MAX - PITCH_MIN) - 1.0
    return np.stack([pitch, command[1] / ROLL_LIMIT])


def checked_action(action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """The action as float64 clipped to [-1, 1]; a wrong shape or a NaN/inf raises ``ValueError``."""
    array = np.asarray(action, dtype=float)
    if array.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"action must be finite, got {array.tolist()}")
    return np.clip(array, -1.0, 1.0)


def observation(readings: np.ndarray, torque_scale: float = TORQUE_SCALE) -> np.ndarray:
    """[tau, w] from readings (columns = gliders): tau = k (w_L - w_R), w the updraft at the glider [P]."""
    tau = torque_scale * (readings[_READING["updraft_left"]] - readings[_READING["updraft_right"]])
    return np.stack([tau, readings[_READING["updraft"]]]).astype(np.float32)


def end_reasons(scenario: Scenario, plant: Plant, state: np.ndarray, readings: np.ndarray) -> list[str | None]:
    """Why each glider's episode ended (columns), or None; termination only, truncation is apart."""
    altitude = state[plant.index("h")]
    if plant.fidelity is Fidelity.POINTMASS:
        steep = np.abs(state[plant.index("flight_path")]) > pointmass.MAX_FLIGHT_PATH
    else:
        steep = np.zeros(state.shape[1], dtype=bool)
    airspeed = readings[_READING["airspeed"]]
    finite = np.all(np.isfinite(state), axis=0) & np.all(np.isfinite(readings), axis=0)
    reasons: list[str | None] = []
    for i in range(state.shape[1]):
        if not finite[i]:
            reasons.append("non_finite_state")
        elif altitude[i] < scenario.min_altitude:
            reasons.append("altitude_below_minimum")
        elif airspeed[i] < scenario.min_airspeed:
            reasons.append("airspeed_below_minimum")
        elif airspeed[i] > scenario.max_airspeed:
            reasons.append("airspeed_above_maximum")
        elif steep[i]:
            reasons.append("flight_path_beyond_point_mass")
        else:
            reasons.append(None)
    return reasons


@dataclass
class _Flight:
    """What both environments need to fly one scenario."""

    scenario: Scenario
    plant: Plant
    air: Air
    air_params: np.ndarray

    @classmethod
    def create(cls, scenario: Scenario, fidelity: Fidelity, seed: int | None) -> _Flight:
        if seed is not None:
            scenario = scenario.with_seed(int(seed))
        plant = make_plant(fidelity, scenario.air, scenario.airframe)
        return cls(scenario, plant, scenario.air, scenario.air.parameter_vector())

    def start_state(self) -> np.ndarray:
        s = self.scenario.start
        return initial_state(self.plant, self.air, s.x, s.y, s.h, s.airspeed, s.heading, s.roll, s.pitch)


class ThermalSoaringEnv(gym.Env):
    """Thermal soaring of an unpowered glider, with the source paper's interface.

    ## Description
    A glider (6-DOF rigid body tracking commanded attitude with a PID autopilot, or its 3-DOF
    point-mass reduction) starts near a thermal and must harvest as much energy as it can in 100 s
    (Aerospace 10(10):895, 2023) [P]. Each step holds a commanded pitch and roll for 1 s [P].

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: [pitch, roll], mapped linearly to theta_cmd in
    [PITCH_MIN, PITCH_MAX] = [-10, 0] deg and phi_cmd in [-45, 45] deg [C: the paper's ranges were lost].
    Out-of-range values are clipped; NaN/inf raise ``ValueError``.

    ## Observation Space
    ``Box(-inf, inf, (2,), float32)`` [P]:

    | index | meaning                                      | min  | max | unit |
    |-------|----------------------------------------------|------|-----|------|
    | 0     | tau = k (w_L - w_R), k = 100, wing-tip updrafts | -inf | inf | m/s  |
    | 1     | w, updraft at the glider                     | -inf | inf | m/s  |

    Circling right (clockwise from above) in a thermal, the right wing points in: tau < 0 [P].

    ## Rewards
    Energy gain per unit mass over the step, Delta(g h + V^2/2) in J/kg, V the airspeed [P]; an
    episode's return is the paper's "energy gain independent of mass".

    ## Starting State
    The scenario's ``start`` (default: (-50, -50) m, h0 = 100 m, V0 = 8 m/s, theta = phi = psi = 0 [P/I]),
    deterministic.

    ## Episode End
    Termination [P]: h < 20 m, airspeed < 5 m/s or > 30 m/s; also a non-finite state (never silent)
    and, for the point mass only, a flight path steeper than 80 deg, where it stops being a model of
    the glider (``pointmass.MAX_FLIGHT_PATH``) [C].
    Truncation: the scenario's horizon, 100 s [P]. ``info["end_reason"]`` names which.

    ## Arguments
    ``scenario`` (``Scenario``, default the paper's training scenario), ``fidelity`` ("sixdof" or
    "pointmass"), ``torque_scale`` (k, default 100). ``reset(seed=s)`` draws seeded air components
    (turbulence) from ``s``; without a seed the scenario's own seed is used.

    ## Info
    ``state`` (name -> value), ``time`` (s), ``energy`` (J/kg), ``airspeed``, ``updraft_left``,
    ``updraft_right``, ``command`` ((theta_cmd, phi_cmd) rad), ``end_reason`` (None while flying).

    ## Version History
    * v0: initial version.
    """

    metadata = {"render_modes": []}

    def __init__(self, scenario: Scenario | None = None, fidelity: str | Fidelity = "sixdof",
                 torque_scale: float = TORQUE_SCALE) -> None:
        self.scenario = scenario if scenario is not None else training_scenario()
        self.fidelity = Fidelity(fidelity)
        self.torque_scale = float(torque_scale)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
        self._flight = _Flight.create(self.scenario, self.fidelity, None)
        self._state = self._flight.start_state()
        self._steps = 0
        self._energy = 0.0

    @property
    def plant(self) -> Plant:
        return self._flight.plant

    @property
    def flight_scenario(self) -> Scenario:
        """The scenario being flown, with the episode's seed applied."""
        return self._flight.scenario

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._flight = _Flight.create(self.scenario, self.fidelity, seed)
        self._state = self._flight.start_state()
        self._steps = 0
        readings = self._read(self._state)
        self._energy = float(readings[_READING["energy"]])
        return self._observe(readings), self._info(readings, None, np.full(2, np.nan))

    def step(self, action: Any):
        action = checked_action(action, (2,))
        command = action_to_command(action)
        plant, flight = self._flight.plant, self._flight
        self._state = np.asarray(plant.native_step(self._state, command, flight.air_params), dtype=float).ravel()
        self._steps += 1
        readings = self._read(self._state)
        energy = float(readings[_READING["energy"]])
        reward = energy - self._energy
        self._energy = energy
        reason = end_reasons(flight.scenario, plant, self._state[:, None], readings[:, None])[0]
        terminated = reason is not None
        truncated = not terminated and self._steps >= flight.scenario.steps
        if truncated:
            reason = "horizon"
        obs = self._observe(readings)
        if reason == "non_finite_state":
            obs = np.zeros(2, dtype=np.float32)
            reward = 0.0
        return obs, float(reward), terminated, truncated, self._info(readings, reason, command)

    def _read(self, state: np.ndarray) -> np.ndarray:
        return np.asarray(self._flight.plant.native_readings(state, self._flight.air_params), dtype=float).ravel()

    def _observe(self, readings: np.ndarray) -> np.ndarray:
        return observation(readings[:, None], self.torque_scale)[:, 0]

    def _info(self, readings: np.ndarray, reason: str | None, command: np.ndarray) -> dict[str, Any]:
        names = self._flight.plant.state_names
        return {
            "state": dict(zip(names, self._state.tolist(), strict=True)),
            "time": float(self._state[names.index("t")]),
            "energy": float(readings[_READING["energy"]]),
            "airspeed": float(readings[_READING["airspeed"]]),
            "updraft_left": float(readings[_READING["updraft_left"]]),
            "updraft_right": float(readings[_READING["updraft_right"]]),
            "command": tuple(float(c) for c in command),
            "end_reason": reason,
        }


class ThermalSoaringVectorEnv(VectorEnv):
    """``num_envs`` gliders of :class:`ThermalSoaringEnv`, stepped together by one mapped Function.

    Same dynamics, observation, reward and episode end as the single environment (the same Plant
    Function, mapped over columns). Autoreset is NEXT_STEP (gymnasium's default): the step after an
    episode ends resets that glider, ignores its action and returns reward 0. ``reset(seed=s)`` seeds
    glider i with s + i.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, scenario: Scenario | None = None,
                 fidelity: str | Fidelity = "sixdof", torque_scale: float = TORQUE_SCALE) -> None:
        self.num_envs = int(num_envs)
        self.scenario = scenario if scenario is not None else training_scenario()
        self.fidelity = Fidelity(fidelity)
        self.torque_scale = float(torque_scale)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self._seeds: list[int | None] = [None] * self.num_envs
        self._flights = [_Flight.create(self.scenario, self.fidelity, None) for _ in range(self.num_envs)]
        self._plant = self._flights[0].plant
        self._states = np.column_stack([f.start_state() for f in self._flights])
        self._air = np.column_stack([f.air_params for f in self._flights]) if self._plant.n_air else \
            np.zeros((0, self.num_envs))
        self._steps = np.zeros(self.num_envs, dtype=int)
        self._energy = np.zeros(self.num_envs)
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._step_fn = self._plant.batch_step(self.num_envs)
        self._read_fn = self._plant.batch_readings(self.num_envs)

    def _reset_glider(self, i: int, seed: int | None) -> None:
        self._flights[i] = _Flight.create(self.scenario, self.fidelity, seed)
        self._states[:, i] = self._flights[i].start_state()
        if self._plant.n_air:
            self._air[:, i] = self._flights[i].air_params
        self._steps[i] = 0

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed if isinstance(seed, int) else None)
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        for i, s in enumerate(seeds):
            self._reset_glider(i, s)
        readings = self._read()
        self._energy = readings[_READING["energy"]].copy()
        self._needs_reset[:] = False
        return self._observe(readings).T.copy(), {}

    def step(self, actions: Any):
        actions = checked_action(actions, (self.num_envs, 2))
        commands = action_to_command(actions.T)
        stepped = np.asarray(self._step_fn(self._states, commands, self._air), dtype=float)
        resetting = self._needs_reset.copy()
        self._states = np.where(resetting[None, :], self._states, stepped)
        for i in np.flatnonzero(resetting):
            self._reset_glider(i, None)
        self._steps[~resetting] += 1
        readings = self._read()
        energy = readings[_READING["energy"]]
        rewards = np.where(resetting, 0.0, energy - self._energy)
        self._energy = energy.copy()
        reasons = end_reasons(self.scenario, self._plant, self._states, readings)
        terminated = np.array([r is not None for r in reasons]) & ~resetting
        truncated = ~terminated & ~resetting & (self._steps >= self.scenario.steps)
        observations = self._observe(readings)
        bad = np.array([r == "non_finite_state" for r in reasons]) & terminated
        observations[:, bad] = 0.0
        rewards = np.where(bad, 0.0, rewards)
        self._needs_reset = terminated | truncated
        end_reason = np.array([
            "horizon" if truncated[i] else (reasons[i] if terminated[i] else None)
            for i in range(self.num_envs)
        ], dtype=object)
        infos = {"end_reason": end_reason, "energy": energy.copy()}
        return observations.T.copy(), rewards.astype(np.float64), terminated, truncated, infos

    def _read(self) -> np.ndarray:
        return np.asarray(self._read_fn(self._states, self._air), dtype=float)

    def _observe(self, readings: np.ndarray) -> np.ndarray:
        return observation(readings, self.torque_scale)

    @property
    def states(self) -> np.ndarray:
        """The gliders' states (columns), read-only copy."""
        return self._states.copy()

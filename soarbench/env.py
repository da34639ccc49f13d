"""Gymnasium environments: the paper's thermal-soaring task on the shared plant.

``gymnasium.make("soarbench/ThermalSoaring-v2", fidelity="sixdof" | "pointmass", scenario=...)`` and
``gymnasium.make_vec("soarbench/ThermalSoaring-v2", num_envs=N, vectorization_mode="vector_entry_point")``
both step the same compiled ``Plant.step`` Function (the vector env maps it over N gliders). The
single env wraps :class:`soarbench.flight.Flight`, the public flight loop the harness drives with
commands in rad; the vector env holds one ``Flight`` per glider (scenario, plant, start, air) and
shares its observation and end reasons. Actions in [-1, 1] become commands through
:func:`soarbench.command_box.action_to_command`, and only it.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from soarbench.atmosphere import Air, AirComponent, BellThermal, DrydenTurbulence, GedeonThermal, MeanWind
from soarbench.command_box import action_to_command, checked_action
from soarbench.command_box import command_to_action as command_to_action  # re-exported
from soarbench.flight import TORQUE_SCALE, Flight, FlightObservation, end_reasons, observation
from soarbench.model.plant import READING_NAMES, Fidelity, Plant
from soarbench.scenarios import Scenario, StartState
from soarbench.suites import Suite, load_suite

# The command box (PITCH_MIN, PITCH_MAX, ROLL_LIMIT) is the plant's (soarbench.model.plant); the flight
# loop, its observation [tau, w] (TORQUE_SCALE) and end reasons are soarbench.flight's. This module maps
# actions in [-1, 1] onto commands in rad and wraps the loop in the gymnasium interfaces.

# Episode seeds that an unseeded reset draws from np_random lie in [0, SEED_LIMIT): non-negative, as
# Scenario and DrydenTurbulence require, and within a signed 64-bit integer (numpy, SQLite INTEGER).
SEED_LIMIT = 2**63

_READING = {name: i for i, name in enumerate(READING_NAMES)}


def training_scenario() -> Scenario:
    """The paper's training flight: round thermal w_max = 8 m/s, R = 50 m at the origin [P/I];
    start (-50, -50) m [I], h0 = 100 m, V0 = 8 m/s, heading +x [P]."""
    return Scenario(name="paper-training", air=Air((BellThermal(w_max=8.0, radius=50.0),)),
                    start=StartState())




def component_updraft_range(component: AirComponent) -> tuple[float, float]:
    """Lowest and highest vertical wind (m/s) ``component`` adds anywhere, at any time; +-inf if unknown.

    A component may declare it with an ``updraft_range()`` method returning (low, high). Otherwise:
    bell thermal [0, w_max] (w_max exp(-(r/R)^2)); Gedeon [-w_max e^-2, w_max] (its minimum at
    r = sqrt(2) R); mean wind [0, 0] (horizontal); Dryden +-sum |a_i| over its vertical modes, the
    exact bound of a sum of cosines (read from its (3, 3, n) mode table; any other layout is
    unbounded until the component declares ``updraft_range``). The Allen thermal (smoothed corners,
    downdraft ring, environmental sink) has no closed form here: unbounded.
    """
    declared = getattr(component, "updraft_range", None)
    if callable(declared):
        low, high = declared()
        return float(low), float(high)
    if isinstance(component, BellThermal):
        return 0.0, float(component.w_max)
    if isinstance(component, GedeonThermal):
        return -float(component.w_max) * math.exp(-2.0), float(component.w_max)
    if isinstance(component, MeanWind):
        return 0.0, 0.0
    if isinstance(component, DrydenTurbulence):
        # the sum-of-cosines table (axis u/v/w, row amplitude/frequency/phase, mode); another layout
        # of the realisation is not guessed at: it should declare updraft_range()
        modes = getattr(component, "modes", None)
        if isinstance(modes, np.ndarray) and modes.ndim == 3 and modes.shape[:2] == (3, 3):
            bound = float(np.sum(np.abs(modes[2, 0, :])))
            return -bound, bound
    return -math.inf, math.inf


def updraft_range(air: Air) -> tuple[float, float]:
    """Bounds (m/s) of the updraft w anywhere in ``air``: the sum of its components' ranges."""
    low = high = 0.0
    for component in air.components:
        component_low, component_high = component_updraft_range(component)
        low, high = low + component_low, high + component_high
    return low, high


def observation_bounds(scenarios: Sequence[Scenario],
                       torque_scale: float = TORQUE_SCALE) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of [tau, w] over every scenario and seed in ``scenarios`` (float32, padded outward).

    w lies in the air's :func:`updraft_range` [w_lo, w_hi]; both wing tips do too, so
    |tau| = k |w_L - w_R| <= k (w_hi - w_lo). The pad (1e-6 relative + 1e-6 absolute) covers the
    rounding of k (w_L - w_R) in float64; the cast to float32 is monotonic. 0 (the observation of a
    non-finite state) always lies inside.
    """
    lows, highs = zip(*(updraft_range(s.air) for s in scenarios), strict=True)
    low, high = min(min(lows), 0.0), max(max(highs), 0.0)
    spread = abs(torque_scale) * (high - low) if math.isfinite(high - low) else math.inf

    def outward(value: float) -> float:
        if value == 0.0 or not math.isfinite(value):
            return value
        return value + math.copysign(1e-6 * abs(value) + 1e-6, value)

    return (np.array([outward(-spread), outward(low)], dtype=np.float32),
            np.array([outward(spread), outward(high)], dtype=np.float32))


def draw_seed(np_random: np.random.Generator) -> int:
    """A new episode seed in [0, SEED_LIMIT) from the environment's generator."""
    return int(np_random.integers(0, SEED_LIMIT, dtype=np.int64))


def scenarios_to_fly(scenario: Scenario | None, suite: str | Suite | None) -> tuple[Scenario, ...]:
    """The scenarios an environment samples from: ``scenario``, or every scenario of ``suite``
    (a built-in name, a suite file path or a :class:`Suite`), or the paper's training scenario."""
    if scenario is not None and suite is not None:
        raise ValueError("give scenario or suite, not both")
    if suite is not None:
        suite = suite if isinstance(suite, Suite) else load_suite(suite)
        if not len(suite):
            raise ValueError(f"suite {suite.name!r} has no scenario")
        return tuple(suite.scenarios)
    if scenario is not None and not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a soarbench Scenario, got {type(scenario).__name__}")
    return (scenario if scenario is not None else training_scenario(),)


def _parse_options(options: dict[str, Any] | None) -> Scenario | None:
    """The ``scenario`` reset option (or None); any other key is an error."""
    options = dict(options or {})
    unknown = sorted(set(options) - {"scenario"})
    if unknown:
        raise ValueError(f"reset options: unknown key(s) {', '.join(map(repr, unknown))}; allowed: 'scenario'")
    scenario = options.get("scenario")
    if scenario is not None and not isinstance(scenario, Scenario):
        raise ValueError(f"reset options['scenario'] must be a soarbench Scenario, got {type(scenario).__name__}")
    return scenario


def _check_inside(scenario: Scenario, space: spaces.Box, torque_scale: float) -> None:
    low, high = observation_bounds((scenario,), torque_scale)
    if np.any(low < space.low) or np.any(high > space.high):
        raise ValueError(
            f"reset options['scenario'] {scenario.name!r}: its observations reach [tau, w] in "
            f"[{low.tolist()}, {high.tolist()}], outside this env's observation space "
            f"[{space.low.tolist()}, {space.high.tolist()}]; build the env with that scenario (or a suite holding it)")


def _has_display() -> bool:
    """Whether a window can open: always on macOS and Windows, on other systems X11 or Wayland."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def render_flight(scenario: Scenario, track: np.ndarray, width_px: int = 640, height_px: int = 320) -> np.ndarray:
    """An RGB picture (height x width x 3, uint8) of a flight: top view and altitude against time.

    ``track`` rows are (t s, x north m, y east m, h m). The top view shows the track, the glider
    (dot), each thermal's centre (+) and radius (circle) at the track's last time
    (:func:`soarbench.harness.metrics.thermal_geometry`). Drawn on a matplotlib ``Figure`` with the Agg
    canvas, never through pyplot's global state, so it works headless and in worker processes.
    """
    from soarbench.extras import require

    require("matplotlib", "rendering the env (render_mode='rgb_array')")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    from soarbench.harness.metrics import thermal_geometry

    dpi = 80
    figure = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(figure)
    top, side = figure.subplots(1, 2)
    t, x, y, h = np.asarray(track, dtype=float).reshape(-1, 4).T
    for centre_x, centre_y, radius in thermal_geometry(scenario.air, t[-1:], h[-1:]):
        top.add_patch(Circle((centre_y[0], centre_x[0]), radius[0], fill=False, color="tab:red", linestyle="--"))
        top.plot(centre_y, centre_x, "+", color="tab:red", markersize=10)
    top.plot(y, x, "-", color="tab:blue", linewidth=1)
    top.plot(y[-1:], x[-1:], "o", color="tab:blue")
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("east y (m)")
    top.set_ylabel("north x (m)")
    top.set_title(f"{scenario.name}, t = {t[-1]:.0f} s", fontsize=9)
    side.plot(t, h, color="tab:blue")
    side.axhline(scenario.min_altitude, color="tab:gray", linestyle=":")
    side.set_xlim(0.0, scenario.horizon)
    side.set_xlabel("time (s)")
    side.set_ylabel("altitude h (m)")
    figure.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


class ThermalSoaringEnv(gym.Env):
    """Thermal soaring of an unpowered glider, with the source paper's interface.

    ## Description
    A glider (6-DOF rigid body tracking commanded attitude with a PID autopilot, or its 3-DOF
    point-mass reduction) starts near a thermal and must harvest as much energy as it can in 100 s
    (Aerospace 10(10):895, 2023) [P]. Each step holds a commanded pitch and roll for 1 s [P].

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: [pitch, roll], mapped linearly to theta_cmd in
    [PITCH_MIN, PITCH_MAX] = [-10, +10] deg and phi_cmd in [-45, 45] deg [C: the paper's ranges were lost;
    the top is a recoverable stall, see soarbench.model.plant]
    (:func:`action_to_command`). Out-of-range values are clipped; NaN/inf raise ``ValueError``.

    ## Observation Space
    ``Box(low, high, (2,), float32)`` [P], the bounds given by the air of every scenario the env can
    fly (:func:`observation_bounds`):

    | index | meaning                                         | min          | max         | unit |
    |-------|-------------------------------------------------|--------------|-------------|------|
    | 0     | tau = k (w_L - w_R), k = 100, wing-tip updrafts | -k (hi - lo) | k (hi - lo) | m/s  |
    | 1     | w, updraft at the glider                        | lo           | hi          | m/s  |

    [lo, hi] is :func:`updraft_range` of the air: the paper's training thermal gives w in [0, 8] and
    tau in [-800, 800]; Dryden turbulence adds +-sum |a_i| of its vertical modes (paper-t6: +-11 m/s,
    7.3 sigma_w). Air with a component of unknown range (the Allen thermal) leaves that bound at +-inf.
    Circling right (clockwise from above) in a thermal, the right wing points in: tau < 0 [P].

    ## Rewards
    Energy gain per unit mass over the step, Delta(g h + V^2/2) in J/kg, V the airspeed [P]; an
    episode's return is the paper's "energy gain independent of mass".

    ## Starting State
    The scenario's ``start`` (default: (-50, -50) m, h0 = 100 m, V0 = 8 m/s, theta = phi = psi = 0 [P/I]),
    deterministic. The air's seeded components (turbulence) take the episode's seed (Arguments).

    ## Episode End
    Termination [P]: h < 20 m, airspeed < 5 m/s or > 30 m/s; also a non-finite state (never silent)
    and, for the point mass only, a flight path steeper than 80 deg, where it stops being a model of
    the glider (``pointmass.MAX_FLIGHT_PATH``) [C].
    Truncation: the scenario's horizon (``scenario.steps`` 1 s steps: 100 s in the paper [P], 200 s in
    the general suite's two-thermal scenarios), with ``info["end_reason"]`` "horizon"; ``end_reason``
    names the limit of a termination. The registration has no ``max_episode_steps`` (no TimeLimit
    wrapper: ``gym.make(ENV_ID).spec.max_episode_steps`` is None), so the scenario's horizon decides the
    episode length in ``gym.make`` and ``gym.make_vec`` alike. ``gym.make(..., max_episode_steps=N)``
    still adds gymnasium's TimeLimit, which cuts an episode at N steps if that comes first (its
    ``end_reason`` stays None: the wrapper truncates, not the env).

    ## Arguments
    ``scenario`` (``Scenario``, default the paper's training scenario) or ``suite`` (a built-in suite
    name such as "paper-t2", a suite file path or a ``Suite``: each reset flies one of its scenarios,
    drawn uniformly from ``np_random``), ``fidelity`` ("sixdof" or "pointmass"), ``torque_scale``
    (k, default 100), ``render_mode`` (None, "rgb_array": a 320 x 640 x 3 uint8 picture of the top
    view and the altitude; "human": the same in a window, only where a display exists).

    Seeding follows gymnasium: ``reset(seed=s)`` seeds ``np_random`` and flies the scenario with its
    seeded air drawn from ``s`` (``scenario.with_seed(s)``, the harness's episode ``s``); a later
    ``reset()`` draws a new episode seed in [0, 2**63) from ``np_random``, so every episode has new
    turbulence and the whole sequence is reproducible from the first seed. ``flight_scenario`` is
    the scenario being flown, with its seed.
    ``reset(options={"scenario": s})`` flies ``s`` for that episode (its observations must lie in
    the observation space; any air structure); later resets go back to the env's own scenario(s).

    ## Info
    ``state`` (name -> value), ``time`` (s), ``energy`` (J/kg), ``airspeed``, ``updraft_left``,
    ``updraft_right``, ``command`` ((theta_cmd, phi_cmd) rad), ``end_reason`` (None while flying).

    ## Version History
    * v0: the registration before model v2 (soarbench 0.1.0): model v1 dynamics (a wing polar without
      its stall, a [-10, 0] deg pitch box, Dryden gusts in time, not a frozen spatial field) and a
      TimeLimit of 100 steps in the registration (a 200 s scenario ended at 100 s, ``end_reason``
      None). Revised without a new id (observations and rewards unchanged for an explicit seed): an
      unseeded ``reset()`` draws a new seed from ``np_random``; finite observation bounds; ``suite``,
      ``options={"scenario": ...}``, ``render_mode``. No longer registered:
      ``gym.make("soarbench/ThermalSoaring-v0")`` raises gymnasium's ``DeprecatedEnv`` naming v2.
    * v1 (soarbench 0.2.0): model v2 dynamics (LADAC's EasyGlider polar with its recoverable stall, the
      point mass's elevator-bounded alpha, a frozen spatial Dryden field, a [-10, +10] deg pitch box;
      ``MODEL_VERSION`` 2 in every scenario digest); the scenario's horizon ends the episode (no TimeLimit
      in the registration: ``end_reason`` "horizon"); the vector env's infos carry the single env's keys.
      No longer registered: ``gym.make("soarbench/ThermalSoaring-v1")`` raises ``DeprecatedEnv`` naming v2.
    * v2 (soarbench 0.3.0): model v3 dynamics (``MODEL_VERSION`` 3): the drag charged on the total lift
      coefficient, so lift from pitch rate and elevator pays induced drag; openKITE's pitching moment
      placed at its own lift (less up elevator in trim, a wider elevator-limited alpha range, a deeper
      stall mush at full nose-up). Observations, actions, rewards and the info keys as in v1.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 4}

    def __init__(self, scenario: Scenario | None = None, fidelity: str | Fidelity = "sixdof",
                 torque_scale: float = TORQUE_SCALE, suite: str | Suite | None = None,
                 render_mode: str | None = None) -> None:
        self.scenarios = scenarios_to_fly(scenario, suite)
        self.scenario = self.scenarios[0]
        self.fidelity = Fidelity(fidelity)
        self.torque_scale = float(torque_scale)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None, 'rgb_array' or 'human', got {render_mode!r}")
        if render_mode == "human" and not _has_display():
            raise ValueError("render_mode='human' needs a display (neither DISPLAY nor WAYLAND_DISPLAY is set); "
                             "use render_mode='rgb_array' for pictures")
        self.render_mode = render_mode
        # what this instance can render: "human" only with a display (gymnasium's checker tries each mode)
        self.metadata = {**type(self).metadata,
                         "render_modes": ["rgb_array", "human"] if _has_display() else ["rgb_array"]}
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        low, high = observation_bounds(self.scenarios, self.torque_scale)
        self.observation_space = spaces.Box(low, high, shape=(2,), dtype=np.float32)
        # the glider stands at the start until the first reset (plant, flight_scenario, render)
        self._flight = Flight(self.scenario, self.fidelity, None, self.torque_scale)
        self._track: list[tuple[float, float, float, float]] = []
        self._window: Any = None

    @property
    def plant(self) -> Plant:
        return self._flight.plant

    @property
    def flight(self) -> Flight:
        """The episode's flight loop (:class:`soarbench.flight.Flight`), commands in rad."""
        return self._flight

    @property
    def flight_scenario(self) -> Scenario:
        """The scenario being flown, with the episode's seed applied."""
        return self._flight.scenario

    @property
    def state(self) -> np.ndarray:
        """The glider's plant state now (a copy; names: ``plant.state_names``)."""
        return self._flight.state

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        scenario = _parse_options(options)
        if scenario is not None:
            _check_inside(scenario, self.observation_space, self.torque_scale)
        elif len(self.scenarios) > 1:
            scenario = self.scenarios[int(self.np_random.integers(len(self.scenarios)))]
        else:
            scenario = self.scenario
        episode_seed = int(seed) if seed is not None else draw_seed(self.np_random)
        self._flight = Flight(scenario, self.fidelity, episode_seed, self.torque_scale)
        reading = self._flight.reset()
        self._track = [_where(reading)]
        if self.render_mode == "human":
            self.render()
        return reading.paper_observation, _info(reading)

    def step(self, action: Any):
        reading = self._flight.step(action_to_command(checked_action(action, (2,))))
        if reading.end_reason != "non_finite_state":
            self._track.append(_where(reading))
        if self.render_mode == "human":
            self.render()
        return reading.paper_observation, reading.reward, reading.terminated, reading.truncated, _info(reading)

    def render(self) -> np.ndarray | None:
        """The flight so far as an RGB array ("rgb_array"), or shown in a window ("human")."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode: build the env with render_mode='rgb_array'")
            return None
        image = render_flight(self.flight_scenario, np.array(self._track or [self._position()]))
        if self.render_mode == "rgb_array":
            return image
        import matplotlib.pyplot as plt  # a window needs pyplot's GUI backend; only in "human" mode

        if self._window is None:
            plt.ion()
            figure, axes = plt.subplots(figsize=(image.shape[1] / 80, image.shape[0] / 80), dpi=80)
            axes.set_axis_off()
            self._window = (figure, axes.imshow(image))
        else:
            self._window[1].set_data(image)
        plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def close(self) -> None:
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None
        super().close()

    def _position(self) -> tuple[float, float, float, float]:
        names, state = self._flight.plant.state_names, self._flight.state
        return tuple(float(state[names.index(name)]) for name in ("t", "x", "y", "h"))  # type: ignore[return-value]


def _where(reading: FlightObservation) -> tuple[float, float, float, float]:
    """(t, x, y, h) of a reading, the track's row (the plant state's own floats)."""
    return reading.time, reading.x, reading.y, reading.altitude


def _info(reading: FlightObservation) -> dict[str, Any]:
    """The single env's ``info`` (its docstring's Info) from the flight's observation."""
    return {
        "state": dict(reading.state),
        "time": reading.time,
        "energy": reading.energy,
        "airspeed": reading.airspeed,
        "updraft_left": reading.updraft_left,
        "updraft_right": reading.updraft_right,
        "command": reading.command,
        "end_reason": reading.end_reason,
    }


class ThermalSoaringVectorEnv(VectorEnv):
    """``num_envs`` gliders of :class:`ThermalSoaringEnv`, stepped together by one mapped Function.

    Same dynamics, observation (space included), reward and episode end as the single environment
    (the same Plant Function, mapped over columns). Autoreset is NEXT_STEP (gymnasium's default):
    the step after an episode ends resets that glider, ignores its action and returns reward 0.

    Seeding: ``reset(seed=s)`` seeds ``np_random`` and glider i with s + i; ``reset(seed=[s0, s1, ...])``
    seeds glider i with s_i (and ``np_random`` from the whole list); an unseeded reset and every
    autoreset draw the glider's new episode seed from ``np_random``. With ``suite=...`` each glider's
    scenario is drawn from ``np_random`` at every (auto)reset; ``reset(options={"scenario": s})``
    flies ``s`` on every glider until its next autoreset. All scenarios must share one air structure
    and airframe (one compiled Function serves all gliders). Each glider truncates at its scenario's
    horizon; ``max_episode_steps`` (``gym.make_vec(..., max_episode_steps=N)``; the registration sets
    none) truncates sooner, like gymnasium's ``TimeLimit``, with ``end_reason`` "horizon".

    Infos (reset and step): the single env's keys, each an array over gliders with a boolean ``_key``
    mask, gymnasium's vector convention (:meth:`_infos`).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, scenario: Scenario | None = None,
                 fidelity: str | Fidelity = "sixdof", torque_scale: float = TORQUE_SCALE,
                 suite: str | Suite | None = None, max_episode_steps: int | None = None) -> None:
        self.num_envs = int(num_envs)
        self.scenarios = scenarios_to_fly(scenario, suite)
        self.scenario = self.scenarios[0]
        for other in self.scenarios[1:]:
            self._check_same_plant(other, "suite scenario")
        self.fidelity = Fidelity(fidelity)
        self.torque_scale = float(torque_scale)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        low, high = observation_bounds(self.scenarios, self.torque_scale)
        self.single_observation_space = spaces.Box(low, high, shape=(2,), dtype=np.float32)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        # one Flight per glider holds its scenario, plant and air; the gliders step together, mapped
        self._flights = [Flight(self.scenario, self.fidelity, None, self.torque_scale) for _ in range(self.num_envs)]
        self._plant = self._flights[0].plant
        self._states = np.column_stack([f.state for f in self._flights])
        self._air = np.column_stack([f.air_params for f in self._flights]) if self._plant.n_air else \
            np.zeros((0, self.num_envs))
        self._steps = np.zeros(self.num_envs, dtype=int)
        self._energy = np.zeros(self.num_envs)
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._step_fn = self._plant.batch_step(self.num_envs, buffered=True)
        self._read_fn = self._plant.batch_readings(self.num_envs, buffered=True)

    def _check_same_plant(self, scenario: Scenario, what: str) -> None:
        if (scenario.air.structure(), scenario.airframe) != (self.scenario.air.structure(), self.scenario.airframe):
            raise ValueError(
                f"{what} {scenario.name!r}: the vector env maps one compiled Function over its gliders, so every "
                f"scenario needs the air structure {self.scenario.air.structure()} and the airframe of "
                f"{self.scenario.name!r}; got {scenario.air.structure()}")

    def _reset_glider(self, i: int, seed: int | None, scenario: Scenario | None = None) -> None:
        if scenario is None:
            scenario = self.scenarios[int(self.np_random.integers(len(self.scenarios)))] \
                if len(self.scenarios) > 1 else self.scenario
        episode_seed = int(seed) if seed is not None else draw_seed(self.np_random)
        self._flights[i] = Flight(scenario, self.fidelity, episode_seed, self.torque_scale)
        self._states[:, i] = self._flights[i].state
        if self._plant.n_air:
            self._air[:, i] = self._flights[i].air_params
        self._steps[i] = 0

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        scenario = _parse_options(options)
        if scenario is not None:
            self._check_same_plant(scenario, "reset options['scenario']")
            _check_inside(scenario, self.single_observation_space, self.torque_scale)
        if seed is None or isinstance(seed, (int, np.integer)):
            super().reset(seed=None if seed is None else int(seed))
            seeds: list[int | None] = [None] * self.num_envs if seed is None else \
                [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = [None if s is None else int(s) for s in seed]
            if len(seeds) != self.num_envs:
                raise ValueError(f"reset(seed=[...]) needs one seed per glider ({self.num_envs}), got {len(seeds)}")
            if all(s is not None for s in seeds):
                self._np_random = np.random.default_rng(seeds)
                self._np_random_seed = None
        for i, s in enumerate(seeds):
            self._reset_glider(i, s, scenario)
        readings = self._read()
        self._energy = readings[_READING["energy"]].copy()
        self._needs_reset[:] = False
        no_command = np.full((2, self.num_envs), np.nan)  # as the single env's reset: nothing flown yet
        return self._observe(readings).T.copy(), self._infos(readings, no_command, [None] * self.num_envs)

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
        reasons = self._end_reasons(readings)
        terminated = np.array([r is not None for r in reasons]) & ~resetting
        horizons = np.array([f.scenario.steps for f in self._flights])
        if self.max_episode_steps is not None:
            horizons = np.minimum(horizons, self.max_episode_steps)
        truncated = ~terminated & ~resetting & (self._steps >= horizons)
        observations = self._observe(readings)
        bad = np.array([r == "non_finite_state" for r in reasons]) & terminated
        observations[:, bad] = 0.0
        rewards = np.where(bad, 0.0, rewards)
        self._needs_reset = terminated | truncated
        end_reason = ["horizon" if truncated[i] else (reasons[i] if terminated[i] else None)
                      for i in range(self.num_envs)]
        # an autoreset glider reports its reset, as SyncVectorEnv's NEXT_STEP autoreset does
        flown = np.where(resetting[None, :], np.nan, commands)
        infos = self._infos(readings, flown, end_reason)
        return observations.T.copy(), rewards.astype(np.float64), terminated, truncated, infos

    def _infos(self, readings: np.ndarray, commands: np.ndarray, end_reason: list[str | None]) -> dict[str, Any]:
        """The single env's info keys for every glider, in gymnasium's vector convention
        (``VectorEnv._add_info``, what ``SyncVectorEnv`` builds): each key an array over gliders beside a
        boolean ``_key`` mask (all True: every glider has every key); ``state`` a dict name -> array,
        masked alike; ``command`` (num_envs, 2) rad, NaN where a glider was (auto)reset."""

        def masked(values: dict[str, Any]) -> dict[str, Any]:
            infos: dict[str, Any] = {}
            for key, value in values.items():
                infos[key], infos[f"_{key}"] = value, np.ones(self.num_envs, dtype=bool)
            return infos

        state = masked({name: self._states[j].copy() for j, name in enumerate(self._plant.state_names)})
        return masked({
            "state": state,
            "time": state["t"].copy(),
            "energy": readings[_READING["energy"]].copy(),
            "airspeed": readings[_READING["airspeed"]].copy(),
            "updraft_left": readings[_READING["updraft_left"]].copy(),
            "updraft_right": readings[_READING["updraft_right"]].copy(),
            "command": commands.T.copy(),
            "end_reason": np.array(end_reason, dtype=object),
        })

    def _end_reasons(self, readings: np.ndarray) -> list[str | None]:
        """end_reasons per glider, with each glider's scenario limits (one call when they agree)."""
        limits = [(f.scenario.min_altitude, f.scenario.min_airspeed, f.scenario.max_airspeed) for f in self._flights]
        if len(set(limits)) == 1:
            return end_reasons(self._flights[0].scenario, self._plant, self._states, readings)
        return [end_reasons(f.scenario, self._plant, self._states[:, i:i + 1], readings[:, i:i + 1])[0]
                for i, f in enumerate(self._flights)]

    def _read(self) -> np.ndarray:
        return np.asarray(self._read_fn(self._states, self._air), dtype=float)

    def _observe(self, readings: np.ndarray) -> np.ndarray:
        return observation(readings, self.torque_scale)

    @property
    def states(self) -> np.ndarray:
        """The gliders' states (columns), read-only copy."""
        return self._states.copy()

    @property
    def flight_scenarios(self) -> tuple[Scenario, ...]:
        """The scenario each glider is flying, with its episode's seed applied."""
        return tuple(f.scenario for f in self._flights)

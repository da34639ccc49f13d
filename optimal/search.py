"""Global searches over the interface's 1 s commands, flown through the batched plant: rivals of the references.

A reference is only worth shipping when searches it did not use fail to beat it (DESIGN.md, "What a
reference is"). The interface references come from IPOPT multi-start, so this module searches otherwise:

* ``segments``: K piecewise-constant (theta_cmd, phi_cmd) segments over the horizon, 2K parameters in
  the command box (``soarbench.flight.COMMAND_LOW/HIGH``) [C];
* ``ramps``: the same K segments' knots joined by straight lines (the command interpolated linearly between
  K + 1 knots at equal spacing over the horizon), 2(K + 1) parameters [C]: a family the solver's own
  global search (:data:`soarbench.optimal.references.SEARCH_FAMILIES`) does not fly, kept for the attack;
* ``orbit``: a 7-parameter orbit-following law about a thermal's centre: the circular vector field of
  Nelson et al. 2007 (IEEE Trans. Robotics 23(3), "Vector field path following for miniature air
  vehicles"), heading chi_d = gamma + d (pi/2 + atan(k (r - r0) / r0)) with gamma the bearing of the
  glider from the centre, bank = d atan(s V^2 / (g r0)) + k_psi wrap(chi_d - psi), pitch blended from
  theta_out (far) to theta_in (on the orbit) [C]. Privileged, as the references are: it reads the
  centre from the :class:`~soarbench.atmosphere.Thermal` API (:func:`soarbench.harness.metrics.thermal_geometry`);

each tuned by differential evolution (``scipy.optimize.differential_evolution``, ``vectorized=True``:
one generation is ONE batch of gliders, ``Plant.batch_step``), seeded, then polished on the best
flight's command sequence: finite-difference projected ascent (deterministic air only: through
turbulence a 1e-9 rad change moves a 100 s flight by 13-44 J/kg, ``soarbench.optimal.shipped``, so a difference
quotient there is noise) and a batched window search (one batch per sweep: every window of L commands
nudged up or down in pitch or roll).

Every glider is scored as the report scores an episode
(:func:`soarbench.report.analysis.scored_energy_gain`): the raw energy gain for a flight that reaches
the horizon; for one ended at a limit
(:func:`soarbench.flight.end_reasons`: non-finite, h < min_altitude, airspeed out of its range), the
raw gain at that step less the still-air minimum-sink charge for the seconds not flown, at most the
survival floor, so any survivor outranks it and the search still sees which crash was nearer to
surviving [C]. A non-finite flight is charged from its last finite step. Only a flight that survives
can beat a reference.

The best flight is flown again by :func:`soarbench.optimal.interface.fly_commands` from its 1 s command sequence
(what the harness replays through ``soarbench.optimal.references.ReplayCommands``); the value reported is that
flight's, and it must agree with the batch to ``CONFIRM_TOLERANCE`` (``FAST_CONFIRM_TOLERANCE`` where the
batch flies the fast vector lanes: air without turbulence).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from soarbench.flight import COMMAND_HIGH, COMMAND_LOW, Flight, end_reasons
from soarbench.harness.metrics import thermal_geometry
from soarbench.harness.records import EpisodeRecord, Status
from soarbench.model.airframe import GRAVITY
from soarbench.model.plant import READING_NAMES, Fidelity
from soarbench.report import analysis
from soarbench.scenarios import Scenario

FAMILIES = ("segments", "orbit", "ramps")
# Through turbulence the batch flies Plant.batch_step's exact lanes, native_step's bits: the batch and
# fly_commands agree bit for bit, and 1e-9 J/kg is the agreement asked of a confirmed flight. In air without
# turbulence it flies the fast lanes (libmvec, ~3x faster: soarbench.model.vectorised), which part from
# native_step by a few ulp a sub-step: measured up to 3.3e-9 J/kg over a 300 s 6-DOF flight in a thermal,
# so there the agreement asked is the shipped references' own replay tolerance, 1e-6 J/kg. (Through
# turbulence the fast lanes part by 17 J/kg over 200 s: the flight is chaotic.) The value reported is
# always fly_commands' flight, the harness's.
CONFIRM_TOLERANCE = 1e-9
FAST_CONFIRM_TOLERANCE = 1e-6
FD_STEP = 1e-4  # rad: the finite-difference step of the polish (commands are O(0.1-1) rad)
# Fractions of a search's flights spent on differential evolution, finite differences, window search [C]
DE_SHARE, FD_SHARE = 0.6, 0.3
SEGMENTS = 10  # default K: 10 s segments over 100 s, as the reviewer's search [C]
POPULATION = 40  # default gliders per DE generation (one batch) [C]

_AIRSPEED = READING_NAMES.index("airspeed")
_ENERGY = READING_NAMES.index("energy")
_YAW = READING_NAMES.index("yaw")

# The orbit law's parameters and their bounds [C]: wide enough to hold every paper thermal's circling
# (R = 50 m cores, 45 deg bank at 8-12 m/s turns at ~7-15 m radius).
ORBIT_PARAMETERS = ("radius_m", "field_gain", "heading_gain", "feedforward_scale", "pitch_in_rad",
                    "pitch_out_rad", "direction")
ORBIT_BOUNDS = ((3.0, 80.0), (0.2, 6.0), (0.2, 4.0), (0.0, 1.5), (COMMAND_LOW[0], COMMAND_HIGH[0]),
                (COMMAND_LOW[0], COMMAND_HIGH[0]), (-1.0, 1.0))
ORBIT_BLEND_M = 10.0  # m: width of the pitch blend from pitch_out to pitch_in about r0


@dataclass(frozen=True)
class Batch:
    """Flights of one batch: scored and raw energy gains (J/kg), whether each survived, its commands."""

    scored: np.ndarray  # (n,)
    raw: np.ndarray  # (n,) raw gain at the end step (the last finite one for a non-finite flight)
    survived: np.ndarray  # (n,) bool
    end_step: np.ndarray  # (n,) int: the step (1 s) the flight ended at, or the horizon
    commands: np.ndarray  # (n, 2, steps), rad, clipped to the box as flown


@dataclass(frozen=True)
class SearchResult:
    """One search: its best flight (confirmed by :func:`soarbench.optimal.interface.fly_commands`) and its cost."""

    scenario_name: str
    scenario_digest: str
    air_seed: int | None  # the turbulence seed (None: deterministic air)
    family: str
    settings: dict[str, Any]
    seed: int
    energy_gain_J_per_kg: float  # the confirmed flight's scored gain (raw gain if it survived)
    survived: bool
    commands: np.ndarray = field(repr=False)  # (2, steps) rad, re-flyable by fly_commands / ReplayCommands
    flights: int = 0
    wall_s: float = 0.0
    cpu_s: float = 0.0
    stages: tuple[tuple[str, int, float], ...] = ()  # (stage, flights, best scored gain after it)
    parameters: tuple[float, ...] = ()  # the best DE parameters of the family (before the polish)

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["commands"] = [[float(a), float(b)] for a, b in self.commands.T]
        data["stages"] = [list(s) for s in self.stages]
        data["parameters"] = list(self.parameters)
        return data


class BatchFlyer:
    """Many gliders of one scenario flown at once through ``Plant.batch_step`` (columns = gliders).

    The start state, the air's numbers and the plant are :class:`soarbench.flight.Flight`'s, the end
    reasons :func:`soarbench.flight.end_reasons`; only the loop over columns is here. ``flights`` counts
    every glider flown.
    """

    def __init__(self, scenario: Scenario, fast: bool | None = None) -> None:
        """``fast``: fly the fast vector lanes (``Plant.batch_step(n, fast=True)``); None: where the air has no
        turbulence (``not scenario.seeded``), whose flights the fast lanes fly to within 1e-8 J/kg."""
        flight = Flight(scenario, Fidelity.SIXDOF)
        self.fast = (not scenario.seeded) if fast is None else bool(fast)
        self.scenario, self.plant = flight.scenario, flight.plant
        self.start, self.air = flight.start_state(), flight.air_params
        self.steps = self.scenario.steps
        self.flights = 0
        start = np.asarray(self.plant.native_readings(self.start, self.air), dtype=float).ravel()
        self.start_energy = float(start[_ENERGY])
        self._record = EpisodeRecord(
            suite="", scenario_name=self.scenario.name, scenario_digest=self.scenario.digest(),
            scenario=self.scenario.to_dict(), controller="search", controller_version="", privileged=True,
            seed=0, fidelity=Fidelity.SIXDOF.value, status=Status.TERMINATED, end_reason=None, message=None,
            metrics={}, trajectory={})

    @property
    def confirm_tolerance(self) -> float:
        """J/kg a confirmed flight may part from its batch flight by: the fast lanes' or the exact ones'."""
        return FAST_CONFIRM_TOLERANCE if self.fast else CONFIRM_TOLERANCE

    def scored(self, raw: float, end_step: int, survived: bool) -> float:
        """The report's scored gain (:func:`soarbench.report.analysis.scored_energy_gain`) of one flight."""
        if survived:
            return raw
        record = dataclasses.replace(self._record, metrics={analysis.ENERGY: raw, "duration_s": float(end_step)})
        return analysis.scored_energy_gain(record)

    def fly(self, policy: Callable[[int, np.ndarray, np.ndarray], np.ndarray], n: int) -> Batch:
        """Fly ``n`` gliders, ``policy(k, states, readings) -> commands (2, n)`` choosing step k's command."""
        step = self.plant.batch_step(n, fast=self.fast, buffered=True)
        read = self.plant.batch_readings(n, buffered=True)
        air = np.tile(self.air[:, None], (1, n))
        states = np.tile(self.start[:, None], (1, n))
        readings = np.asarray(read(states, air), dtype=float)
        flown = np.zeros((n, 2, self.steps))
        alive = np.ones(n, dtype=bool)
        last_energy = np.full(n, self.start_energy)
        end_step = np.full(n, self.steps)
        for k in range(self.steps):
            commands = np.asarray(policy(k, states, readings), dtype=float).reshape(2, n)
            commands = np.where(np.isfinite(commands), commands, 0.0)  # a dead glider's law may read NaN
            commands = np.clip(commands, COMMAND_LOW[:, None], COMMAND_HIGH[:, None])
            flown[:, :, k] = commands.T
            states = np.asarray(step(states, commands, air), dtype=float)
            readings = np.asarray(read(states, air), dtype=float)
            reasons = end_reasons(self.scenario, self.plant, states, readings)
            for i in np.flatnonzero(alive):
                if reasons[i] is None:
                    continue
                alive[i] = False
                if reasons[i] == "non_finite_state":  # charged from its last finite step (module docstring)
                    end_step[i] = k
                else:
                    end_step[i] = k + 1
                    last_energy[i] = readings[_ENERGY, i]
            last_energy[alive] = readings[_ENERGY, alive]
        self.flights += n
        raw = last_energy - self.start_energy
        scored = np.array([self.scored(float(raw[i]), int(end_step[i]), bool(alive[i])) for i in range(n)])
        return Batch(scored, raw, alive.copy(), end_step, flown)

    def fly_sequences(self, sequences: np.ndarray) -> Batch:
        """Fly open-loop command sequences (n, 2, steps)."""
        sequences = np.asarray(sequences, dtype=float)
        return self.fly(lambda k, states, readings: sequences[:, :, k].T, sequences.shape[0])


# ----------------------------------------------------------------------------- families


def segment_commands(parameters: np.ndarray, segments: int, steps: int) -> np.ndarray:
    """(n, 2, steps) commands from (2K, n) parameters [pitch_1..K, roll_1..K]: segment j holds steps
    floor(j steps / K) .. floor((j+1) steps / K) - 1."""
    parameters = np.asarray(parameters, dtype=float).reshape(2 * segments, -1)
    which = (np.arange(steps) * segments) // steps
    pitch, roll = parameters[:segments][which], parameters[segments:][which]  # (steps, n)
    return np.stack([pitch.T, roll.T], axis=1)


def ramp_commands(parameters: np.ndarray, knots: int, steps: int) -> np.ndarray:
    """(n, 2, steps) commands from (2 knots, n) parameters [pitch_1..knots, roll_1..knots]: step k's command
    interpolated linearly between the knots at equal spacing, the first at step 0 and the last at ``steps - 1``."""
    parameters = np.asarray(parameters, dtype=float).reshape(2 * knots, -1)
    where = np.arange(steps) * (knots - 1) / max(steps - 1, 1)
    left = np.minimum(np.floor(where).astype(int), knots - 2) if knots > 1 else np.zeros(steps, dtype=int)
    frac = (where - left)[:, None] if knots > 1 else np.zeros((steps, 1))
    right = np.minimum(left + 1, knots - 1)

    def line(values: np.ndarray) -> np.ndarray:  # (knots, n) -> (steps, n)
        return values[left] * (1.0 - frac) + values[right] * frac

    pitch, roll = line(parameters[:knots]), line(parameters[knots:])
    return np.stack([pitch.T, roll.T], axis=1)


def segment_bounds(segments: int) -> list[tuple[float, float]]:
    return [(COMMAND_LOW[0], COMMAND_HIGH[0])] * segments + [(COMMAND_LOW[1], COMMAND_HIGH[1])] * segments


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def orbit_policy(flyer: BatchFlyer, parameters: np.ndarray, thermal: int = 0):
    """The orbit law of ``parameters`` (7, n) (:data:`ORBIT_PARAMETERS`) about thermal ``thermal``'s centre."""
    radius, field_gain, heading_gain, feedforward, pitch_in, pitch_out, direction = (
        np.asarray(parameters, dtype=float).reshape(len(ORBIT_PARAMETERS), -1))
    turn = np.where(direction >= 0.0, 1.0, -1.0)  # +1: clockwise seen from above (heading increasing)
    plant, air = flyer.plant, flyer.scenario.air
    ix, iy, ih, it = (plant.index(name) for name in ("x", "y", "h", "t"))

    def policy(k: int, states: np.ndarray, readings: np.ndarray) -> np.ndarray:
        centre_x, centre_y, _ = thermal_geometry(air, states[it], states[ih])[thermal]
        north, east = states[ix] - centre_x, states[iy] - centre_y
        distance = np.hypot(north, east)
        bearing = np.arctan2(east, north)
        wanted = bearing + turn * (np.pi / 2 + np.arctan(field_gain * (distance - radius) / radius))
        airspeed = readings[_AIRSPEED]
        bank = turn * np.arctan(feedforward * airspeed**2 / (GRAVITY * radius))
        bank = bank + heading_gain * _wrap(wanted - readings[_YAW])
        blend = 1.0 / (1.0 + np.exp(-(distance - radius) / ORBIT_BLEND_M))  # 0 inside, 1 far outside
        pitch = pitch_in + (pitch_out - pitch_in) * blend
        return np.stack([pitch, bank])

    return policy


def has_thermal(scenario: Scenario) -> bool:
    return bool(thermal_geometry(scenario.air, np.zeros(1), np.zeros(1)))


def search_runs(scenario: Scenario, families: Sequence[str]) -> list[tuple[str, int]]:
    """(family, thermal index) searches for ``scenario``: the orbit law about each thermal, where there is one."""
    runs = []
    for family in families:
        if family == "orbit":
            count = len(thermal_geometry(scenario.air, [0.0], [0.0])) if has_thermal(scenario) else 0
            runs += [("orbit", i) for i in range(count)]
        else:
            runs.append((family, 0))
    return runs


# ----------------------------------------------------------------------------- search


def _differential_evolution(evaluate: Callable[[np.ndarray], Batch], bounds: Sequence[tuple[float, float]],
                            flights: int, population: int, seed: int) -> tuple[np.ndarray, Batch, int]:
    """scipy's DE, one batch per generation; the best parameters, their batch row and flights flown."""
    from scipy.optimize import differential_evolution

    dims = len(bounds)
    multiplier = max(1, math.ceil(population / dims))  # scipy's popsize is per parameter
    per_generation = multiplier * dims
    generations = max(0, flights // per_generation - 1)
    best: dict[str, Any] = {"score": -math.inf}
    flown = 0

    def objective(x: np.ndarray) -> np.ndarray:
        nonlocal flown
        x = np.asarray(x, dtype=float)
        x = x[:, None] if x.ndim == 1 else x  # (parameters, gliders)
        batch = evaluate(x)
        flown += x.shape[1]
        i = int(np.argmax(batch.scored))
        if batch.scored[i] > best["score"]:
            best.update(score=float(batch.scored[i]), x=x[:, i].copy(),
                        row=Batch(batch.scored[i:i + 1], batch.raw[i:i + 1], batch.survived[i:i + 1],
                                  batch.end_step[i:i + 1], batch.commands[i:i + 1]))
        return -batch.scored

    differential_evolution(objective, bounds, maxiter=generations, popsize=multiplier, tol=0.0, atol=0.0,
                           mutation=(0.5, 1.0), recombination=0.7, init="latinhypercube", polish=False,
                           vectorized=True, updating="deferred", rng=np.random.default_rng(seed))
    return best["x"], best["row"], flown


def _fd_ascent(flyer: BatchFlyer, commands: np.ndarray, score: float, flights: int) -> tuple[np.ndarray, float, int]:
    """Projected finite-difference ascent on the (2, steps) commands: per iteration one batch of 2N + 1
    gradient flights and one of line-search flights (the step's largest change 1e-3 .. 0.1 rad)."""
    n = commands.size
    lengths = np.array([1e-3, 3e-3, 1e-2, 3e-2, 0.1])
    per_iteration = n + len(lengths)
    flown = 0
    low, high = COMMAND_LOW[:, None], COMMAND_HIGH[:, None]
    while flown + per_iteration <= flights:
        # one-sided where the box is near: a step that the clip would shorten measures the wrong slope
        sign = np.where(commands + FD_STEP <= high, 1.0, -1.0)
        probes = np.repeat(commands[None], n, axis=0)
        flat = probes.reshape(n, -1)
        flat[np.arange(n), np.arange(n)] += (sign * FD_STEP).ravel()
        batch = flyer.fly_sequences(probes)
        flown += n
        if not np.all(batch.survived):  # the gradient of a flight at a limit is the charge's, not the physics'
            break
        gradient = ((batch.scored - score) / (sign.ravel() * FD_STEP)).reshape(commands.shape)
        # ascent only along directions the box allows
        gradient = np.where(((commands <= low) & (gradient < 0)) | ((commands >= high) & (gradient > 0)),
                            0.0, gradient)
        largest = float(np.max(np.abs(gradient)))
        if largest == 0.0:
            break
        trials = np.clip(commands[None] + lengths[:, None, None] * gradient[None] / largest, low, high)
        batch = flyer.fly_sequences(trials)
        flown += len(lengths)
        i = int(np.argmax(batch.scored))
        if batch.scored[i] <= score:
            lengths = lengths / 10.0
            if lengths[-1] < 1e-7:
                break
            continue
        commands, score = trials[i], float(batch.scored[i])
    return commands, score, flown


def _window_search(flyer: BatchFlyer, commands: np.ndarray, score: float,
                   flights: int) -> tuple[np.ndarray, float, int]:
    """Batched pattern search: every window of L commands nudged by +-delta in pitch or roll is one glider
    of one batch; the best improvement is kept; with none, L then delta shrink."""
    steps = commands.shape[1]
    flown = 0
    width, delta = max(1, steps // 10), np.array([0.04, 0.1])  # rad (pitch, roll) [C]
    low, high = COMMAND_LOW[:, None], COMMAND_HIGH[:, None]
    while True:
        starts = range(0, steps, max(1, width // 2))  # windows overlap by half
        trials = []
        for start in starts:
            for channel in (0, 1):
                for sign in (1.0, -1.0):
                    trial = commands.copy()
                    trial[channel, start:start + width] += sign * delta[channel]
                    trials.append(np.clip(trial, low, high))
        if flown + len(trials) > flights:
            break
        batch = flyer.fly_sequences(np.array(trials))
        flown += len(trials)
        i = int(np.argmax(batch.scored))
        if batch.scored[i] > score:
            commands, score = trials[i], float(batch.scored[i])
            continue
        if width > 1:
            width = max(1, width // 2)
        else:
            delta = delta / 2.0
            if delta[0] < 1e-4:
                break
    return commands, score, flown


def confirm(flyer: BatchFlyer, commands: np.ndarray, batch_raw: float, end_step: int,
            survived: bool) -> tuple[float, bool]:
    """The flight of ``commands`` flown again by :func:`soarbench.optimal.interface.fly_commands`: (scored gain,
    survived); a disagreement with the batch beyond its ``confirm_tolerance`` raises ``RuntimeError``."""
    from soarbench.optimal.interface import fly_commands

    gain, inside, trajectory = fly_commands(flyer.plant, flyer.scenario, commands)
    energy = trajectory.array("energy")
    raw = gain if inside else float(energy[end_step] - energy[0])
    if inside != survived or not abs(raw - batch_raw) <= flyer.confirm_tolerance:
        raise RuntimeError(f"search of {flyer.scenario.name}: the batch flew {batch_raw!r} J/kg"
                           f" (survived {survived}), fly_commands {raw!r} (survived {inside})")
    return flyer.scored(raw, end_step, inside), inside


def search(scenario: Scenario, family: str, budget: int, seed: int = 0, *, segments: int = SEGMENTS,
           population: int = POPULATION, thermal: int = 0, air_seed: int | None = None,
           polish: bool = True) -> SearchResult:
    """One search of ``family`` on ``scenario`` (its turbulence drawn from ``air_seed`` when given), ``budget``
    flights in all (module docstring); the result's energy is the confirmed flight's. ``polish=False``:
    differential evolution spends the whole budget and nothing polishes its best (the solver's global
    search, whose best IPOPT then polishes: :func:`soarbench.optimal.references.global_search`).

    Raises ``ValueError`` for an unknown family, a budget too small for one DE generation and the polish,
    or an orbit search on air without a thermal.
    """
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {', '.join(FAMILIES)}, got {family!r}")
    flight_scenario = scenario.with_seed(int(air_seed)) if air_seed is not None else scenario
    if family == "orbit" and not has_thermal(flight_scenario):
        raise ValueError(f"family orbit needs a thermal; {scenario.name} has none")
    wall, cpu = time.perf_counter(), time.process_time()
    flyer = BatchFlyer(flight_scenario)
    steps = flyer.steps
    from soarbench.optimal.interface import is_clairvoyant

    turbulent = is_clairvoyant(flight_scenario)
    if family == "segments":
        segments = max(1, min(int(segments), steps))
        bounds = segment_bounds(segments)
        settings = {"segments": segments}

        def evaluate(x: np.ndarray) -> Batch:
            return flyer.fly_sequences(segment_commands(x, segments, steps))
    elif family == "ramps":
        segments = max(1, min(int(segments), steps))
        bounds = segment_bounds(segments + 1)
        settings = {"segments": segments, "knots": segments + 1}

        def evaluate(x: np.ndarray) -> Batch:
            return flyer.fly_sequences(ramp_commands(x, segments + 1, steps))
    else:
        bounds = list(ORBIT_BOUNDS)
        settings = {"thermal": int(thermal), "parameters": list(ORBIT_PARAMETERS)}

        def evaluate(x: np.ndarray) -> Batch:
            return flyer.fly(orbit_policy(flyer, x, thermal), x.shape[1])

    de_share = DE_SHARE if polish else 1.0
    de_flights = int(budget * de_share)
    fd_flights = 0 if turbulent or not polish else int(budget * FD_SHARE)
    window_flights = int(budget) - de_flights - fd_flights
    if de_flights < 2 * max(population, len(bounds)):
        raise ValueError(f"budget must be at least {math.ceil(2 * max(population, len(bounds)) / de_share)}"
                         f" flights for {family} (two DE generations of {max(population, len(bounds))}), got {budget}")
    polished = "none" if not polish else "window" if turbulent else "finite-difference, window"
    settings.update(population=int(population), budget=int(budget), de_flights=de_flights, fd_flights=fd_flights,
                    window_flights=window_flights, polish=polished)
    parameters, row, flown = _differential_evolution(evaluate, bounds, de_flights, population, seed)
    stages = [("differential-evolution", flown, float(row.scored[0]))]
    commands, score = row.commands[0], float(row.scored[0])
    if fd_flights and row.survived[0]:
        commands, score, used = _fd_ascent(flyer, commands, score, fd_flights)
        stages.append(("finite-difference", used, score))
    if window_flights:
        commands, score, used = _window_search(flyer, commands, score, window_flights)
        stages.append(("window", used, score))
    final = flyer.fly_sequences(commands[None])  # the polished flight's end step and raw gain
    energy, survived = confirm(flyer, commands, float(final.raw[0]), int(final.end_step[0]), bool(final.survived[0]))
    return SearchResult(
        scenario_name=scenario.name, scenario_digest=scenario.digest(), air_seed=air_seed, family=family,
        settings=settings, seed=int(seed), energy_gain_J_per_kg=energy, survived=survived, commands=commands,
        flights=flyer.flights, wall_s=time.perf_counter() - wall, cpu_s=time.process_time() - cpu,
        stages=tuple(stages), parameters=tuple(float(p) for p in parameters))

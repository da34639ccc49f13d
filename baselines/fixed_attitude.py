"""Fixed-attitude controllers: constant commanded pitch and roll, untuned and tuned.

The paper's third agent [P] holds a constant (theta, phi) "chosen to harvest the most energy in the
scenario without further commands". soarbench registers it three ways:

* ``fixed-attitude``: untuned defaults [C] (theta = 0 deg, phi = 30 deg right). On model v1, 0 deg was
  the top of the pitch range and held the wings-level minimum-sink glide. On model v2 (pitch box
  [-10, +10] deg) it is the level attitude: wings level it holds 7.87 m/s, 1.07 times the slowest
  steady glide (sink 0.66 m/s; the minimum, 0.61 m/s, is at +1.4 deg). In the 30 deg bank the 6-DOF
  flies it steadily (still-air sink 0.82 m/s), while the 3-DOF point mass, whose turn trims slower,
  stalls (sink 3.7 m/s; the steady 30 deg turn at 1.1 times the stall speed is -1.85 deg): untuned
  means untuned, and the difference is the plants' (both kept as they are);
* ``fixed-attitude-tuned``: the pair optimised for each scenario (and turbulence seed) by
  :func:`tune_fixed_attitude` before the flight, as the paper does [P]. Tuning flies the scenario's own
  air in simulation, so it is marked privileged. A scenario and its mirror image (paper-t2's starts
  (+50, +50) and (+50, -50) m) are tuned once, the image taking the pair with the roll negated
  (:func:`tuned_attitude`); scenarios of one digest are tuned once;
* ``fixed-attitude-trained``: the pair optimised once on the training scenario
  (:func:`soarbench.env.training_scenario`) and then flown everywhere [C], as a learned agent is.

``wings-level`` (theta = 0, phi = 0) is the fixed trivial reference E_ref of the normalised score
(model v2, the paper's training flight: -381 J/kg 6-DOF, -347 J/kg 3-DOF; v1: -52 / -28).

The tuner [C]: every pair of a grid over the whole action box (pitch -10...+10 deg in 2 deg steps,
roll -45...45 deg in 7.5 deg steps, symmetric about 0 to the bit: :func:`attitude_grid`) is flown in
the 6-DOF plant as one batch (:func:`fly_fixed_attitudes`), then a pattern search around the best pair
halves the step three times (8 flights a round, one batch each). The objective is the episode's energy
gain Delta E / m (J/kg), the environment's return; ties go to the pair met first. On model v2
the training scenario's pair is theta = +1.75 deg, phi = 9.4 deg (2411 J/kg, 167 flights): just past
the end of the steady glides (+1.45 deg), where the 6-DOF cycles through stall and recovery.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from soarbench.controllers import Observation
from soarbench.env import training_scenario
from soarbench.flight import COMMAND_HIGH, COMMAND_LOW, Flight, end_reasons
from soarbench.model.plant import PITCH_MAX, PITCH_MIN, READING_NAMES, ROLL_LIMIT
from soarbench.scenarios import Scenario

PITCH_STEP = math.radians(2.0)
ROLL_STEP = math.radians(7.5)
REFINEMENTS = 3  # pattern-search rounds, each halving the step
_ENERGY = READING_NAMES.index("energy")


class FixedAttitude:
    """Hold (pitch_cmd, roll_cmd) in rad for the whole flight."""

    name = "fixed-attitude"
    version = "1"

    def __init__(self, pitch: float = 0.0, roll: float = math.radians(30.0)) -> None:
        self.pitch, self.roll = float(pitch), float(roll)

    def reset(self, scenario: Scenario, seed: int) -> None:
        pass  # nothing to forget: the commands are constant

    def act(self, observation: Observation) -> tuple[float, float]:
        return self.pitch, self.roll


class WingsLevel(FixedAttitude):
    """Wings level at theta = 0: the trivial reference glide E_ref (module docstring)."""

    name = "wings-level"
    version = "1"

    def __init__(self) -> None:
        super().__init__(pitch=0.0, roll=0.0)


@dataclass(frozen=True)
class TunedAttitude:
    """The best constant pair found: pitch and roll (rad), its energy gain (J/kg), flights tried.

    ``evaluations`` counts the tuning's trial flights (for a pair taken from the mirror image: the image's
    tuning, the check flight aside).
    """

    pitch: float
    roll: float
    energy_gain: float
    evaluations: int

    def mirrored(self) -> TunedAttitude:
        """The same pair with the roll's sign flipped (a roll of 0 stays +0.0): the pair of the mirror image."""
        return TunedAttitude(self.pitch, -self.roll + 0.0, self.energy_gain, self.evaluations)


def attitude_grid() -> np.ndarray:
    """The tuner's first grid, rows (pitch, roll) in rad, pitch outer and roll inner, both ascending.

    Pitch PITCH_MIN ... PITCH_MAX in PITCH_STEP steps; roll -ROLL_LIMIT ... ROLL_LIMIT in ROLL_STEP steps,
    built as ROLL_LIMIT * (k / K) for k = -K ... K, so that each negative roll is exactly its positive
    partner negated and the middle one is 0.0 (``np.linspace`` is not symmetric to the bit): the grid of a
    mirror image is this grid mirrored.
    """
    pitches = np.linspace(PITCH_MIN, PITCH_MAX, round((PITCH_MAX - PITCH_MIN) / PITCH_STEP) + 1)
    half = round(ROLL_LIMIT / ROLL_STEP)
    rolls = ROLL_LIMIT * (np.arange(-half, half + 1) / half)
    return np.array([(p, r) for p in pitches for r in rolls])


def fly_fixed_attitudes(scenario: Scenario, commands: np.ndarray, fidelity: str = "sixdof",
                        seed: int = 0) -> np.ndarray:
    """Episode energy gain (J/kg) of each constant (pitch, roll) row of ``commands`` (rad), all at once.

    Every glider flies the same scenario with the same turbulence seed, its command clipped to the box
    as :meth:`soarbench.flight.Flight.step` clips it; its gain is the return of its first episode, the
    sum of the per-step rewards (0 at a non-finite state) up to the first termination or the horizon,
    exactly as :class:`soarbench.env.ThermalSoaringVectorEnv` sums it for the same commands. The gliders
    are one ``Plant.batch_step`` (the same compiled step per column, so each glider's numbers do not
    depend on the others); gliders whose episode ended are dropped from the batch once they are an
    eighth of it, instead of being flown on to the horizon as the vector env's autoreset flies them.
    """
    commands = np.clip(np.atleast_2d(np.asarray(commands, dtype=float)), COMMAND_LOW, COMMAND_HIGH)
    n = commands.shape[0]
    flight = Flight(scenario, fidelity, seed)
    plant, scenario = flight.plant, flight.scenario
    air = np.repeat(flight.air_params[:, None], n, axis=1) if plant.n_air else np.zeros((0, n))
    states = np.repeat(flight.start_state()[:, None], n, axis=1)
    energy = np.asarray(plant.batch_readings(n)(states, air), dtype=float)[_ENERGY]
    gains = np.zeros(n)
    columns = np.arange(n)  # the gliders in the batch, live or ended since the last compaction
    live = np.ones(n, dtype=bool)
    for step in range(1, scenario.steps + 1):
        width = len(columns)
        states = plant.batch_step(width, buffered=True)(states, commands[columns].T, air[:, :width])
        readings = plant.batch_readings(width, buffered=True)(states, air[:, :width])
        reasons = end_reasons(scenario, plant, states, readings)
        flying = live[columns]
        rewards = readings[_ENERGY] - energy
        rewards[[reason == "non_finite_state" for reason in reasons]] = 0.0
        gains[columns[flying]] += rewards[flying]
        energy = readings[_ENERGY]
        ended = np.array([reason is not None for reason in reasons]) | (step >= scenario.steps)
        live[columns[ended]] = False
        if not live.any():
            break
        keep = live[columns]
        if np.count_nonzero(~keep) >= max(1, width // 8):
            columns, states, energy = columns[keep], states[:, keep], energy[keep]
    return gains


def tune_fixed_attitude(scenario: Scenario, fidelity: str = "sixdof", seed: int = 0) -> TunedAttitude:
    """The constant (pitch, roll) that gains the most energy in ``scenario`` (module docstring).

    Mirror-symmetric: on a plant that is mirror-symmetric to the bit, the tuning of the mirror image
    (:meth:`Scenario.mirrored`) is this one's with the roll negated, except where two different pairs
    gain exactly the same energy (ties go to the pair met first, and the mirror meets them in the other
    order).
    """
    grid = attitude_grid()
    gains = fly_fixed_attitudes(scenario, grid, fidelity, seed)
    best = int(np.argmax(gains))
    pair, value, evaluations = grid[best], float(gains[best]), len(grid)
    step = np.array([PITCH_STEP, ROLL_STEP])
    for _ in range(REFINEMENTS):
        step = step / 2
        moves = np.array([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1) if (i, j) != (0, 0)])
        candidates = pair + moves * step
        candidates[:, 0] = np.clip(candidates[:, 0], PITCH_MIN, PITCH_MAX)
        candidates[:, 1] = np.clip(candidates[:, 1], -ROLL_LIMIT, ROLL_LIMIT)
        trial = fly_fixed_attitudes(scenario, candidates, fidelity, seed)
        evaluations += len(candidates)
        if trial.max() > value:
            best = int(np.argmax(trial))
            pair, value = candidates[best], float(trial[best])
    return TunedAttitude(float(pair[0]), float(pair[1]), value, evaluations)


def mirror_form(scenario: Scenario, seed: int = 0) -> tuple[Scenario, bool]:
    """The canonical member of the mirror pair of ``scenario`` flown with ``seed``, and whether
    ``scenario`` is that member's mirror image.

    The pair: the flown scenario F (``scenario.with_seed(seed)``; seed 0 when nothing in its air is
    seeded, since the seed then changes nothing) and its image M = ``F.mirrored()`` (y -> -y: start,
    heading, roll and every air component mirrored, a turbulence field seen in the mirror). Whatever
    :meth:`Scenario.digest` says is the same flight is the same scenario (names, tags and descriptions
    aside), so paper-t2's starts (+50, +50) and (+50, -50) are one pair, and (-50, -50) is the same
    scenario as t3-x0-m50 and t4-wmax-8. The canonical member is the one of the smaller digest (F itself
    when M is F, a scenario symmetric about its x axis), so both members of a pair name the same one
    whichever is flown first. The image of an air component that mirrors wrongly (a plug-in with an east
    field outside its ``EAST_FIELDS``) is caught by :func:`tuned_attitude`'s check flight, not here.
    """
    flown = _flown(scenario, seed)
    image = flown.mirrored()
    own, other = flown.digest(), image.digest()
    if other < own:
        return image, True
    return flown, False


def _flown(scenario: Scenario, seed: int) -> Scenario:
    return scenario.with_seed(int(seed) if scenario.seeded else 0)


_TUNED: dict[tuple[str, str], TunedAttitude] = {}  # (digest, fidelity) -> pair, this process's tunings
_CACHE_SIZE = 256


def _remember(key: tuple[str, str], tuned: TunedAttitude) -> TunedAttitude:
    if len(_TUNED) >= _CACHE_SIZE:
        del _TUNED[next(iter(_TUNED))]  # the oldest
    _TUNED[key] = tuned
    return tuned


def tuned_attitude(scenario: Scenario, seed: int = 0, fidelity: str = "sixdof") -> TunedAttitude:
    """:func:`tune_fixed_attitude` of ``scenario`` flown with ``seed``, tuned once per mirror pair.

    The canonical member of the pair (:func:`mirror_form`) is tuned, once per process; the other member
    takes its pair with the roll negated, after one check flight: that pair flown in this scenario must
    gain the canonical flight's energy to the bit (the plant mirror-symmetric, the image truly the
    mirror), or this scenario is tuned by itself. The result equals this scenario's own tuning but for
    exact ties between pairs (:func:`tune_fixed_attitude`), and never depends on which member came first.
    """
    canonical, mirrored = mirror_form(scenario, seed)
    key = (canonical.digest(), fidelity)
    if key not in _TUNED:
        _remember(key, tune_fixed_attitude(canonical, fidelity, canonical.seed))
    if not mirrored:
        return _TUNED[key]
    flown = _flown(scenario, seed)
    own = (flown.digest(), fidelity)
    if own not in _TUNED:
        image = _TUNED[key].mirrored()
        check = fly_fixed_attitudes(flown, np.array([[image.pitch, image.roll]]), fidelity, flown.seed)[0]
        _remember(own, image if check == image.energy_gain else tune_fixed_attitude(flown, fidelity, flown.seed))
    return _TUNED[own]


class FixedAttitudeTuned(FixedAttitude):
    """The paper's third agent: the best constant pair for *this* scenario and seed [P].

    Privileged: the tuning flies the scenario's true air (its thermal, its gusts) before the flight.
    """

    name = "fixed-attitude-tuned"
    version = "2"  # the symmetric roll grid, commands flown unrounded: pairs moved by a few ulps
    privileged = True
    trained_fidelities = ("sixdof",)  # the tuning flies the 6-DOF, whatever the episode flies
    reset_time_budget_s = 120.0  # the tuning flies 167 trial episodes; ~6 s CPU in Dryden turbulence

    def __init__(self) -> None:
        super().__init__(pitch=0.0, roll=0.0)

    def reset(self, scenario: Scenario, seed: int) -> None:
        tuned = tuned_attitude(scenario, int(seed))
        self.pitch, self.roll = tuned.pitch, tuned.roll


@functools.cache
def training_attitude() -> TunedAttitude:
    """The constant pair tuned on the training scenario (6-DOF, computed once per process, ~2 s)."""
    return tune_fixed_attitude(training_scenario())


class FixedAttitudeTrained(FixedAttitude):
    """The constant pair tuned once on the training scenario, flown unchanged everywhere [C]."""

    name = "fixed-attitude-trained"
    version = "2"  # the symmetric roll grid moved the training pair's roll by 2 ulps
    trained_fidelities = ("sixdof",)  # tuned on the 6-DOF training scenario

    def __init__(self) -> None:
        tuned = training_attitude()
        super().__init__(pitch=tuned.pitch, roll=tuned.roll)

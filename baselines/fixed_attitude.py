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
  air in simulation, so it is marked privileged;
* ``fixed-attitude-trained``: the pair optimised once on the training scenario
  (:func:`soarbench.env.training_scenario`) and then flown everywhere [C], as a learned agent is.

``wings-level`` (theta = 0, phi = 0) is the fixed trivial reference E_ref of the normalised score
(model v2, the paper's training flight: -381 J/kg 6-DOF, -347 J/kg 3-DOF; v1: -52 / -28).

The tuner [C]: every pair of a grid over the whole action box (pitch -10...+10 deg in 2 deg steps,
roll -45...45 deg in 7.5 deg steps) is flown in the 6-DOF plant by the vector environment, then a
pattern search around the best pair halves the step three times. The objective is the episode's
energy gain Delta E / m (J/kg), the environment's return; ties go to the pair met first. On model v2
the training scenario's pair is theta = +1.75 deg, phi = 9.4 deg (2411 J/kg, 167 flights): just past
the end of the steady glides (+1.45 deg), where the 6-DOF cycles through stall and recovery.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from soarbench.controllers import Observation
from soarbench.env import ThermalSoaringVectorEnv, command_to_action, training_scenario
from soarbench.model.plant import PITCH_MAX, PITCH_MIN, ROLL_LIMIT
from soarbench.scenarios import Scenario

PITCH_STEP = math.radians(2.0)
ROLL_STEP = math.radians(7.5)
REFINEMENTS = 3  # pattern-search rounds, each halving the step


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
    """The best constant pair found: pitch and roll (rad), its energy gain (J/kg), flights tried."""

    pitch: float
    roll: float
    energy_gain: float
    evaluations: int


def fly_fixed_attitudes(scenario: Scenario, commands: np.ndarray, fidelity: str = "sixdof",
                        seed: int = 0) -> np.ndarray:
    """Episode energy gain (J/kg) of each constant (pitch, roll) row of ``commands`` (rad), all at once.

    Every glider flies the same scenario with the same turbulence seed; its gain is the return of its
    first episode (terminated or truncated), exactly as the environment scores it.
    """
    commands = np.atleast_2d(np.asarray(commands, dtype=float))
    n = commands.shape[0]
    env = ThermalSoaringVectorEnv(num_envs=n, scenario=scenario, fidelity=fidelity)
    env.reset(seed=[seed] * n)
    actions = np.asarray(command_to_action(commands.T), dtype=float).T
    gains = np.zeros(n)
    finished = np.zeros(n, dtype=bool)
    while not finished.all():
        _, rewards, terminated, truncated, _ = env.step(actions)
        gains += np.where(finished, 0.0, rewards)
        finished |= terminated | truncated
    return gains


def tune_fixed_attitude(scenario: Scenario, fidelity: str = "sixdof", seed: int = 0) -> TunedAttitude:
    """The constant (pitch, roll) that gains the most energy in ``scenario`` (module docstring)."""
    pitches = np.linspace(PITCH_MIN, PITCH_MAX, round((PITCH_MAX - PITCH_MIN) / PITCH_STEP) + 1)
    rolls = np.linspace(-ROLL_LIMIT, ROLL_LIMIT, round(2 * ROLL_LIMIT / ROLL_STEP) + 1)
    grid = np.array([(p, r) for p in pitches for r in rolls])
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


@functools.lru_cache(maxsize=256)
def _tuned(scenario: Scenario, seed: int) -> TunedAttitude:
    return tune_fixed_attitude(scenario, seed=seed)


class FixedAttitudeTuned(FixedAttitude):
    """The paper's third agent: the best constant pair for *this* scenario and seed [P].

    Privileged: the tuning flies the scenario's true air (its thermal, its gusts) before the flight.
    """

    name = "fixed-attitude-tuned"
    version = "1"
    privileged = True
    trained_fidelities = ("sixdof",)  # the tuning flies the 6-DOF, whatever the episode flies
    reset_time_budget_s = 120.0  # the tuning flies ~100 trial episodes; ~6 s in Dryden turbulence

    def __init__(self) -> None:
        super().__init__(pitch=0.0, roll=0.0)

    def reset(self, scenario: Scenario, seed: int) -> None:
        tuned = _tuned(scenario, int(seed))
        self.pitch, self.roll = tuned.pitch, tuned.roll


@functools.cache
def training_attitude() -> TunedAttitude:
    """The constant pair tuned on the training scenario (6-DOF, computed once per process, ~2 s)."""
    return tune_fixed_attitude(training_scenario())


class FixedAttitudeTrained(FixedAttitude):
    """The constant pair tuned once on the training scenario, flown unchanged everywhere [C]."""

    name = "fixed-attitude-trained"
    version = "1"
    trained_fidelities = ("sixdof",)  # tuned on the 6-DOF training scenario

    def __init__(self) -> None:
        tuned = training_attitude()
        super().__init__(pitch=tuned.pitch, roll=tuned.roll)

"""Fixed-attitude controllers: constant commanded pitch and roll.

``fixed-attitude`` is the paper's third agent [P] with untuned defaults [C] (theta = 0 deg, the top of
the pitch range, which holds the wings-level minimum-sink glide; phi = 30 deg right). The tuner that
optimises the pair for a scenario, as the paper does, is a separate controller (issue 5).
``wings-level`` (theta = 0, phi = 0) is the fixed trivial reference E_ref of the normalised score.
"""

from __future__ import annotations

import math

from soarbench.controllers import Observation
from soarbench.scenarios import Scenario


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
    """Wings level at the minimum-sink pitch: the trivial reference glide E_ref."""

    name = "wings-level"
    version = "1"

    def __init__(self) -> None:
        super().__init__(pitch=0.0, roll=0.0)

"""A pilot-style thermal-centring rule (Reichmann) and the flight helpers both classic baselines share.

``pilot-centring`` flies the way a glider pilot is taught to centre a thermal with nothing but a
total-energy variometer and the feel of the wings:

1. **Search** [C]: wings level at the search speed (:meth:`AirspeedHold.target_speed`: minimum sink
   within the stall margin) until the total-energy (TE) vario reads more than ``enter_vario`` (m/s).
   While it keeps rising, hold the wings level (the glider is still getting closer to the core); as
   soon as it stops rising, with the peak reading (the one before) above ``enter_vario``, roll into
   a turn towards the wing that feels the stronger lift, i.e. towards the sign of the paper's
   tau = k (w_L - w_R): tau > 0 -> turn left, tau <= 0 -> turn right (ties go right, the paper's
   preferred direction) [P: tau; C: the rule]. "Fly straight into the lift, turn when it stops
   improving, turn towards the lifted wing" is the standard entry technique taught with Reichmann's
   rule (below). [C] The lift is judged at the peak, where the glider passed closest to the core,
   not at the reading after it: at the search speed the glider sinks 0.69 m/s, so that later reading
   can already show sink at a thermal's edge (from (50, 50) heading away from the training thermal
   the vario reads +0.28 then -0.04 m/s, and a rule that judges the second reading glides away:
   -647 J/kg).
2. **Centre** (Reichmann's rule; H. Reichmann, *Cross-Country Soaring* (Streckensegelflug),
   1975/1978, Thomson Publications; English edition by the Soaring Society of America):
   as the climb *improves*, flatten the turn; as it *deteriorates*, steepen it; while it stays the
   same, hold the normal bank. Flattening while the vario rises stretches the part of the circle that
   points at the core, steepening while it falls shortens the part that points away, so each circle
   is displaced towards the core. Andersson, Kaminer, Dobrokhodov and Cichella ("Thermal centering
   control for autonomous soaring; stability analysis and flight test results", J. Guidance Control
   Dyn. 35(3), 2012) analyse a centring law of this kind and its stability. Continuous form flown
   here, once per 1 s step:

       |phi| = clip(phi_normal - gain * (v_k - v_(k-1)) / dt, phi_flat, phi_steep)

   with v the TE vario (``Observation.energy_rate``, a 1 s average) [C: the continuous form; Reichmann
   gives three discrete bank levels]. Note the sign: the climb *improving* makes the turn *shallower*.
   The opposite sign (tighten when it improves) pins the circle where it first turned: on the
   paper's training flight it gains -51 J/kg against this rule's 5072 (6-DOF).
3. **Leave** [C]: if the orbit-averaged TE vario stays below ``exit_vario`` for ``exit_after`` s the
   thermal is given up: back to the wings-level search.

Constants (all [C]: soarbench's values inside the ranges usually quoted from Reichmann, which vary
with the edition and the glider):

| constant | value | source / why |
|---|---|---|
| ``phi_normal`` | 30 deg | the "normal" thermalling bank, 25-30 deg |
| ``phi_flat`` | 15 deg | flatten to 15-20 deg as the climb improves |
| ``phi_steep`` | 45 deg | steepen to 45-50 deg as it deteriorates; soarbench's ROLL_LIMIT is 45 deg |
| ``gain`` | 25 deg per m/s/s | 1 m/s per s of climb change swings the bank across its range (1) |
| ``enter_vario`` | 0.0 m/s | the vario shows a climb: 0.69 m/s of lift over still air's -0.69 m/s |
| ``exit_vario``, ``exit_after`` | 0.0 m/s, 20 s | not climbing for about two circles: leave |

(1) 1 m/s per s is what the paper's 8 m/s, R = 50 m thermal gives 35 m from its core at 9 m/s.

The pitch command (:class:`AirspeedHold`) holds :meth:`AirspeedHold.target_speed`, minimum sink
within the stall margin: wings level while searching (8.07 m/s) and, while circling, one
speed: that of the steepest bank, max(V_ms, 1.1 V_s) / sqrt(cos phi_steep) = 9.60 m/s, as pilots
circle at a constant speed chosen for the bank they will use [C]. The bank can then steepen at once
within the stall margin (:meth:`AirspeedHold.safe_bank`). With the speed following the bank instead,
the glider gains 65 % (6-DOF) / 61 % (3-DOF) less on the paper's training flight and loses energy
from the start (50, 50) (the bank waits inside the stall margin for the speed to build). Flying
the minimum-sink speed itself, V_ms / sqrt(cos phi), would sit at the stall: the minimum sink lies
0.4 % above the slowest steady glide, and the stall-margin bank limit would then hold the bank below
the turn it is flying for.

On model v2 (EasyGlider, LADAC polar) pilot-centring gains 5072 J/kg (6-DOF) / 4928 (3-DOF) on the
paper's training flight and 3787 / 2926 from (50, 50) heading away. Only the public interface is
used: the observation, the scenario's airframe, the env's action limits and soarbench's own glide polar.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from soarbench.atmosphere import Air
from soarbench.controllers import Observation
from soarbench.model.airframe import DEFAULT_AIRFRAME, Airframe
from soarbench.model.plant import PITCH_MAX, PITCH_MIN, ROLL_LIMIT, make_plant
from soarbench.model.polar import glide_polar
from soarbench.scenarios import Scenario

# ---------------------------------------------------------------------------------------------------
# Flight helpers (shared with soarbench.baselines.ardusoar)
# ---------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class LevelPolar:
    """The airframe's wings-level still-air glide polar, sorted by airspeed (SI units, rad).

    ``sink(V, bank)`` is the still-air sink rate (m/s, positive down) in a steady coordinated turn at
    airspeed V and bank angle phi, from the same-lift-coefficient relation: a turn at load factor
    n = 1/cos(phi) flies at the C_L of the level glide at V sqrt(cos phi), and sinks n^1.5 times as
    fast::

        sink(V, phi) = sink_level(V sqrt(cos phi)) / cos(phi)^1.5

    This is exact for any drag polar C_D(C_L) (it is ArduPilot's Variometer formula
    V (C_D0/C_L0 + B C_L0 / cos^2 phi) for its parabolic polar), whereas the often-quoted
    sink_level(V) / cos(phi)^1.5 holds only at the speed that keeps C_L. In soarbench's still air it
    reproduces the TE vario of the controllers' steady turns to 0.002 m/s (3-DOF) and within
    +0.03 m/s (6-DOF, 45 deg) (model v2).

    The sweep runs from the fast end of the pitch range to the slowest steady glide, ``stall_speed``
    (model v2: 7.34 m/s, 0.4 % below the minimum sink at 7.37 m/s). Slower than
    that, at the same C_L, there is no steady glide: ``np.interp`` holds the end value, which
    underestimates the sink of a glider past its stall, so a stalled glider's netto reads low. The
    controllers fly at least ``stall_margin`` (1.1) times it in every bank
    (:meth:`AirspeedHold.target_speed`), i.e. inside the sweep [C].
    """

    airspeed: np.ndarray  # m/s, increasing
    sink_rate: np.ndarray  # m/s, positive down
    pitch: np.ndarray  # rad, the commanded pitch that holds each glide wings level
    min_sink_speed: float  # m/s
    min_sink_rate: float  # m/s
    stall_speed: float  # m/s

    def sink(self, airspeed: float, bank: float) -> float:
        """Still-air sink rate (m/s) at ``airspeed`` (m/s) and ``bank`` (rad), same-C_L relation."""
        cos_bank = max(math.cos(bank), 0.2)  # 78 deg: far beyond ROLL_LIMIT, only guards the division
        level_speed = airspeed * math.sqrt(cos_bank)
        # np.interp holds the end values outside the swept range (beyond the stall: the polar's end)
        return float(np.interp(level_speed, self.airspeed, self.sink_rate)) / cos_bank**1.5

    def level_pitch(self, airspeed: float) -> float:
        """Commanded pitch (rad) that holds ``airspeed`` wings level in still air."""
        return float(np.interp(airspeed, self.airspeed, self.pitch))

    def turn_pitch(self, airspeed: float, bank: float) -> float:
        """Commanded (Euler) pitch, rad, of a steady coordinated turn at ``airspeed`` and ``bank``.

        Same-C_L turn of the level glide at V_l = V sqrt(cos phi): the flight-path angle grows to
        gamma_l / cos(phi) (sink n^1.5 times, speed n^0.5 times the level one) and the angle of attack
        alpha_l = theta_l - gamma_l tilts with the bank into the pitch as alpha_l cos(phi)
        (small angles): theta = gamma_l / cos(phi) + alpha_l cos(phi). Wings level it is the polar's pitch.
        """
        cos_bank = max(math.cos(bank), 0.2)
        level_speed = airspeed * math.sqrt(cos_bank)
        gamma_level = -float(np.interp(level_speed, self.airspeed, self.sink_rate)) / level_speed
        alpha_level = self.level_pitch(level_speed) - gamma_level
        return gamma_level / cos_bank + alpha_level * cos_bank

    def turn_speed(self, bank: float) -> float:
        """Minimum-sink airspeed in a turn at ``bank`` (rad): the level one at the same C_L, m/s."""
        return self.min_sink_speed / math.sqrt(max(math.cos(bank), 0.2))


@functools.lru_cache(maxsize=8)
def level_polar(airframe: Airframe = DEFAULT_AIRFRAME) -> LevelPolar:
    """The wings-level polar of ``airframe`` from soarbench's own steady-glide solver (cached).

    The 3-DOF plant is swept: its lift and drag are those of the trimmed 6-DOF airframe (model v2:
    the two wings-level sweeps agree to 1e-12 m/s); it is also the faster of the two to solve (~0.3 s).
    """
    polar = glide_polar("pointmass", plant=make_plant("pointmass", Air(), airframe))
    order = np.argsort(polar.airspeed)
    return LevelPolar(
        airspeed=polar.airspeed[order], sink_rate=polar.sink_rate[order], pitch=polar.pitch[order],
        min_sink_speed=polar.min_sink_speed, min_sink_rate=polar.min_sink_rate,
        stall_speed=polar.stall_speed,
    )


class AirspeedHold:
    """Pitch command that holds an airspeed target, and the bank limit of the stall margin [C].

    theta_cmd = theta_turn(V_t, phi) + kp (V - V_t) + I,   I += ki (V - V_t) dt

    V_t is the caller's target, by default :meth:`target_speed` of the commanded bank: the pilot's
    rule "fly minimum sink, but never closer to the stall than the margin" in every bank,

        V_t(phi) = max(V_ms, stall_margin V_s) / sqrt(cos phi)

    [C: both speeds scale as 1/sqrt(cos phi) at the same C_L, so the margin holds in every bank]. On
    model v2 (EasyGlider, LADAC polar) the minimum sink lies 0.4 % above the slowest steady glide, so
    the margin sets the speed: 1.1 x 7.34 = 8.07 m/s wings level (sink 0.69 m/s against 0.61 at 7.37 m/s),
    9.60 m/s at 45 deg. theta_turn is the steady-turn pitch of :meth:`LevelPolar.turn_pitch` (the
    feed-forward: -3.8 deg at 9.6 m/s and 45 deg of bank); the PI term corrects for what the
    point-mass relation leaves out (the 6-DOF plant's trim differs by a fraction of a degree) and for
    the air. The output is clipped to [PITCH_MIN, PITCH_MAX]; the integrator stops while the command
    saturates (anti-windup). Gains [C]: kp = 1.5 deg per m/s, ki = 0.3 deg per m/s per s,
    |I| <= 4 deg: a 1 Hz loop well inside its stability limit (the wings-level trim changes
    ~2.7 deg per m/s between 7.4 and 8.1 m/s).
    """

    def __init__(self, polar: LevelPolar, kp: float = math.radians(1.5), ki: float = math.radians(0.3),
                 integral_limit: float = math.radians(4.0), stall_margin: float = 1.1) -> None:
        self.polar = polar
        self.stall_margin = stall_margin
        self.kp, self.ki, self.integral_limit = kp, ki, integral_limit  # rad per m/s, rad per m, rad
        self.integral = 0.0

    def reset(self) -> None:
        self.integral = 0.0

    def target_speed(self, bank: float) -> float:
        """The airspeed (m/s) to fly at ``bank`` (rad): max(V_ms, stall_margin V_s) / sqrt(cos phi).

        [C] The minimum-sink speed of the bank where it keeps the stall margin, else the margin
        itself, as a pilot flies; model v2: V_ms is 0.4 % above V_s, so the margin (class docstring).
        At this speed :meth:`safe_bank` allows exactly ``bank``.
        """
        level = max(self.polar.min_sink_speed, self.stall_margin * self.polar.stall_speed)
        return level / math.sqrt(max(math.cos(bank), 0.2))

    def safe_bank(self, roll: float, airspeed: float) -> float:
        """``roll`` (rad) limited to the bank the current ``airspeed`` (m/s) carries with a stall margin.

        The stall speed of a turn is V_s / sqrt(cos phi); keeping ``stall_margin`` V_s / sqrt(cos phi)
        below the airspeed gives |phi| <= acos((stall_margin V_s / V)^2) [C]. Without it a 45 deg bank
        commanded at the 8 m/s start stalls the glider (model v2: its banked stall speed is 8.73 m/s;
        the 8 m/s start is below 1.1 V_s = 8.07 m/s, so it starts wings level); the pitch loop
        meanwhile accelerates to the speed of the commanded bank, and the bank follows.
        """
        ratio = (self.stall_margin * self.polar.stall_speed / max(airspeed, 1e-3)) ** 2
        limit = math.acos(min(ratio, 1.0))
        return float(np.clip(roll, -limit, limit))

    def command(self, airspeed: float, roll: float, dt: float = 1.0,
                target: float | None = None) -> tuple[float, float]:
        """(pitch_cmd, roll_cmd) in rad: the wanted ``roll`` limited by :meth:`safe_bank`, and the
        pitch that flies towards the airspeed ``target`` (m/s; default: :meth:`target_speed` of the
        wanted bank, so that the bank can follow)."""
        return self.pitch(airspeed, roll, dt, target), self.safe_bank(roll, airspeed)

    def pitch(self, airspeed: float, bank: float, dt: float = 1.0, target: float | None = None) -> float:
        """Pitch command (rad) for the current ``airspeed`` (m/s) and the commanded ``bank`` (rad)
        that flies towards ``target`` (m/s; default: :meth:`target_speed` of ``bank``)."""
        target = self.target_speed(bank) if target is None else target
        error = airspeed - target  # too fast -> nose up
        feed_forward = self.polar.turn_pitch(target, bank)
        unsaturated = feed_forward + self.kp * error + self.integral
        winding_up = (unsaturated >= PITCH_MAX and error > 0) or (unsaturated <= PITCH_MIN and error < 0)
        if not winding_up:
            self.integral = float(np.clip(self.integral + self.ki * error * dt,
                                          -self.integral_limit, self.integral_limit))
        command = feed_forward + self.kp * error + self.integral
        return float(np.clip(command, PITCH_MIN, PITCH_MAX))


def turn_direction(tau: float) -> int:
    """+1 (right, clockwise from above) or -1 (left): towards the wing in the stronger lift.

    tau = k (w_L - w_R) [P]: tau > 0 means the left wing feels more lift -> turn left. Ties go right
    (the paper's agents prefer clockwise) [C]; they need an exactly symmetric start to happen.
    """
    return -1 if tau > 0.0 else 1


# ---------------------------------------------------------------------------------------------------
# The pilot's rule
# ---------------------------------------------------------------------------------------------------

class PilotCentring:
    """Reichmann's centring rule with a wings-level search (module docstring). Angles in rad."""

    name = "pilot-centring"
    version = "1"

    def __init__(self, phi_normal: float = math.radians(30.0), phi_flat: float = math.radians(15.0),
                 phi_steep: float = math.radians(45.0), gain: float = math.radians(25.0),
                 enter_vario: float = 0.0, exit_vario: float = 0.0, exit_after: float = 20.0) -> None:
        if not 0.0 <= phi_flat <= phi_normal <= phi_steep <= ROLL_LIMIT:
            raise ValueError("need 0 <= phi_flat <= phi_normal <= phi_steep <= ROLL_LIMIT")
        self.phi_normal, self.phi_flat, self.phi_steep = phi_normal, phi_flat, phi_steep
        self.gain = gain  # rad of bank per (m/s per s) of vario change
        self.enter_vario, self.exit_vario = enter_vario, exit_vario  # m/s
        self.exit_after = exit_after  # s
        self.hold: AirspeedHold | None = None

    def reset(self, scenario: Scenario, seed: int) -> None:
        self.hold = AirspeedHold(level_polar(scenario.airframe))
        self.mode = "search"
        self.direction = 1
        self.bank = 0.0  # |phi| commanded last step, rad
        self.previous_vario: float | None = None
        self.previous_time: float | None = None
        self.mean_vario = 0.0  # orbit-averaged TE vario while circling, m/s
        self.weak_for = 0.0  # s spent with mean_vario < exit_vario

    def act(self, observation: Observation) -> tuple[float, float]:
        assert self.hold is not None, "reset() first"
        # the vario averages over the last step: at t = 0 there was none (the runner reports 0)
        vario = observation.energy_rate if observation.time > 0.0 else None
        dt = 1.0 if self.previous_time is None else max(observation.time - self.previous_time, 1e-6)
        if vario is None or self.previous_vario is None:
            self.previous_time = observation.time
            self.previous_vario = vario
            return self._command(observation, dt)
        change = (vario - self.previous_vario) / dt

        if self.mode == "search":
            # turn once the lift has stopped improving, judged at its peak, the previous reading
            # (the closest pass to the core) [C: module docstring, 1.]
            if self.previous_vario > self.enter_vario and change <= 0.0:
                self.mode = "circle"
                self.direction = turn_direction(observation.tau)
                self.bank = self.phi_normal
                self.mean_vario, self.weak_for = vario, 0.0
            else:
                self.bank = 0.0
        else:
            # Reichmann: improving -> flatter, deteriorating -> steeper, steady -> normal
            self.bank = float(np.clip(self.phi_normal - self.gain * change, self.phi_flat, self.phi_steep))
            # orbit-length running mean (~10 s at 30 deg) so one weak side of the circle is not "lost"
            self.mean_vario += (vario - self.mean_vario) * min(dt / 10.0, 1.0)
            self.weak_for = self.weak_for + dt if self.mean_vario < self.exit_vario else 0.0
            if self.weak_for >= self.exit_after:
                self.mode, self.bank = "search", 0.0

        self.previous_vario, self.previous_time = vario, observation.time
        return self._command(observation, dt)

    def _command(self, observation: Observation, dt: float) -> tuple[float, float]:
        assert self.hold is not None
        # circling at one speed, that of the steepest bank of the rule, as pilots do: the bank can
        # then steepen at once (with the stall margin) instead of waiting for the speed to build
        target = self.hold.target_speed(self.phi_steep if self.mode == "circle" else 0.0)
        return self.hold.command(observation.airspeed, self.direction * self.bank, dt, target)

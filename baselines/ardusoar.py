"""An ArduSoar-style thermalling controller: a 4-state thermal EKF and a circling state machine.

After ArduPilot's ``libraries/AP_Soaring`` (``ExtendedKalmanFilter``, ``Variometer``, ``AP_Soaring``;
ArduPlane's THERMAL mode) and S. Tabor, I. Guilliard, A. Kolobov, "ArduSoar: an open-source
thermalling controller for resource-constrained autopilots", IROS 2018 (arXiv:1802.08215). Written for
soarbench from the published equations; no ArduPilot code is copied.

**The measurement** [C]: the netto variometer, i.e. the vertical speed of the air, from the glider's
total-energy (TE) variometer corrected for its own still-air sink,

    z = energy_rate + sink(V, phi),        sink(V, phi) = sink_level(V sqrt(cos phi)) / cos(phi)^1.5,

with ``energy_rate`` = d(h + V^2/2g)/dt over the last step (``Observation.energy_rate``) and
sink_level soarbench's own glide polar of the airframe (:func:`soarbench.baselines.centring_rule.level_polar`).
The same-C_L form of the turn sink is exact for any drag polar C_D(C_L) and equals ArduPilot's
``Variometer::calculate_aircraft_sinkrate`` for its parabolic polar; the often-quoted
sink_level(V)/cos(phi)^1.5 is the same relation read at the level speed instead of the turn speed.
The TE vario averages over the last 1 s step, so the sink is the mean of its values at the two ends
of the step and the reading is fused along the step's chord between the two GPS fixes. In soarbench's
still air, in the steady turns the controllers fly, this netto reads at most 0.002 m/s (3-DOF) and
+0.03 m/s (6-DOF at 45 deg of bank) (model v2). A stalled glider's netto reads low: no steady polar
gives its sink (:class:`soarbench.baselines.centring_rule.LevelPolar`); the controllers keep the stall margin
of :meth:`~soarbench.baselines.centring_rule.AirspeedHold.target_speed` and stay out of it. A real
glider has only the vario, so that is the default; ``measurement="updraft"`` feeds the true updraft
at the glider (``Observation.updraft``, a perfect netto vario) instead, to separate estimator and
sensor errors.

**The EKF** (ArduPilot's ``ExtendedKalmanFilter``): state X = [W (m/s), R (m), x_c, y_c (m, north,
east)], random-walk dynamics X_k = X_(k-1) + drift, P <- P + Q, one scalar measurement per update
with the bell model

    z = W exp(-((x_g - x_c)^2 + (y_g - y_c)^2) / R^2)

and its analytic Jacobian; R is kept >= ``min_radius``. The covariance update uses the Joseph form
(ArduPilot: P - K P12^T, then symmetrised) [C: numerically safer, same result in exact arithmetic].
ArduPlane runs the filter at 50 Hz (``update_soaring`` in its scheduler table) with per-update
SOAR_Q1, SOAR_Q2, SOAR_R; soarbench decides at 1 Hz, so each 1 s reading is fused as 50 sub-updates
spread along the step's chord with ArduPilot's per-update noises unchanged (``updates_per_step``).
That is ArduSoar as it would run on its autopilot fed by a 1 Hz vario; one large update linearises
the bell far from the truth where fifty small ones re-linearise as they go. On model v2, one update
per second with the same R differs by less than a flight's scatter on the paper's training flight
(+4 % 6-DOF, -4 % 3-DOF).
Note that a single circle flown at a fixed place cannot identify the bell: on a circle ln w is a
constant plus one sinusoid, three numbers for four unknowns (``tests/baselines`` shows two thermals
reading the same); the glider's circle must move, as it does when it follows the estimate.

**Wind** [C]: estimated as the GPS displacement minus the air-relative displacement over each step,
low-passed with a 3 s time constant (ArduPilot uses its AHRS wind estimate). The filter settles
within ~10 s of the start, before the EKF has committed to a centre (model v2, the paper's training
flight in a 2 m/s north wind: with 10 s it costs 13 % of the energy (6-DOF) / 4 % (3-DOF), without
the estimate 62 % / all of it); in still air it scatters by 0.13 m/s rms, 0.33 m/s at most (6-DOF,
circling at 9.6 m/s; 3-DOF 0.05 / 0.15 m/s). The thermal
drifts with the wind (soarbench's convention; ArduPilot scales the drift by climb / W), and so does
the circled target: the orbit is flown in the frame of the air mass.

**Thermalling state machine** (ArduPilot's AP_Soaring / THERMAL mode):

* *cruise*: wings level at the minimum-sink speed within the stall margin
  (:meth:`~soarbench.baselines.centring_rule.AirspeedHold.target_speed`, 8.07 m/s on model v2; ArduPilot
  follows its mission; soarbench has none);
* *enter* when the netto minus the expected sink of the thermalling turn exceeds SOAR_VSPEED, and at
  least SOAR_MIN_CRSE_S after the last thermal (not at the start of the flight [C]); the EKF is
  reset with W = that netto, R = INITIAL_THERMAL_RADIUS, the centre SOAR_DIST_AHEAD ahead;
* *thermal*: update the EKF each step, low-pass its centre estimate (ArduPilot: cutoff 1/(3 tau) Hz,
  tau the circling period) and circle the filtered centre at radius
  max(``radius_fraction`` R_est, r_bank), r_bank = V_th^2 / (g tan SOAR_THML_BANK) (ArduPilot's
  ``get_thermalling_radius``; 16.3 m here, model v2), in the direction of the wing with the stronger lift at
  entry (tau's sign [P: tau; C: the choice]; ArduPilot circles in its loiter direction). The bank
  comes from a vector-field orbit law (Beard & McLain, *Small Unmanned Aircraft*, 2012, sec. 10.3)
  [C: ArduPilot's L1 loiter]: course command chi_c = bearing + d (pi/2 + atan(k_orbit (dist - r)/r)),
  bank = d atan(V^2/(g r)) + k_course (chi_c - chi), evaluated at the position predicted ``lead`` s
  ahead (the command is held for 1 s [P]), limited by the stall margin of
  :meth:`soarbench.baselines.centring_rule.AirspeedHold.safe_bank`;
* *exit* after SOAR_MIN_THML_S when the "thermalability" W exp(-(r/R)^2) - sink_expected drops
  below SOAR_VSPEED (ArduPilot's ``McCready`` returns SOAR_VSPEED), the orbit-filtered climb is
  negative, or the glider is below its entry altitude.

ArduPilot parameters mirrored (defaults from ArduPilot master ``libraries/AP_Soaring/AP_Soaring.cpp``
``var_info`` and ``AP_Soaring.h``):

| ArduPilot | ArduPilot default | here | why |
|---|---|---|---|
| SOAR_VSPEED | 0.7 m/s | ``vspeed`` 0.7 m/s | as ArduPilot (3) |
| SOAR_Q1 | 0.001 (std per 20 ms update) | ``q1`` 0.001 | as ArduPilot, with 50 updates per step |
| SOAR_Q2 | 0.03 (std per 20 ms update) | ``q2`` 0.03 | as ArduPilot, for R, x_c, y_c |
| SOAR_R | 0.45 m/s (std per update) | ``r`` 0.45 | as ArduPilot |
| loop rate | 50 Hz | ``updates_per_step`` 50 | sub-updates per 1 s reading (above) |
| SOAR_DIST_AHEAD | 5 m | ``dist_ahead`` 5 m | as ArduPilot |
| SOAR_MIN_THML_S | 20 s | ``min_thermal_s`` 20 s | as ArduPilot |
| SOAR_MIN_CRSE_S | 10 s | ``min_cruise_s`` 10 s | as ArduPilot, but not before the first thermal [C] |
| SOAR_THML_BANK | 30 deg | ``thermal_bank`` 30 deg | as ArduPilot |
| SOAR_THML_ARSPD | 0 (= AIRSPEED_CRUISE) | ``thermal_airspeed`` None = 9.60 m/s [C] | (1) |
| INITIAL_THERMAL_RADIUS | 80 m | ``initial_radius`` 80 m | as ArduPilot |
| INITIAL_RADIUS_COVARIANCE | 400 m^2 | ``initial_radius_std`` 20 m | as ArduPilot |
| INITIAL_POSITION_COVARIANCE | 400 m^2 | ``initial_position_std`` 20 m | as ArduPilot |
| INITIAL_STRENGTH_COVARIANCE | 0.0049 m^2/s^2 | ``initial_strength_std`` 2 m/s [C] | (2) |
| EKF radius floor | 40 m | ``min_radius`` 40 m | as ArduPilot (20 m: +7 % / -2 %) |
| trigger filter | 1/4.06 Hz low-pass (0.65 s) | none [C] | the 1 s vario mean filters as much |

Percentages: energy on the paper's training flight against the defaults, 6-DOF / 3-DOF, model v2.
(1) the speed :meth:`~soarbench.baselines.centring_rule.AirspeedHold.target_speed` gives at ROLL_LIMIT,
max(V_ms, 1.1 V_s) / sqrt(cos 45 deg), so that the orbit law can bank to 45 deg within the stall
margin at once. The minimum-sink speed at 45 deg lies 0.4 % above the banked stall: thermalling
at it, the stall-margin limit allows 27 deg of bank on average where the orbit asks for 41 deg
(6-DOF), and the glider circles 40-60 m from the core (2091 J/kg). (2) ArduPilot's 0.07 m/s ties W
to the trigger reading, apt for its 1-3 m/s thermals; soarbench's are 2-8 m/s and entered at their
edge (ArduPilot's value: +4 % / -1 %; kept for the reason, not the gain). (3) Starting at (50, 50)
heading away from the core, the netto (0.95 m/s at most) never clears 0.7 m/s + the expected sink of
the thermalling turn and ArduSoar glides away (-648 J/kg): the turn (30 deg at 9.6 m/s) sinks
1.02 m/s, so no ``vspeed`` >= 0 catches it (0.4 glides away as well; on the training flight 0.4:
+5 % / -1 %).

On model v2 (EasyGlider, LADAC polar) ardusoar gains 4784 J/kg (6-DOF) / 5218 (3-DOF) on the paper's
training flight, its EKF ending on the true centre; with ``measurement="updraft"`` 4977 / 5245. Both
airspeeds (cruise and thermalling) follow ``AirspeedHold.target_speed``, minimum sink within the
stall margin [C].

Tags: [P] the source paper (Aerospace 10(10):895, 2023), [C] a choice of this controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from soarbench.baselines.centring_rule import AirspeedHold, LevelPolar, level_polar, turn_direction
from soarbench.controllers import Observation
from soarbench.model.airframe import GRAVITY
from soarbench.model.plant import ROLL_LIMIT
from soarbench.scenarios import Scenario

ARDUPILOT_RATE_HZ = 50.0  # ArduPlane's update_soaring task rate (ArduPlane/Plane.cpp scheduler table)
_IDENTITY = np.eye(4)
_DIAGONAL = np.diag_indices(4)


# ---------------------------------------------------------------------------------------------------
# The thermal EKF
# ---------------------------------------------------------------------------------------------------

def bell_updraft(state: np.ndarray, x: float, y: float) -> tuple[float, np.ndarray]:
    """Bell-model updraft (m/s) at (x, y) for state [W, R, x_c, y_c], and its Jacobian d w / d state."""
    strength, radius, xc, yc = state
    dx, dy = x - xc, y - yc
    r2 = dx * dx + dy * dy
    shape = math.exp(-r2 / (radius * radius))
    w = strength * shape
    jacobian = np.array([
        shape,  # dw/dW
        2.0 * w * r2 / radius**3,  # dw/dR
        2.0 * w * dx / radius**2,  # dw/dx_c: moving the centre towards the glider raises w
        2.0 * w * dy / radius**2,  # dw/dy_c
    ])
    return w, jacobian


@dataclass
class ThermalEKF:
    """Extended Kalman filter over X = [W (m/s), R (m), x_c (m), y_c (m)] (module docstring).

    ``q`` is the diagonal of the process-noise covariance per update, ``r`` the measurement-noise
    variance (m^2/s^2), ``min_radius`` the floor on R (m).
    """

    x: np.ndarray
    P: np.ndarray
    q: np.ndarray
    r: float
    min_radius: float = 40.0

    @classmethod
    def start(cls, strength: float, radius: float, xc: float, yc: float, covariance: np.ndarray,
              q: np.ndarray, r: float, min_radius: float = 40.0) -> ThermalEKF:
        return cls(x=np.array([strength, max(radius, min_radius), xc, yc], dtype=float),
                   P=np.diag(np.asarray(covariance, dtype=float)), q=np.asarray(q, dtype=float),
                   r=float(r), min_radius=float(min_radius))

    def predict(self, drift_x: float = 0.0, drift_y: float = 0.0) -> None:
        """Time update: the thermal is static apart from an optional drift (m); P grows by Q."""
        self.x[2] += drift_x
        self.x[3] += drift_y
        self.P[_DIAGONAL] += self.q

    def update(self, z: float, x: float, y: float) -> None:
        """Fuse one netto-vario reading ``z`` (m/s) taken at (x, y) (m)."""
        predicted, h = bell_updraft(self.x, x, y)
        ph = self.P @ h
        innovation_var = float(h @ ph) + self.r
        gain = ph / innovation_var
        innovation = z - predicted
        self.x = self.x + gain * innovation
        self.x[1] = max(self.x[1], self.min_radius)  # ArduPilot keeps R above a floor, too
        # Joseph form: stays symmetric positive definite even for a poor linearisation
        i_kh = _IDENTITY - np.outer(gain, h)
        self.P = i_kh @ self.P @ i_kh.T + self.r * np.outer(gain, gain)
        self.P = 0.5 * (self.P + self.P.T)

    def fuse(self, z: float, start: tuple[float, float], end: tuple[float, float], updates: int = 1,
             drift: tuple[float, float] = (0.0, 0.0)) -> None:
        """Fuse a netto reading ``z`` (m/s) averaged along the segment ``start`` -> ``end`` (m).

        ArduPilot runs predict + update every 20 ms (``updates`` = 50 per 1 s step, each with its
        per-update Q and R). soarbench's vario gives one 1 s mean, so it is fused as ``updates``
        readings of that mean placed evenly along the segment; ``updates`` = 1 fuses it once at the
        midpoint. ``drift`` (m) is the thermal's displacement over the step, spread over the updates.
        The many small updates re-linearise the bell model between them, which one large update
        cannot: from ArduPilot's coarse initial guess they converge far more reliably (module
        docstring), at the price of trusting each second's reading as 50 readings (per second the
        filter assumes a noise of 0.45 / sqrt(50) = 0.064 m/s).
        """
        for k in range(updates):
            f = (k + 0.5) / updates
            self.predict(drift[0] / updates, drift[1] / updates)
            self.update(z, start[0] + f * (end[0] - start[0]), start[1] + f * (end[1] - start[1]))

    @property
    def strength(self) -> float:
        return float(self.x[0])

    @property
    def radius(self) -> float:
        return float(self.x[1])

    @property
    def centre(self) -> tuple[float, float]:
        return float(self.x[2]), float(self.x[3])


# ---------------------------------------------------------------------------------------------------
# Guidance
# ---------------------------------------------------------------------------------------------------

def wrap(angle: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def orbit_bank(x: float, y: float, heading: float, airspeed: float, centre: tuple[float, float],
               radius: float, direction: int, k_orbit: float = 2.0, k_course: float = 0.4) -> float:
    """Bank (rad) that flies a circle of ``radius`` (m) about ``centre``; ``direction`` +1 right, -1 left.

    Vector-field orbit following (Beard & McLain 2012, sec. 10.3): the commanded course points along
    the tangent, turned inwards by atan(k_orbit (dist - radius)/radius) when outside the circle and
    outwards when inside; the bank is the circle's feed-forward atan(V^2/(g r)) plus ``k_course`` times
    the course error (rad per rad). Flown in the frame of the air mass: the heading is the course
    there, and the caller moves ``centre`` with the wind (a thermal drifts with it).
    """
    dx, dy = x - centre[0], y - centre[1]
    distance = math.hypot(dx, dy)
    bearing = math.atan2(dy, dx)  # of the glider from the centre, from north towards east
    course = bearing + direction * (0.5 * math.pi + math.atan(k_orbit * (distance - radius) / radius))
    # course error counted in the orbit's turning sense, in [-pi/2, 3pi/2): turning the orbit's way
    # by up to 270 deg is preferred to reversing the turn (a reversal at 1 Hz costs a whole orbit)
    error = (direction * (course - heading) + 0.5 * math.pi) % (2.0 * math.pi) - 0.5 * math.pi
    feed_forward = direction * math.atan(airspeed**2 / (GRAVITY * radius))
    return float(np.clip(feed_forward + direction * k_course * error, -ROLL_LIMIT, ROLL_LIMIT))


# ---------------------------------------------------------------------------------------------------
# The controller
# ---------------------------------------------------------------------------------------------------

Measurement = Literal["vario", "updraft"]
Point = tuple[float, float]  # (north, east), m


class ArduSoarEKF:
    """ArduSoar-style thermalling: netto vario -> thermal EKF -> circle the estimated centre.

    All parameters are in SI units with angles in rad; the module docstring says what each ArduPilot
    parameter mirrors and where its default comes from. The others [C]:

    * ``measurement``: "vario" (netto from the TE vario, default) or "updraft" (the true updraft);
    * ``radius_fraction``: circle at least this fraction of R_est (0: ArduPilot's bank-defined
      radius; 0.5, the "R/2" circle, gains 17 % (6-DOF) / 22 % (3-DOF) less on the paper's training
      flight, model v2);
    * ``lead`` = 0.5 s: the orbit law acts on the position predicted this far into the 1 s hold;
    * ``k_orbit`` = 2 (course turned 45 deg inwards at half a radius outside the circle) and
      ``k_course`` = 0.4 rad of bank per rad of course error: the 1 Hz loop stays below its deadbeat
      gain (a bank change of 1 rad turns the course 1.4-1.8 rad in the next second at 9 m/s);
    * ``estimate_wind``, ``wind_time_constant`` = 3 s: the wind estimate (module docstring).
    """

    name = "ardusoar"
    version = "1"

    def __init__(self, measurement: Measurement = "vario", vspeed: float = 0.7,
                 q1: float = 0.001, q2: float = 0.03, r: float = 0.45,
                 dist_ahead: float = 5.0, min_thermal_s: float = 20.0, min_cruise_s: float = 10.0,
                 thermal_bank: float = math.radians(30.0), radius_fraction: float = 0.0,
                 initial_radius: float = 80.0, initial_strength_std: float = 2.0,
                 initial_radius_std: float = 20.0, initial_position_std: float = 20.0,
                 min_radius: float = 40.0, lead: float = 0.5, k_orbit: float = 2.0,
                 k_course: float = 0.4, updates_per_step: int = int(ARDUPILOT_RATE_HZ),
                 thermal_airspeed: float | None = None, estimate_wind: bool = True,
                 wind_time_constant: float = 3.0) -> None:
        if measurement not in ("vario", "updraft"):
            raise ValueError(f"measurement must be 'vario' or 'updraft', got {measurement!r}")
        if not 0.0 < thermal_bank < ROLL_LIMIT:
            raise ValueError("thermal_bank must be in (0, ROLL_LIMIT)")
        self.measurement = measurement
        self.vspeed, self.q1, self.q2, self.r = vspeed, q1, q2, r  # m/s, m/s, m, m/s (standard deviations)
        self.dist_ahead, self.min_thermal_s, self.min_cruise_s = dist_ahead, min_thermal_s, min_cruise_s
        self.thermal_bank, self.radius_fraction = thermal_bank, radius_fraction
        self.initial_radius, self.initial_strength_std = initial_radius, initial_strength_std
        self.initial_radius_std, self.initial_position_std = initial_radius_std, initial_position_std
        self.min_radius, self.lead, self.k_orbit, self.k_course = min_radius, lead, k_orbit, k_course
        self.updates_per_step = int(updates_per_step)
        self.thermal_airspeed = thermal_airspeed  # m/s; None: AirspeedHold.target_speed(ROLL_LIMIT)
        self.estimate_wind, self.wind_time_constant = bool(estimate_wind), float(wind_time_constant)  # -, s
        self.polar: LevelPolar | None = None
        self.hold: AirspeedHold | None = None

    # -- episode ------------------------------------------------------------------------------------

    def reset(self, scenario: Scenario, seed: int) -> None:
        self.polar = level_polar(scenario.airframe)
        self.hold = AirspeedHold(self.polar)
        self.v_thermal = (self.thermal_airspeed if self.thermal_airspeed is not None
                          else self.hold.target_speed(ROLL_LIMIT))
        self.mode = "cruise"
        self.ekf: ThermalEKF | None = None
        self.direction = 1
        self.roll_cmd = 0.0
        self.previous: Observation | None = None
        self.cruise_since: float | None = None  # None: no thermal yet, entry allowed at once
        self.thermal_since = 0.0
        self.thermal_start_altitude = 0.0
        self.target = (0.0, 0.0)  # low-passed EKF centre, m
        self.climb_filtered = 0.0  # orbit-filtered climb rate, m/s
        self.wind = (0.0, 0.0)  # estimated horizontal wind (north, east), m/s
        self.history: list[dict[str, float]] = []  # per step: what the controller believed (for tests/plots)

    # -- measurement --------------------------------------------------------------------------------

    def expected_sink(self) -> float:
        """Still-air sink (m/s) of the thermalling turn: SOAR_THML_BANK at the thermalling airspeed
        (ArduPilot's ``Variometer::get_exp_thermalling_sink``)."""
        assert self.polar is not None
        return self.polar.sink(self.v_thermal, self.thermal_bank)

    def netto(self, observation: Observation) -> tuple[float, Point, Point] | None:
        """(z, start, end): the netto reading (m/s) and the segment (m) it describes, or None at t = 0.

        The vario netto is the mean over the last step, so its segment is the step's chord; the
        ``updraft`` option is a point value at the glider (start = end).
        """
        previous = self.previous
        if previous is None or observation.time <= previous.time:
            return None  # no step flown yet: the runner's first energy_rate is a placeholder 0
        here = (observation.x, observation.y)
        if self.measurement == "updraft":
            return observation.updraft, here, here
        assert self.polar is not None
        # the TE vario averages over the step: so does the sink, from its values at the two ends
        sink = 0.5 * (self.polar.sink(previous.airspeed, previous.roll)
                      + self.polar.sink(observation.airspeed, observation.roll))
        return observation.energy_rate + sink, (previous.x, previous.y), here

    # -- decision -----------------------------------------------------------------------------------

    def update_wind(self, observation: Observation) -> None:
        """Low-pass estimate of the horizontal wind (m/s): GPS displacement minus air displacement.

        Over a 1 s step the air-relative track is an arc of the mean airspeed whose chord points along
        the mean heading and is shortened by sinc(dpsi/2); the wind is what the GPS displacement
        adds to it [C: ArduPilot takes the AHRS wind estimate; soarbench's observation has none].
        The flight-path angle and sideslip are neglected (cos 3 deg = 0.9986).
        """
        previous = self.previous
        if previous is None or observation.time <= previous.time:
            return
        dt = observation.time - previous.time
        turn = wrap(observation.heading - previous.heading)
        mid_heading = previous.heading + 0.5 * turn
        chord = math.sin(0.5 * turn) / (0.5 * turn) if abs(turn) > 1e-9 else 1.0
        air = 0.5 * (previous.airspeed + observation.airspeed) * dt * chord
        wind_x = (observation.x - previous.x - air * math.cos(mid_heading)) / dt
        wind_y = (observation.y - previous.y - air * math.sin(mid_heading)) / dt
        alpha = dt / (self.wind_time_constant + dt)
        self.wind = (self.wind[0] + alpha * (wind_x - self.wind[0]),
                     self.wind[1] + alpha * (wind_y - self.wind[1]))

    def thermalling_radius(self, airspeed: float) -> float:
        """Radius (m) of the circle flown: max(radius_fraction R_est, V^2/(g tan SOAR_THML_BANK))."""
        r_bank = airspeed**2 / (GRAVITY * math.tan(self.thermal_bank))
        r_est = self.ekf.radius if self.ekf is not None else 0.0
        return max(self.radius_fraction * r_est, r_bank)

    def new_filter(self, strength: float, x: float, y: float, heading: float) -> ThermalEKF:
        """The EKF as THERMAL mode starts it for a glider at (x, y) (m) flying ``heading`` (rad):
        W = ``strength`` (m/s, the netto that triggered), R = INITIAL_THERMAL_RADIUS, the centre
        SOAR_DIST_AHEAD ahead, this controller's initial covariance and noises."""
        xc = x + self.dist_ahead * math.cos(heading)
        yc = y + self.dist_ahead * math.sin(heading)
        q = np.array([self.q1**2, self.q2**2, self.q2**2, self.q2**2])
        covariance = np.array([self.initial_strength_std**2, self.initial_radius_std**2,
                               self.initial_position_std**2, self.initial_position_std**2])
        return ThermalEKF.start(strength, self.initial_radius, xc, yc, covariance, q, self.r**2,
                                self.min_radius)

    def _enter(self, observation: Observation, z: float) -> None:
        self.mode = "thermal"
        self.direction = turn_direction(observation.tau)
        self.ekf = self.new_filter(z, observation.x, observation.y, observation.heading)
        self.target = self.ekf.centre
        self.thermal_since = observation.time
        self.thermal_start_altitude = observation.altitude
        self.climb_filtered = 0.0

    def act(self, observation: Observation) -> tuple[float, float]:
        assert self.hold is not None and self.polar is not None, "reset() first"
        reading = self.netto(observation)
        self.update_wind(observation)
        dt = 1.0 if self.previous is None else max(observation.time - self.previous.time, 1e-6)
        expected_sink = self.expected_sink()

        if self.mode == "cruise" and reading is not None:
            rested = self.cruise_since is None or observation.time - self.cruise_since >= self.min_cruise_s
            if rested and reading[0] - expected_sink > self.vspeed:
                self._enter(observation, reading[0])

        if self.mode == "thermal":
            assert self.ekf is not None
            if reading is not None:
                # the thermal drifts with the wind (soarbench's convention; ArduPilot scales the
                # drift by climb / W); the circled target moves with it, so the orbit is flown in the air
                drift = (self.wind[0] * dt, self.wind[1] * dt) if self.estimate_wind else (0.0, 0.0)
                self.target = (self.target[0] + drift[0], self.target[1] + drift[1])
                self.ekf.fuse(*reading, self.updates_per_step, drift)
            radius = self.thermalling_radius(self.v_thermal)
            # ArduPilot low-passes the EKF centre with cutoff 1/(3 tau) Hz, tau the circling period
            period = 2.0 * math.pi * radius / max(observation.airspeed, 1.0)
            time_constant = 3.0 * period / (2.0 * math.pi)
            alpha = dt / (time_constant + dt)
            cx, cy = self.ekf.centre
            self.target = (self.target[0] + alpha * (cx - self.target[0]),
                           self.target[1] + alpha * (cy - self.target[1]))
            self.climb_filtered += alpha * (observation.climb_rate - self.climb_filtered)
            thermalability = self.ekf.strength * math.exp(-(radius / self.ekf.radius) ** 2) - expected_sink
            if observation.time - self.thermal_since >= self.min_thermal_s and (
                    thermalability < self.vspeed or self.climb_filtered < 0.0
                    or observation.altitude < self.thermal_start_altitude):
                self.mode, self.cruise_since = "cruise", observation.time
            else:
                self.roll_cmd = self._circle(observation, radius)
        if self.mode == "cruise":
            self.roll_cmd = 0.0

        self.history.append(self._belief(observation, reading))
        self.previous = observation
        # cruise at the wings-level target (minimum sink within the stall margin), thermal at one
        # airspeed (ArduPilot: SOAR_THML_ARSPD)
        target = self.v_thermal if self.mode == "thermal" else self.hold.target_speed(0.0)
        return self.hold.command(observation.airspeed, self.roll_cmd, dt, target)

    def _circle(self, observation: Observation, radius: float) -> float:
        # predict where the glider will be `lead` s into the hold, turning as it does now
        rate = GRAVITY * math.tan(observation.roll) / max(observation.airspeed, 1.0)
        heading = observation.heading + rate * self.lead
        mid_heading = observation.heading + 0.5 * rate * self.lead
        x = observation.x + observation.airspeed * self.lead * math.cos(mid_heading)
        y = observation.y + observation.airspeed * self.lead * math.sin(mid_heading)
        return orbit_bank(x, y, heading, observation.airspeed, self.target, radius, self.direction,
                          self.k_orbit, self.k_course)

    def _belief(self, observation: Observation, reading: tuple[float, ...] | None) -> dict[str, float]:
        ekf = self.ekf
        nan = math.nan
        return {
            "time": observation.time, "thermal": float(self.mode == "thermal"),
            "netto": nan if reading is None else reading[0],
            "W": nan if ekf is None else ekf.strength, "R": nan if ekf is None else ekf.radius,
            "xc": nan if ekf is None else ekf.centre[0], "yc": nan if ekf is None else ekf.centre[1],
            "target_x": self.target[0], "target_y": self.target[1],
            "wind_x": self.wind[0], "wind_y": self.wind[1],
        }

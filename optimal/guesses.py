"""Initial guesses for the references: simple flights rolled out through the simulator's own ``Plant.step``.

A multiple-shooting NLP converges from a guess whose nodes already satisfy the dynamics, and to the
local optimum nearest to it. The guesses are therefore real flights of simple controllers, flown in
the same plant as the reference (so every continuity constraint holds exactly at the start):

* ``circling``: fixed attitude (theta, phi) for the whole flight, the paper's third agent [P];
* controller flights: the flight of the registered ``pilot-centring`` controller (not privileged,
  not learnt), flown by the harness in the same air. The trained agents are left out, so that a
  reference does not depend on which training seed was selected; the global search before IPOPT
  (:func:`soarbench.optimal.references.global_search`) and ``soarbench optimal --improve`` (every stored
  controller flight above a reference is a start) cover what they find;
* ``centring``: a clairvoyant orbit follower that knows where each thermal is (the references see the
  air anyway): it flies the vector field of Beard & McLain, *Small Unmanned Aircraft* (2012),
  sec. 10.2, eq. 10.6,

      chi_d = varphi + lambda (pi/2 + atan(k (d - rho) / rho)),

  (varphi the bearing of the glider seen from the thermal centre, d its distance, rho the orbit
  radius, lambda = +1 clockwise / right turn, -1 anticlockwise), with a proportional course loop on
  the bank plus the steady-turn feed-forward atan(V^2 / (g rho)).

* ``tracking``: the 6-DOF flying a point-mass path (the airframe reference's) through the interface, by
  pursuit (:func:`tracking_guess`): a start for an interface re-solve where the airframe reference gains
  more than the interface one (``soarbench.optimal.references.improve_interface_references``).

Each guess is labelled (``"centring-R-thermal0-r8"``, ``"circling-L-30deg"``...) so that a result can
say which starts were tried. Turn direction: "R" = right = clockwise seen from above, phi > 0.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from soarbench.atmosphere import Air, DrydenTurbulence, thermals_of
from soarbench.flight import flight_path_of, inside_limits
from soarbench.model.airframe import GRAVITY
from soarbench.model.frames import body_to_ned
from soarbench.model.plant import PITCH_MAX, PITCH_MIN, READING_NAMES, ROLL_LIMIT, Fidelity, Plant, initial_state
from soarbench.scenarios import Scenario

log = logging.getLogger(__name__)

# Course-loop gain (rad of bank per rad of course error) and vector-field gain k [C]: a firm but
# not saturating response for a glider at ~8 m/s; the guesses only need to reach and hold the orbit.
# Registered controllers whose own flights join the pool [C]: a classic centring rule, nothing trained
# (module docstring), so the references do not move when the agents are retrained or reselected.
GUESS_CONTROLLERS = ("pilot-centring",)
COURSE_GAIN = 1.2
FIELD_GAIN = 2.0


@dataclass(frozen=True)
class Guess:
    """A flight to start an NLP from: its label, turn direction and the rolled-out trajectory.

    Attributes:
        label: what was flown.
        direction: +1 right (clockwise from above), -1 left, 0 wings level.
        commands: (theta_cmd, phi_cmd) in rad, shape (2, N).
        states: plant states at the nodes, shape (n_state, N + 1).
        energy: specific energy g h + V^2/2 at the nodes (J/kg), shape (N + 1,).
        feasible: every node within the episode's limits (altitude, airspeed).
    """

    label: str
    direction: int
    commands: np.ndarray
    states: np.ndarray
    energy: np.ndarray
    feasible: bool

    @property
    def energy_gain(self) -> float:
        return float(self.energy[-1] - self.energy[0])


def thermal_centres(scenario: Scenario) -> list[tuple[float, float, float, float]]:
    """(x0, y0, drift_north, drift_east) of every thermal in the scenario's air (m, m/s)."""
    centres = []
    for thermal in thermals_of(scenario.air):
        x0, y0 = thermal.centre(0.0)
        centres.append((float(x0), float(y0), *thermal.drift))
    return centres


def start_state(plant: Plant, scenario: Scenario) -> np.ndarray:
    s = scenario.start
    return initial_state(plant, scenario.air, s.x, s.y, s.h, s.airspeed, s.heading, s.roll, s.pitch)


def _heading_index(plant: Plant) -> int:
    return plant.index("yaw") if plant.fidelity is Fidelity.SIXDOF else plant.index("heading")


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def fly(plant: Plant, scenario: Scenario, policy, steps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Roll out ``policy(state, k) -> (theta_cmd, phi_cmd)`` through ``plant.native_step``.

    Returns (commands (2, N), states (n_state, N + 1)).
    """
    steps = scenario.steps if steps is None else steps
    air = scenario.air.parameter_vector()
    state = start_state(plant, scenario)
    states, commands = [state], []
    for k in range(steps):
        command = np.asarray(policy(state, k), dtype=float)
        state = np.asarray(plant.native_step(state, command, air), dtype=float).ravel()
        states.append(state)
        commands.append(command)
    return np.array(commands).T, np.array(states).T


def rolled_guess(plant: Plant, scenario: Scenario, label: str, direction: int,
                 commands: np.ndarray, states: np.ndarray) -> Guess:
    """A :class:`Guess` of flown ``commands`` (2, N) and their ``states`` (n_state, N + 1)."""
    air = scenario.air.parameter_vector()
    n = states.shape[1]
    readings = np.asarray(plant.batch_readings(n)(states, np.tile(air[:, None], (1, n))), dtype=float)
    energy = readings[READING_NAMES.index("energy")]
    airspeed = readings[READING_NAMES.index("airspeed")]
    finite = np.all(np.isfinite(states)) & np.isfinite(airspeed[1:])  # airspeed is a reading, not a state
    feasible = bool(np.all(inside_limits(scenario, states[plant.index("h"), 1:], airspeed[1:], finite,
                                         flight_path_of(plant, states[:, 1:]))))
    return Guess(label, direction, commands, states, energy, feasible)


def circling_guess(plant: Plant, scenario: Scenario, bank: float, pitch: float = PITCH_MAX) -> Guess:
    """Fixed attitude: theta_cmd = ``pitch``, phi_cmd = ``bank`` (rad) for the whole flight."""
    commands, states = fly(plant, scenario, lambda state, k: (pitch, bank))
    direction = int(np.sign(bank))
    side = {1: "R", -1: "L", 0: "level"}[direction]
    label = f"circling-{side}-{abs(math.degrees(bank)):.0f}deg" if direction else "wings-level"
    return rolled_guess(plant, scenario, label, direction, commands, states)


def centring_guess(plant: Plant, scenario: Scenario, thermal: int, direction: int, radius: float,
                   pitch: float = PITCH_MAX, bank_limit: float = ROLL_LIMIT) -> Guess:
    """Orbit thermal number ``thermal`` at ``radius`` m, turning right (+1) or left (-1)."""
    x0, y0, drift_n, drift_e = thermal_centres(scenario)[thermal]
    ix, iy, ipsi, it = plant.index("x"), plant.index("y"), _heading_index(plant), plant.index("t")
    air = scenario.air.parameter_vector()

    def policy(state: np.ndarray, k: int) -> tuple[float, float]:
        t = state[it]
        north, east = state[ix] - (x0 + drift_n * t), state[iy] - (y0 + drift_e * t)
        distance = math.hypot(north, east)
        bearing = math.atan2(east, north)  # of the glider, seen from the centre (from north to east)
        course = bearing + direction * (math.pi / 2 + math.atan(FIELD_GAIN * (distance - radius) / radius))
        speed = plant.read(state, air)["airspeed"]
        near = min(1.0, max(0.0, 2.0 - distance / radius))  # feed-forward fades in on the orbit
        feed_forward = direction * math.atan(speed**2 / (GRAVITY * radius)) * near
        bank = feed_forward + COURSE_GAIN * _wrap(course - state[ipsi])
        return pitch, max(-bank_limit, min(bank_limit, bank))

    commands, states = fly(plant, scenario, policy)
    side = "R" if direction > 0 else "L"
    return rolled_guess(plant, scenario, f"centring-{side}-thermal{thermal}-r{radius:.0f}", direction, commands, states)


def candidate_guesses(plant: Plant, scenario: Scenario, bank_limit: float = ROLL_LIMIT) -> list[Guess]:
    """Every simple flight the references may start from (module docstring), best energy first.

    Fixed-attitude circling at 15, 30 and 45 deg (capped at ``bank_limit``) both ways and wings level;
    for each thermal, orbits both ways at radii of 1.3x and 2x the tightest steady turn at 8 m/s
    and at 20 m.
    """
    guesses = [circling_guess(plant, scenario, 0.0)]
    for degrees in (15.0, 30.0, 45.0):
        bank = min(math.radians(degrees), bank_limit)
        for direction in (1, -1):
            guesses.append(circling_guess(plant, scenario, direction * bank))
    tightest = 8.0**2 / (GRAVITY * math.tan(bank_limit))
    for thermal in range(len(thermal_centres(scenario))):
        for radius in sorted({round(1.3 * tightest), round(2.0 * tightest), 20.0}):
            for direction in (1, -1):
                guesses.append(centring_guess(plant, scenario, thermal, direction, float(radius),
                                              bank_limit=bank_limit))
    if plant.fidelity is Fidelity.SIXDOF:
        flown = (controller_guess(plant, scenario, name) for name in GUESS_CONTROLLERS)
        guesses.extend(guess for guess in flown if guess is not None)
    # feasible flights first, then by energy gained
    return sorted(guesses, key=lambda g: (not g.feasible, -g.energy_gain))


def controller_guess(plant: Plant, scenario: Scenario, name: str) -> Guess | None:
    """The flight of registered controller ``name`` through the harness, re-flown through ``plant``.

    An episode that ends early is continued with its last command, so the guess spans the horizon. None
    (with a warning) where the controller flew no command at all (it failed to build or crashed): the
    reference then starts from the other flights; a controller's failure never stops a solve.
    """
    from soarbench.harness.runner import EpisodeTask, run_episode

    record = run_episode(EpisodeTask("guess", scenario, name, scenario.seed, plant.fidelity.value, 60.0))
    if "pitch_cmd" not in record.trajectory:
        log.warning("%s flew no command on %s (%s: %s); its flight is not a start", name, scenario.name,
                    record.status, record.message)
        return None
    pitch, roll = record.trajectory["pitch_cmd"][1:], record.trajectory["roll_cmd"][1:]
    flown = list(zip(pitch, roll, strict=True)) or [(PITCH_MAX, 0.0)]
    flown += [flown[-1]] * (scenario.steps - len(flown))
    commands, states = fly(plant, scenario, lambda state, k: flown[k])
    direction = int(np.sign(np.mean(commands[1]))) or 1
    return rolled_guess(plant, scenario, f"{name}-{'R' if direction > 0 else 'L'}", direction, commands, states)


def mean_air(scenario: Scenario) -> Scenario:
    """``scenario`` with its turbulence taken out: the same start, thermals and mean wind.

    A flight through Dryden gusts starts from this deterministic flight's optimum (continuation): the
    simple flights of the pool all fly a fixed pitch, and through gusts alone (paper-t6) every one of
    them ends below the floor or outside the airspeed limits (seed 0: the best loses 713 J/kg).
    """
    calm = tuple(c for c in scenario.air.components if not isinstance(c, DrydenTurbulence))
    # seed 0: without turbulence the seed draws nothing, and every seed's mean air is then one flight
    # (one digest), solved once for all of them
    return dataclasses.replace(scenario, name=f"{scenario.name} (mean air)", air=Air(calm), seed=0)


# Pursuit gains of the tracking guess [C]: (rad of bank per rad of heading error, seconds ahead on the
# path aimed at). Each pair is flown and the best flight kept; no single pair is best everywhere (the
# general suite's Dryden seeds: bell-dryden-light seed 0 best with (0.5, 1 s), gedeon-dryden-light seed 1
# with (1.0, 2 s)).
TRACKING_GAINS = ((0.5, 1.0), (0.5, 2.0), (1.0, 1.0), (1.0, 2.0), (1.5, 1.0), (1.5, 2.0))


def tracking_guess(plant: Plant, scenario: Scenario, path: np.ndarray, controls: np.ndarray,
                   interval: float, gains: tuple[tuple[float, float], ...] = TRACKING_GAINS) -> Guess | None:
    """The best flight of ``plant`` (6-DOF) along a 3-DOF point-mass path, through the (theta, phi) interface.

    ``path``: the point mass's (x, y, h, V, gamma, chi) at its nodes (6, M+1); ``controls``: its
    (alpha, bank) per ``interval`` s (2, M), spanning the horizon. Each 1 s hold commands the path's pitch
    at the hold's middle, theta from alpha, gamma and bank mu by the kinematic identity for beta = 0
    (Stevens & Lewis, eq. 2.4-6, as :mod:`soarbench.model.pointmass`), and its bank mu plus a gain times
    the heading error towards where the path is a lead time ahead (pursuit guidance). The glider's lags
    and the gusts' chaos make it drift off the path, and the pursuit brings it back. Every (gain, lead)
    pair of ``gains`` is flown; the best flight within the episode's limits is returned, None if none
    stays within them.
    """
    alpha, bank = controls
    gamma = path[4, :-1]
    pitch = np.arcsin(np.cos(alpha) * np.sin(gamma) + np.sin(alpha) * np.cos(gamma) * np.cos(bank))
    x, y, yaw = plant.index("x"), plant.index("y"), plant.index("yaw")
    last_node, last_control = path.shape[1] - 1, controls.shape[1] - 1

    def pursuit(gain: float, lead: float):
        def policy(state: np.ndarray, k: int) -> tuple[float, float]:
            ahead = min(int(round((k + lead) / interval)), last_node)
            now = min(int(round((k + 0.5) / interval)), last_control)
            error = _wrap(math.atan2(path[1, ahead] - state[y], path[0, ahead] - state[x]) - state[yaw])
            return (float(np.clip(pitch[now], PITCH_MIN, PITCH_MAX)),
                    float(np.clip(bank[now] + gain * error, -ROLL_LIMIT, ROLL_LIMIT)))
        return policy

    best = None
    for gain, lead in gains:
        commands, states = fly(plant, scenario, pursuit(gain, lead))
        direction = int(np.sign(np.mean(commands[1]))) or 1
        guess = rolled_guess(plant, scenario, f"tracking-{'R' if direction > 0 else 'L'}-k{gain:g}-lead{lead:g}s",
                             direction, commands, states)
        if guess.feasible and (best is None or guess.energy_gain > best.energy_gain):
            best = guess
    return best


def point_mass_path(plant: Plant, scenario: Scenario, commands: np.ndarray,
                    interval: float) -> tuple[np.ndarray, np.ndarray]:
    """The 6-DOF flight of ``commands`` (2, N) seen as the 3-DOF point mass, on a grid of ``interval`` s.

    The converse of :func:`tracking_guess`: a start for the airframe NLP from the interface reference's
    flight. At each 1 s node the air-relative velocity, V (cos alpha cos beta, sin beta, sin alpha cos beta)
    in body axes, turned to north-east-down by the attitude, gives the flight-path angle gamma and the
    heading chi; between nodes every quantity is interpolated linearly (chi unwrapped). The controls are
    the flight's alpha and bank (mu = phi, as the point mass takes it) at each interval's middle.

    Returns (x, y, h, V, gamma, chi) at the grid's nodes (6, M+1) and (alpha, bank) per interval (2, M).
    """
    _, states = fly(plant, scenario, lambda state, k: commands[:, k])
    n = states.shape[1]
    air = scenario.air.parameter_vector()
    readings = np.asarray(plant.batch_readings(n)(states, np.tile(air[:, None], (1, n))), dtype=float)
    v, alpha, beta, roll, pitch, yaw = (readings[READING_NAMES.index(name)]
                                        for name in ("airspeed", "alpha", "beta", "roll", "pitch", "yaw"))
    body = np.array([np.cos(alpha) * np.cos(beta), np.sin(beta), np.sin(alpha) * np.cos(beta)])
    ned = np.array([np.asarray(ca.DM(body_to_ned(roll[k], pitch[k], yaw[k])), dtype=float) @ body[:, k]
                    for k in range(n)]).T
    gamma = np.arcsin(np.clip(-ned[2], -1.0, 1.0))
    chi = np.unwrap(np.arctan2(ned[1], ned[0]))
    seconds = np.arange(n, dtype=float)
    nodes = np.arange(int(round(scenario.horizon / interval)) + 1) * interval
    middles = nodes[:-1] + interval / 2
    rows = (states[plant.index("x")], states[plant.index("y")], states[plant.index("h")], v, gamma, chi)
    path = np.array([np.interp(nodes, seconds, row) for row in rows])
    controls = np.array([np.interp(middles, seconds, alpha), np.interp(middles, seconds, roll)])
    return path, controls


def pick_starts(guesses: list[Guess], count: int) -> list[Guess]:
    """The first ``count`` of ``guesses`` (best first, as :func:`candidate_guesses` sorts them), alternating
    turn directions so that both are always tried."""
    by_direction: dict[int, list[Guess]] = {}
    for guess in guesses:
        by_direction.setdefault(guess.direction, []).append(guess)
    order: list[Guess] = []
    turning = [d for d in (1, -1) if d in by_direction]
    rank = 0
    while len(order) < len(guesses):
        added = False
        for d in turning:
            if rank < len(by_direction[d]):
                order.append(by_direction[d][rank])
                added = True
        rank += 1
        if not added:
            break
    order.extend(g for g in by_direction.get(0, []))
    return order[:count]

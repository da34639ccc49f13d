"""Interface-optimal reference: the best 1 s (theta_cmd, phi_cmd) sequence through the 6-DOF plant.

The tightest ceiling of SPEC 2: the same action interface as every agent, flown through the very
``Plant.step`` Function the environment steps (closed-loop 6-DOF with the PID autopilot, 50 RK4
sub-steps per 1 s hold). Direct multiple shooting (Bock & Plitt 1984; CasADi's ``direct_multiple_shooting``
example), one node per command:

    maximise   E(x_N) - E(x_0),            E = g h + V_air^2 / 2            (Plant.readings)
    over       u_0 .. u_{N-1} in [PITCH_MIN, PITCH_MAX] x [-ROLL_LIMIT, ROLL_LIMIT]   (rad)
               x_1 .. x_N
    subject to x_{k+1} = step(x_k, u_k, air)                     k = 0 .. N-1  (continuity)
               h_k >= min_altitude + margin,                     k = 1 .. N
               min_airspeed + margin <= V_k <= max_airspeed - margin,  k = 1 .. N

with N = horizon / 1 s and x_0 the scenario's start state. These are the environment's episode
limits [P] checked where the environment checks them (after every step); ``margin`` (1 cm, 1 cm/s)
keeps the re-simulated flight strictly inside them despite IPOPT's constraint tolerance. The time
state is not a decision variable: t_k = t_0 + k s exactly.

Scaling: states are optimised as x / s with s = 100 m for positions and altitude, 10 m/s for the
forward body velocity, 1 m/s for the others, 1 rad / 1 rad/s for attitude and rates and 0.1 rad for
the PID integrators, so every variable and continuity residual is O(1); the objective is dE / 100 J/kg.

Honesty: the NLP is solved from several starts (real flights of simple controllers in the same plant,
both turn directions, :mod:`soarbench.optimal.guesses`); every converged command sequence is re-simulated
through ``Plant.step`` from x_0 and the re-simulated energy is what is reported, with its gap to the
NLP's. Every iterate is flown too (:class:`_BestFlight`, milliseconds against ~1 s per iteration): where
IPOPT stops at its iteration cap, or converges below a flight it passed, the best iterate's flight is the
start's result, labelled as such. The result is a local optimum: another controller that beats it shows
the reference is wrong.

Through turbulence the flight is chaotic (``COMMAND_MARGIN``), so a KKT point certifies nothing that
its flight does not: there the reference is the best *flight* among IPOPT's iterates [C]. Every
iterate's commands are flown through ``Plant.step`` as they are found (:class:`_BestFlight`;
paper-t6: 0.13 s of CPU per flight, 100 steps at 1.25 ms, against ~1.5 s per limited-memory
iteration), and the best one that stays within the limits is reported, whether or not IPOPT
converged: a command sequence that really flies that energy, so a lower bound of the interface
ceiling, labelled with the iterate it came from.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Sequence

import casadi as ca
import numpy as np

from soarbench.atmosphere import Air, DrydenTurbulence
from soarbench.flight import COMMAND_HIGH, COMMAND_LOW, flight_path_of, inside_limits, limit_bounds
from soarbench.model.plant import READING_NAMES, Fidelity, Plant, make_plant, realisation_step
from soarbench.optimal._compile import NLP_BUILD_NOTE, IterationWatch, compiled_nlpsol, openmp_maps, report
from soarbench.optimal.guesses import Guess, candidate_guesses, pick_starts, start_state
from soarbench.optimal.result import (
    CONVERGED,
    MAX_RELATIVE_DISCREPANCY,
    ReferenceResult,
    StartOutcome,
    Trajectory,
    check_not_interrupted,
    model_version,
)
from soarbench.scenarios import Scenario

# the NLP keeps this far inside the episode's limits (soarbench.flight.limit_bounds)
ALTITUDE_MARGIN = 0.01  # m
AIRSPEED_MARGIN = 0.01  # m/s
ENERGY_SCALE = 100.0  # J/kg per unit of the NLP objective
# rad. Through turbulence the flight is chaotic: paper-t6 seed 0's optimal commands, perturbed by 1e-10 rad,
# fly ~5 J/kg differently over 100 s, by 1e-8 rad ~100 J/kg (that optimum's NLP value 734.5 J/kg; its
# commands, clipped to the box where IPOPT's bound relaxation had left them ~1e-8 outside, flew 629.1).
# So its NLP keeps the commands this far inside the box, and every optimum is clipped before it is flown.
COMMAND_MARGIN = 1e-6

# Through turbulence a start first takes up to this many limited-memory (L-BFGS) iterations, then the
# exact-Hessian NLP continues from wherever they stopped [C]. The gusts make the Lagrangian's Hessian
# strongly indefinite, and with it IPOPT regularises and crawls: paper-t6 seed 0 from its mean air's
# optimum lost 773 -> 650 J/kg in 75 exact iterations (~4 s each), and hit the 300-iteration cap; L-BFGS
# reached a gain of +667 J/kg, nearly feasible, in 320 iterations (~1.5 s each).
TURBULENT_LIMITED_MEMORY_ITERATIONS = 400  # the airframe reference's (soarbench.optimal.airframe)
# The interface reference through turbulence: at most (limited-memory, exact) iterations per start [C].
# Model 3's paper-t6 seed 0 from the global search's flight (+685.6 J/kg), the NLP's own gain: +865 after 90
# limited-memory iterations (60 s), +869.7 after 400 (253 s); then +883.1 after 40 exact iterations (140 s),
# +884.2 after 60 (263 s), 4-5 s each. Every iterate is flown and the best flight kept, so the caps bound only
# how long a start climbs: ~4 min a start in place of ~25.
TURBULENT_INTERFACE_ITERATIONS = (100, 40)

_STATE_SCALE = {
    "x": 100.0, "y": 100.0, "h": 100.0, "u_body": 10.0, "v_body": 1.0, "w_body": 1.0,
    "roll": 1.0, "pitch": 1.0, "yaw": 1.0, "p": 1.0, "q": 1.0, "r": 1.0,
    "pitch_integral": 0.1, "roll_integral": 0.1,
}

# Safeguard box on the states [C]: far outside any flight this benchmark flies, inactive at every
# optimum (the result notes it if one is not), but it keeps IPOPT's trial points physical: without
# it the first iterations of a 100 s problem take steps of hundreds of (scaled) units into states
# where the step Function returns NaN, and need many more iterations to recover.
_SAFEGUARD = {
    "u_body": (2.0, 40.0), "v_body": (-10.0, 10.0), "w_body": (-10.0, 10.0),
    "roll": (-1.5, 1.5), "pitch": (-1.2, 1.2), "p": (-6.0, 6.0), "q": (-6.0, 6.0), "r": (-6.0, 6.0),
    "pitch_integral": (-1.0, 1.0), "roll_integral": (-1.0, 1.0),
}

_AIRSPEED = READING_NAMES.index("airspeed")
_ENERGY = READING_NAMES.index("energy")


def is_clairvoyant(scenario: Scenario) -> bool:
    """True when the air holds turbulence, whose realisation the reference sees in advance."""
    return any(isinstance(c, DrydenTurbulence) for c in scenario.air.components)


class _BestFlight:
    """The best flight among the iterates of one start: each iterate's commands, clipped, flown from x_0."""

    def __init__(self, nlp: _IntervalNLP, plant: Plant, scenario: Scenario, x0: np.ndarray) -> None:
        self.nlp, self.plant, self.scenario, self.x0 = nlp, plant, scenario, x0
        self.phase, self.iteration = "", 0
        self.best: tuple | None = None  # (flown gain, commands, trajectory, NLP gain, phase, iteration)

    def __call__(self, w: np.ndarray, objective: float) -> None:
        _, commands = self.nlp.unpack(w, self.x0)
        commands = in_box(commands)
        gain, inside, trajectory = fly_commands(self.plant, self.scenario, commands)
        if inside and (self.best is None or gain > self.best[0]):
            self.best = (gain, commands, trajectory, -objective * ENERGY_SCALE, self.phase, self.iteration)
        self.iteration += 1

    def solve(self, nlp: _IntervalNLP, phase: str, what: str = "", **arguments) -> dict:
        """``nlp.solver(**arguments)`` with every iterate flown (counted from 0 in each ``phase``)."""
        self.phase, self.iteration, nlp.iterations.watch = phase, 0, self
        try:
            return nlp.iterations.solve(nlp.solver, what, **arguments)
        finally:
            nlp.iterations.watch = None


class _IntervalNLP:
    """The multiple-shooting NLP of one plant and horizon, built and compiled once (module docstring).

    NLP parameters p = [x_0 (n_state), air parameters]; the start state and the air's numbers change
    without rebuilding. Decision vector w = [vec(Z) (free states x scale^-1 at nodes 1..N), vec(U)].
    """

    def __init__(self, plant: Plant, steps: int, hessian: str, openmp: bool, max_iter: int,
                 ipopt_options: tuple = (), realisation: Air | None = None) -> None:
        with openmp_maps(openmp):  # CasADi's 8 fallback warnings say nothing true of the compiled C
            self._build(plant, steps, hessian, openmp, max_iter, ipopt_options, realisation)

    def _build(self, plant: Plant, steps: int, hessian: str, openmp: bool, max_iter: int,
               ipopt_options: tuple, realisation: Air | None) -> None:
        self.plant, self.steps = plant, steps
        names = plant.state_names
        self.time_index = plant.index("t")
        self.free = [i for i, n in enumerate(names) if n != "t"]
        self.scale = np.array([_STATE_SCALE[names[i]] for i in self.free])
        nf, n = len(self.free), steps
        z = ca.MX.sym("z", nf, n)
        u = ca.MX.sym("u", 2, n)
        p = ca.MX.sym("p", plant.n_state + plant.n_air)
        x0, air = p[: plant.n_state], p[plant.n_state :]

        scale = ca.DM(self.scale)
        free_states = z * ca.repmat(scale, 1, n)
        times = x0[self.time_index] + ca.DM(np.arange(1, n + 1)).T
        rows = []
        for i in range(plant.n_state):  # reassemble full states with t inserted
            rows.append(times if i == self.time_index else free_states[self.free.index(i), :])
        nodes = ca.vertcat(*rows)  # x_1 .. x_N
        previous = ca.horzcat(x0, nodes[:, : n - 1])  # x_0 .. x_{N-1}
        air_columns = ca.repmat(air, 1, n)
        # through turbulence, the step of this one realisation with its winds called (realisation_step):
        # written out, its derivatives are ~120 MB of C that gcc -O1 cannot build within 10 GB
        hold = plant.step if realisation is None else realisation_step(plant, realisation)
        step = hold.map(n, "openmp") if openmp else hold.map(n)
        predicted = step(previous, u, air_columns)
        continuity = (free_states - predicted[self.free, :]) / ca.repmat(scale, 1, n)
        readings = plant.readings.map(n)(nodes, air_columns)
        energy0 = plant.readings(x0, air)[_ENERGY]
        objective = -(readings[_ENERGY, n - 1] - energy0) / ENERGY_SCALE

        self.n_w = nf * n + 2 * n
        nlp = {"x": ca.vertcat(ca.vec(z), ca.vec(u)), "p": p, "f": objective,
               "g": ca.vertcat(ca.vec(continuity), readings[_AIRSPEED, :].T)}
        options = {
            "ipopt.hessian_approximation": hessian,
            "ipopt.max_iter": max_iter,
            # converged: KKT error 1e-6 on O(1)-scaled variables, or 1e-4 held for 5 iterations (IPOPT's
            # "acceptable" level); the reported energy is always the re-simulated flight's own
            "ipopt.tol": 1e-6,
            "ipopt.acceptable_tol": 1e-4,
            "ipopt.acceptable_iter": 5,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            # multiple shooting with a good guess: start close to the boundary-free interior
            "ipopt.mu_strategy": "adaptive",
        }
        options.update({f"ipopt.{k}": v for k, v in ipopt_options})
        name = f"interface_{plant.fidelity.value}_{n}_{hessian.replace('-', '_')}"
        if realisation is not None:
            name += "_" + realisation_digest(realisation)
        # every iterate is seen: progress lines, and each is flown (_BestFlight, module docstring);
        # the generated C is the same with or without it
        self.iterations = IterationWatch(f"{name}_iterations", self.n_w, nf * n + n, plant.n_state + plant.n_air,
                                         ENERGY_SCALE)
        options["iteration_callback"] = self.iterations
        self.solver = compiled_nlpsol(name, nlp, options, openmp=openmp)
        self.readings = plant.readings
        self.n_free = nf

    def bounds(self, scenario: Scenario) -> dict[str, np.ndarray]:
        n, nf = self.steps, self.n_free
        lbz = np.full((nf, n), -np.inf)
        ubz = np.full((nf, n), np.inf)
        ih = self.free.index(self.plant.index("h"))
        h_low, v_low, v_high = limit_bounds(scenario, ALTITUDE_MARGIN, AIRSPEED_MARGIN)
        lbz[ih, :] = h_low / self.scale[ih]
        for name, (low, high) in _SAFEGUARD.items():
            i = self.free.index(self.plant.index(name))
            lbz[i, :], ubz[i, :] = low / self.scale[i], high / self.scale[i]
        # through turbulence the commands keep COMMAND_MARGIN inside the box: IPOPT relaxes bounds by ~1e-8,
        # and a flight clips its commands to the box, which a chaotic flight does not forgive
        margin = COMMAND_MARGIN if is_clairvoyant(scenario) else 0.0
        lbu = np.tile((COMMAND_LOW + margin)[:, None], (1, n))
        ubu = np.tile((COMMAND_HIGH - margin)[:, None], (1, n))
        lbg = np.concatenate([np.zeros(nf * n), np.full(n, v_low)])
        ubg = np.concatenate([np.zeros(nf * n), np.full(n, v_high)])
        return {
            "lbx": np.concatenate([lbz.ravel(order="F"), lbu.ravel(order="F")]),
            "ubx": np.concatenate([ubz.ravel(order="F"), ubu.ravel(order="F")]),
            "lbg": lbg, "ubg": ubg,
        }

    def pack(self, states: np.ndarray, commands: np.ndarray) -> np.ndarray:
        """Decision vector from full states at nodes 0..N (n_state, N+1) and commands (2, N)."""
        z = states[self.free, 1:] / self.scale[:, None]
        return np.concatenate([z.ravel(order="F"), in_box(commands).ravel(order="F")])

    def unpack(self, w: np.ndarray, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(full states at nodes 0..N, commands (2, N)) from the decision vector."""
        n, nf = self.steps, self.n_free
        z = w[: nf * n].reshape((nf, n), order="F") * self.scale[:, None]
        commands = w[nf * n :].reshape((2, n), order="F")
        states = np.empty((self.plant.n_state, n + 1))
        states[:, 0] = x0
        states[self.free, 1:] = z
        states[self.time_index, 1:] = x0[self.time_index] + np.arange(1, n + 1)
        return states, commands


_NLPS: dict[tuple, _IntervalNLP] = {}


def in_box(commands: np.ndarray) -> np.ndarray:
    """Commands (2, N) clipped to the plant's box, as a flight clips each one (soarbench.flight.clip_command)."""
    return np.clip(commands, COMMAND_LOW[:, None], COMMAND_HIGH[:, None])


def realisation_digest(air: Air) -> str:
    """Short hash of the air's numbers: names the NLP of one realisation."""
    return hashlib.sha256(air.parameter_vector().tobytes()).hexdigest()[:12]


def interface_nlp(plant: Plant, steps: int, hessian: str, openmp: bool, max_iter: int,
                  ipopt_options: tuple = (), realisation: Air | None = None) -> _IntervalNLP:
    """The interface NLP for this plant (by its cache key: plants are cached per air structure) and horizon
    (``steps`` nodes, 1 s apart); with a ``realisation``, the NLP of that air alone (:func:`realisation_step`).

    Built once per process for each key (:class:`_IntervalNLP`; the C compiled once per air structure and
    horizon, ~1-3 min, then read from the disk cache) and reused."""
    key = (plant.fidelity, plant.airframe, plant.settings, plant.air_structure, steps, hessian, openmp, max_iter,
           ipopt_options, None if realisation is None else realisation_digest(realisation))
    if key not in _NLPS:
        what = f"the interface NLP ({steps} nodes, {hessian} Hessian{', this seed' if realisation else ''})"
        report(f"building {what}: {NLP_BUILD_NOTE}")
        started = time.perf_counter()
        _NLPS[key] = _IntervalNLP(plant, steps, hessian, openmp, max_iter, ipopt_options, realisation)
        report(f"{what} ready after {time.perf_counter() - started:.0f} s")
    return _NLPS[key]


def resimulate(plant: Plant, scenario: Scenario, commands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fly ``commands`` (2, N) through ``plant.step`` from the start: (states (n, N+1), readings (r, N+1))."""
    air = scenario.air.parameter_vector()
    state = start_state(plant, scenario)
    states = [state]
    for k in range(commands.shape[1]):
        state = np.asarray(plant.native_step(state, commands[:, k], air), dtype=float).ravel()
        states.append(state)
    states_array = np.array(states).T
    n = states_array.shape[1]
    readings = np.asarray(plant.batch_readings(n)(states_array, np.tile(air[:, None], (1, n))), dtype=float)
    return states_array, readings


def fly_commands(plant: Plant, scenario: Scenario, commands: np.ndarray) -> tuple[float, bool, Trajectory]:
    """Fly ``commands`` (2, N) through ``plant.step`` from the start (:func:`resimulate`).

    Returns (energy gain in J/kg, whether the environment would let the flight run to the horizon
    (:func:`within_limits`), the trajectory at the nodes).
    """
    states, readings = resimulate(plant, scenario, commands)
    trajectory = Trajectory.from_arrays(
        t=states[plant.index("t")], x=states[plant.index("x")], y=states[plant.index("y")],
        h=states[plant.index("h")], airspeed=readings[_AIRSPEED], energy=readings[_ENERGY])
    gain = float(readings[_ENERGY, -1] - readings[_ENERGY, 0])
    return gain, within_limits(plant, scenario, states, readings), trajectory


def within_limits(plant: Plant, scenario: Scenario, states: np.ndarray, readings: np.ndarray) -> bool:
    """Whether the environment would let this flight run to the horizon: every state finite, nodes 1..N
    inside the altitude and airspeed limits and, in the point mass, its flight-path limit
    (:func:`soarbench.flight.inside_limits`) [P]."""
    airspeed = readings[_AIRSPEED, 1:]
    finite = np.all(np.isfinite(states)) & np.isfinite(airspeed)  # airspeed is a reading, not a state
    return bool(np.all(inside_limits(scenario, states[plant.index("h"), 1:], airspeed, finite,
                                     flight_path_of(plant, states[:, 1:]))))


def interface_optimal(scenario: Scenario, starts: int | Sequence[Guess] = 2, *,
                      hessian: str = "exact", max_iter: int = 300, openmp: bool = False,
                      ipopt_options: dict | None = None) -> ReferenceResult:
    """Best 1 s (theta_cmd, phi_cmd) sequence through the 6-DOF ``Plant.step`` (module docstring).

    Args:
        scenario: the flight (its air, start, horizon and limits); turbulence is seen in advance.
        starts: how many initial guesses to solve from (the best simple flights of
            :func:`soarbench.optimal.guesses.candidate_guesses`, alternating turn directions), or the guesses
            themselves (:class:`soarbench.optimal.guesses.Guess`, flown in the 6-DOF plant of this scenario).
        hessian: IPOPT's ``hessian_approximation``: ``"exact"`` (default: ~3x fewer iterations on
            these problems) or ``"limited-memory"``.
        max_iter: IPOPT iteration limit per start; through turbulence at most the exact phase's of
            :data:`TURBULENT_INTERFACE_ITERATIONS`.
        openmp: evaluate the nodes in parallel (OpenMP threads) inside the compiled NLP.
        ipopt_options: extra IPOPT options (without the ``ipopt.`` prefix), e.g. ``{"print_level": 5}``.

    Returns:
        A :class:`ReferenceResult` with kind ``"interface"``: the best converged start by
        re-simulated energy, or ``status="solver_failure"`` with IPOPT's status when none converged.
    """
    started = time.perf_counter()
    plant = make_plant(Fidelity.SIXDOF, scenario.air, scenario.airframe)
    steps = scenario.steps
    if isinstance(starts, int):
        if starts < 1:
            raise ValueError(f"starts must be >= 1, got {starts}")
        guesses = pick_starts(candidate_guesses(plant, scenario), starts)
    else:
        guesses = list(starts)
        if not guesses:
            raise ValueError("starts must name at least one guess")
    # one NLP per turbulence realisation (its winds called); one per air structure otherwise
    realisation = scenario.air if is_clairvoyant(scenario) else None
    extra = tuple(sorted((ipopt_options or {}).items()))
    rough_cap, exact_cap = TURBULENT_INTERFACE_ITERATIONS
    if realisation is not None:
        max_iter = min(int(max_iter), exact_cap)
    nlp = interface_nlp(plant, steps, hessian, bool(openmp), int(max_iter), extra, realisation)
    rough = None
    if realisation is not None and hessian == "exact":
        rough = interface_nlp(plant, steps, "limited-memory", bool(openmp), rough_cap, extra, realisation)
    x0 = start_state(plant, scenario)
    air = scenario.air.parameter_vector()
    parameters = np.concatenate([x0, air])
    bounds = nlp.bounds(scenario)
    energy0 = float(np.asarray(plant.readings(x0, air)).ravel()[_ENERGY])

    outcomes: list[StartOutcome] = []
    best: tuple | None = None
    last_status = ""
    for number, guess in enumerate(guesses, 1):
        if guess.commands.shape != (2, steps):
            raise ValueError(f"guess {guess.label!r} has {guess.commands.shape[1]} commands, the horizon needs {steps}")
        what = f"start {number}/{len(guesses)} ({guess.label}), "
        report(f"{what}from a flight of {guess.energy_gain:+.1f} J/kg")
        t0 = time.perf_counter()
        start, rough_iterations = nlp.pack(guess.states, guess.commands), 0
        flights = _BestFlight(nlp, plant, scenario, x0)
        if rough is not None:  # through turbulence: limited-memory iterations first, from wherever they stop
            start = np.asarray(flights.solve(rough, "limited-memory", f"{what}limited-memory ", x0=start,
                                             p=parameters, **bounds)["x"]).ravel()
            rough_status = str(rough.solver.stats().get("return_status", "unknown"))
            check_not_interrupted(rough_status, f"interface reference of {scenario.name}, start {guess.label}")
            rough_iterations = int(rough.solver.stats().get("iter_count", 0))
        arguments = dict(x0=start, p=parameters, **bounds)
        solution = flights.solve(nlp, hessian, what, **arguments)
        elapsed = time.perf_counter() - t0
        stats = nlp.solver.stats()
        status = str(stats.get("return_status", "unknown"))
        check_not_interrupted(status, f"interface reference of {scenario.name}, start {guess.label}")
        iterations = rough_iterations + int(stats.get("iter_count", -1))
        last_status = status
        candidate = None
        if realisation is None and status in CONVERGED:  # a KKT point, re-simulated (module docstring)
            states, commands = nlp.unpack(np.asarray(solution["x"]).ravel(), x0)
            commands = in_box(commands)  # flown as any flight flies them
            nlp_gain = float(np.asarray(plant.readings(states[:, -1], air)).ravel()[_ENERGY]) - energy0
            sim_gain, inside, trajectory = fly_commands(plant, scenario, commands)
            candidate = (sim_gain, status, iterations, nlp_gain, commands, inside, trajectory, "")
        # the best flight among the iterates: through turbulence the reference, in smooth air where IPOPT
        # stopped short (paper-t5 from the search's orbit: its iteration cap, iterates above the search's
        # flight) or converged below an iterate it passed
        if flights.best is not None and (candidate is None or not candidate[5] or flights.best[0] > candidate[0]):
            sim_gain, commands, trajectory, nlp_gain, phase, k = flights.best
            where = (f"best flown iterate: {phase} iteration {k} of start {guess.label}, IPOPT then ended with"
                     f" {status}; a flight of these commands, a lower bound of the ceiling, not a KKT point")
            candidate = (sim_gain, status, iterations, nlp_gain, commands, True, trajectory, where)
        if candidate is None:
            outcomes.append(StartOutcome(guess.label, guess.energy_gain, status, None, None, iterations, elapsed))
            continue
        outcomes.append(StartOutcome(guess.label, guess.energy_gain, status, candidate[3], candidate[0], iterations,
                                     elapsed))
        if best is None or candidate[0] > best[0]:
            best = candidate

    called = "; the best flight of a KKT point and the iterates" if realisation is None else \
        "; the realisation's winds called; the best flown iterate"
    if rough is not None:
        called += f"; first up to {rough_cap} limited-memory iterations, then up to {max_iter} exact"
    version = model_version(plant, f"interface NLP: {steps} nodes, {hessian} Hessian{called}")
    common = dict(kind="interface", scenario_name=scenario.name, scenario_digest=scenario.digest(),
                  command_names=("pitch_cmd", "roll_cmd"), control_interval_s=1.0,
                  starts=tuple(outcomes), clairvoyant=is_clairvoyant(scenario), model_version=version)
    if best is None:
        return ReferenceResult(status="solver_failure", ipopt_status=last_status, energy_gain_J_per_kg=None,
                               nlp_energy_gain=None, discrepancy=None, commands=(), trajectory=None,
                               solve_time_s=time.perf_counter() - started,
                               iterations=outcomes[-1].iterations, **common)
    sim_gain, status, iterations, nlp_gain, commands, inside, trajectory, where = best
    discrepancy = abs(sim_gain - nlp_gain)
    # a flown iterate's energy is its flight's own, whatever the NLP's value at that iterate
    honest = inside and (bool(where) or discrepancy <= MAX_RELATIVE_DISCREPANCY * max(abs(sim_gain), 1e-9))
    return ReferenceResult(
        status="ok" if honest else "resimulation_mismatch", ipopt_status=status,
        energy_gain_J_per_kg=sim_gain if honest else None, nlp_energy_gain=nlp_gain,
        discrepancy=discrepancy, commands=tuple((float(a), float(b)) for a, b in commands.T),
        trajectory=trajectory, solve_time_s=time.perf_counter() - started, iterations=iterations,
        notes=(f"energy at the start {energy0:.3f} J/kg", *((where,) if where else ())), **common)

"""Airframe-optimal reference: the 3-DOF point mass with continuous (alpha, bank) controls.

An independent estimate beside the interface reference, not a bound of it (SPEC 2 asks for a relaxation by
construction; model v2's point mass is not one: the 6-DOF's pitch-rate lift costs no drag, and the interface
reference lies above this one on 13 of the paper's 18 solves): no autopilot, no attitude lag, no action box;
the glider may fly any angle of attack and bank within the airframe's envelope
(:mod:`soarbench.optimal.limits`), changed as often as the control grid allows. The equations are the 3-DOF
plant's own (:func:`soarbench.model.pointmass.air_relative_dynamics`: lift of the trimmed airframe,
the airframe's drag polar, the air's wind and its rate of change along the path), with the angle of
attack and the wind-axis bank as controls instead of the commanded attitude:

    maximise   E(T) - E(0),          E = g h + V^2 / 2
    over       alpha(t) in [alpha_CL=0, alpha_CLmax],  |mu(t)| <= bank_limit   (piecewise constant)
    subject to d(x, y, h, V, gamma, chi)/dt = f(state, alpha, mu, air, t)
               n = rho V^2 S CL(alpha) / (2 m g) <= load_factor_limit      (each interval's start)
               h >= min_altitude, min_airspeed <= V <= max_airspeed        (every node)

Direct multiple shooting with one node per control interval and classic RK4 sub-steps of at most
0.125 s inside each interval; through turbulence first the 3-DOF plant's own sub-step (0.05 s), then,
warm-started from that optimum, a 4x finer one (:data:`TURBULENT_MAX_SUBSTEP`), which the gust field's
shortest waves need at the optimum's speeds. The grid is refined (halving the interval, warm-started
from the coarser solution) until the optimum moves by less than 0.5 %; the value on the finest grid is
reported. Through turbulence only the first grid is solved
(:data:`TURBULENT_GRIDS`): its optimum is a lower bound of the finer grids' ceilings, whose controls
include it. Every optimum is re-simulated with 8x finer RK4 sub-steps from the start state, and the gap
is reported as the discrepancy.

Initial guesses are the simple flights of :mod:`soarbench.optimal.guesses` flown in the 3-DOF *plant*
(theta, phi interface), converted to (alpha, bank) controls and re-integrated on the grid.

Why this is not always above the interface reference: see ``docs`` in :func:`airframe_optimal`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from soarbench.flight import inside_limits, limit_bounds
from soarbench.model.airframe import GRAVITY
from soarbench.model.frames import specific_energy
from soarbench.model.plant import (
    READING_NAMES,
    ROLL_LIMIT,
    SUBSTEPS,
    Fidelity,
    initial_state,
    make_plant,
    realisation_wind,
)
from soarbench.model.pointmass import air_relative_dynamics
from soarbench.optimal._compile import NLP_BUILD_NOTE, IterationWatch, compiled_nlpsol, openmp_maps, report
from soarbench.optimal.guesses import Guess, candidate_guesses, mean_air, pick_starts, tracking_guess
from soarbench.optimal.interface import (
    AIRSPEED_MARGIN,
    ALTITUDE_MARGIN,
    ENERGY_SCALE,
    TURBULENT_LIMITED_MEMORY_ITERATIONS,
    is_clairvoyant,
    realisation_digest,
)
from soarbench.optimal.limits import LOAD_FACTOR_LIMIT, EnvelopeLimits, envelope, load_factor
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

STATE_NAMES = ("x", "y", "h", "airspeed", "flight_path", "heading")
_STATE_SCALE = np.array([100.0, 100.0, 100.0, 10.0, 1.0, 10.0])
MAX_SUBSTEP = 0.125  # s, RK4 sub-step of the shooting integrator
# s, through turbulence the search's sub-step: the 3-DOF plant's own, chosen for the gust field's
# shortest wave at 10 m/s (soarbench.atmosphere.dryden.MAX_WAVENUMBER). Measured on paper-t6 seeds 0-4,
# the mean-air optimum's controls flown on the 0.5 s grid: at 0.125 s the gains (91.6, -73.7, -973.6,
# -854.4, 821.3 J/kg) are up to 103 J/kg from the 8x finer re-simulation's (95.7, -81.9, -978.8,
# -751.7, 819.5); at 0.05 s within 0.08 J/kg (1.6 where the flight goes below the ground, seed 2).
# The flight is not chaotic: one control moved by 1e-9 rad moves it by ~1e-6 J/kg.
TURBULENT_SEARCH_SUBSTEP = 1.0 / SUBSTEPS[Fidelity.POINTMASS]
# s, through turbulence the final sub-step. The optimum found at 0.05 s exploits that step's error:
# paper-t6 seed 0's (NLP +1309.7 J/kg, up to 13.7 m/s, where the 2 m wave passes in 0.15 s) flies
# 1294.7 / 1291.9 / 1291.7 / 1291.705 J/kg with 0.025 / 0.0125 / 0.00625 / 0.003125 s sub-steps
# (1.4 % above, and its airspeed at a node 4.62 m/s, below the 5 m/s limit); at 0.0125 s its error is
# 0.2 J/kg (0.016 %), well inside the re-simulation check.
TURBULENT_MAX_SUBSTEP = TURBULENT_SEARCH_SUBSTEP / 4
RESIMULATION_REFINEMENT = 8  # the re-simulation's sub-steps are this much finer
DEFAULT_GRIDS = (0.5, 0.25, 0.125)  # s, control intervals tried in turn
# Through turbulence the first grid only [C]: paper-t6 seed 0's 0.5 s grid converged (736 iterations,
# L-BFGS then exact, 380 s beside two solves), its 0.25 s refinement, warm-started from it, did not
# (IPOPT's 500-iteration cap, 1260 s: the gusts' exact Hessian is indefinite, as for the interface NLP).
# A coarser grid's controls are feasible on every finer one, so its optimum is a lower bound there.
TURBULENT_GRIDS = DEFAULT_GRIDS[:1]
GUESS_BANK_LIMIT = math.radians(35.0)  # bank of the 3-DOF plant flights that seed the NLP [C]
GRID_TOLERANCE = 0.005  # relative change of the optimum between two grids [spec]


def _rates_function(scenario: Scenario) -> ca.Function:
    """rates(state[6], control[2] = (alpha, mu), air, t) -> d state/dt, from the 3-DOF plant's equations."""
    s = ca.SX.sym("s", 6)
    c = ca.SX.sym("c", 2)
    p = ca.SX.sym("air", scenario.air.n_parameters)
    t = ca.SX.sym("t")
    rates, _ = air_relative_dynamics(scenario.airframe, scenario.air, p, s[0:3], s[3], s[4], s[5], t, c[0], c[1])
    return ca.Function("pointmass_rates", [s, c, p, t], [rates], ["state", "control", "air", "t"], ["rate"],
                       {"cse": True})


def _realisation_rates(scenario: Scenario) -> ca.Function:
    """``_rates_function`` for this one air realisation, its wind and the wind's gradient one called
    Function (:func:`soarbench.model.plant.realisation_wind`; the ``air`` argument is not used).

    Through Dryden turbulence the rates hold the gust's gradient (the wind's rate along the path), so
    the NLP's Hessian holds its third derivatives; written out, for 64 Fourier modes, that NLP was a
    91 MB library and had not converged its first grid after ~20 CPU-min. Called, they go through the
    small Function's own derivatives.
    """
    s = ca.SX.sym("s", 6)
    c = ca.SX.sym("c", 2)
    t = ca.SX.sym("t")
    given = (ca.SX.sym("wind", 3), ca.SX.sym("wind_gradient", 3, 3), ca.SX.sym("wind_time_rate", 3))
    rates, _ = air_relative_dynamics(scenario.airframe, scenario.air, None, s[0:3], s[3], s[4], s[5], t, c[0], c[1],
                                     wind=given)
    given_rates = ca.Function("pointmass_rates_given_wind", [s, c, t, *given], [rates], {"cse": True})
    wind = realisation_wind(scenario.air, gradient=True)
    S, C, T = ca.MX.sym("s", 6), ca.MX.sym("c", 2), ca.MX.sym("t")
    unused = ca.MX.sym("air", scenario.air.n_parameters)
    return ca.Function("pointmass_rates_called_wind", [S, C, unused, T],
                       [given_rates(S, C, T, *wind(ca.vertcat(S[0:3], T)))], ["state", "control", "air", "t"], ["rate"])


def _substeps(scenario: Scenario, interval: float, search: bool = False) -> int:
    """RK4 sub-steps per control interval of ``interval`` s: MAX_SUBSTEP, through turbulence
    TURBULENT_MAX_SUBSTEP (``search``: TURBULENT_SEARCH_SUBSTEP)."""
    if not is_clairvoyant(scenario):
        longest = MAX_SUBSTEP
    else:
        longest = TURBULENT_SEARCH_SUBSTEP if search else TURBULENT_MAX_SUBSTEP
    return max(1, math.ceil(interval / longest - 1e-9))


def _rk4_substep(rates: ca.Function, x, c, p, t, h: float):
    """One classic RK4 sub-step of ``h`` s of the time-dependent ``rates`` from state ``x`` at time ``t``."""
    k1 = rates(x, c, p, t)
    k2 = rates(x + h / 2 * k1, c, p, t + h / 2)
    k3 = rates(x + h / 2 * k2, c, p, t + h / 2)
    k4 = rates(x + h * k3, c, p, t + h)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _interval_function(rates: ca.Function, n_air: int, interval: float, substeps: int,
                       symbol: type = ca.SX) -> ca.Function:
    """RK4 over one control interval of ``interval`` s in ``substeps`` steps, the control held
    (``symbol`` ``ca.MX`` for rates that call Functions)."""
    s = symbol.sym("s", 6)
    c = symbol.sym("c", 2)
    p = symbol.sym("air", n_air)
    t0 = symbol.sym("t0")
    h = interval / substeps
    x, t = s, t0
    for _ in range(substeps):
        x = _rk4_substep(rates, x, c, p, t, h)
        t = t + h
    options = {"cse": True} if symbol is ca.SX else {}
    return ca.Function("pointmass_interval", [s, c, p, t0], [x], ["state", "control", "air", "t0"], ["next"], options)


def _folded_interval_function(rates: ca.Function, n_air: int, interval: float, substeps: int,
                              symbol: type = ca.SX) -> ca.Function:
    """``_interval_function``'s RK4, the same arithmetic, as one sub-step folded ``substeps`` times.

    For many sub-steps: written out, the 80 sub-steps of a paper-t6 interval (64 gust modes) take ~10 s
    to build; folded, 0.2 s, and the flight is the same to the last bit. In an NLP its generated code
    is a loop, not ``substeps`` copies (``symbol`` ``ca.MX`` for rates that call Functions).
    """
    s, c, p, t = symbol.sym("s", 6), symbol.sym("c", 2), symbol.sym("air", n_air), symbol.sym("t")
    h = interval / substeps
    substep = ca.Function("pointmass_substep", [ca.vertcat(s, t), c, p],
                          [ca.vertcat(_rk4_substep(rates, s, c, p, t, h), t + h)],
                          {"cse": True} if symbol is ca.SX else {})
    S, C, P, T0 = ca.MX.sym("s", 6), ca.MX.sym("c", 2), ca.MX.sym("air", n_air), ca.MX.sym("t0")
    end = substep.fold(substeps)(ca.vertcat(S, T0), ca.repmat(C, 1, substeps), ca.repmat(P, 1, substeps))
    return ca.Function("pointmass_interval_folded", [S, C, P, T0], [end[:6]], ["state", "control", "air", "t0"],
                       ["next"])


@dataclass(frozen=True)
class FlightStart:
    """A start for the airframe NLP from a flight: (x, y, h, V, gamma, chi) at the grid's nodes (6, N+1) and
    the (alpha, bank) of each interval (2, N), in rad."""

    label: str
    states: np.ndarray
    controls: np.ndarray


@dataclass
class _GridNLP:
    """Multiple-shooting NLP on one control grid (module docstring)."""

    steps: int
    interval: float
    solver: ca.Function
    advance: ca.Function  # interval integrator (nominal sub-steps)
    iterations: IterationWatch  # the solver's iteration callback: progress lines (soarbench.optimal._compile.reporting)


_NLPS: dict[tuple, _GridNLP] = {}


def _grid_nlp(scenario: Scenario, interval: float, limits: EnvelopeLimits, max_iter: int,
              ipopt_options: tuple = (), warm: bool = False, limited_memory: bool = False,
              search: bool = False, openmp: bool = False) -> _GridNLP:
    """The NLP on one grid; ``search``: through turbulence, with the search's coarser sub-step; ``openmp``:
    its nodes evaluated in parallel (OpenMP threads)."""
    steps = int(round(scenario.horizon / interval))
    # through turbulence one NLP per realisation, its winds called (_realisation_rates); else one per air structure
    realisation = realisation_digest(scenario.air) if is_clairvoyant(scenario) else None
    substeps = _substeps(scenario, interval, search)
    key = (scenario.airframe, scenario.air.structure(), steps, interval, limits, max_iter, ipopt_options, warm,
           realisation, limited_memory, substeps, openmp)
    if key in _NLPS:
        return _NLPS[key]
    what = f"the airframe NLP ({steps} nodes of {interval:g} s{', this seed' if realisation else ''})"
    report(f"building {what}: {NLP_BUILD_NOTE}")
    started = time.perf_counter()
    with openmp_maps(openmp):  # CasADi's fallback warnings say nothing true of the compiled C
        grid = _build_grid_nlp(scenario, interval, steps, max_iter, ipopt_options, warm, limited_memory, realisation,
                               substeps, openmp, search)
    report(f"{what} ready after {time.perf_counter() - started:.0f} s")
    _NLPS[key] = grid
    return grid


def _build_grid_nlp(scenario: Scenario, interval: float, steps: int, max_iter: int, ipopt_options: tuple,
                    warm: bool, limited_memory: bool, realisation: str | None, substeps: int, openmp: bool,
                    search: bool) -> _GridNLP:
    rates = _rates_function(scenario)
    n_air = scenario.air.n_parameters
    if realisation is None:
        advance = _interval_function(rates, n_air, interval, substeps)  # also integrates guesses, in numbers
        shooting = advance
    else:
        advance = _folded_interval_function(rates, n_air, interval, substeps)
        # the final sub-step's NLP folds its sub-steps: its code holds one, not 40 per interval. Not the
        # search's: with folded shooting paper-t6 seed 0's search stopped at IPOPT's cap (900
        # iterations, 537 s) where the written-out one converged (736, 353 s): other derivative code,
        # another path
        integrator = _interval_function if search else _folded_interval_function
        shooting = integrator(_realisation_rates(scenario), n_air, interval, substeps, ca.MX)

    z = ca.MX.sym("z", 6, steps)  # scaled states at nodes 1..N
    u = ca.MX.sym("u", 2, steps)  # (alpha, mu) on intervals 0..N-1
    p = ca.MX.sym("p", 7 + n_air)  # [state at node 0, t0, air]
    x0, t0, air = p[0:6], p[6], p[7:]
    scale = ca.DM(_STATE_SCALE)
    nodes = z * ca.repmat(scale, 1, steps)
    previous = ca.horzcat(x0, nodes[:, : steps - 1])
    times = t0 + interval * ca.DM(np.arange(steps)).T
    nodes_map = shooting.map(steps, "openmp") if openmp else shooting.map(steps)
    predicted = nodes_map(previous, u, ca.repmat(air, 1, steps), times)
    continuity = (nodes - predicted) / ca.repmat(scale, 1, steps)
    loads = load_factor(scenario.airframe, previous[3, :], u[0, :])
    energy = specific_energy(nodes[2, steps - 1], nodes[3, steps - 1], GRAVITY)
    energy0 = specific_energy(x0[2], x0[3], GRAVITY)
    nlp = {"x": ca.vertcat(ca.vec(z), ca.vec(u)), "p": p, "f": -(energy - energy0) / ENERGY_SCALE,
           "g": ca.vertcat(ca.vec(continuity), loads.T)}
    options = {"ipopt.max_iter": max_iter, "ipopt.tol": 1e-8, "ipopt.print_level": 0, "ipopt.sb": "yes",
               "print_time": False, "ipopt.mu_strategy": "adaptive"}
    if limited_memory:
        options["ipopt.hessian_approximation"] = "limited-memory"
    if warm:  # a refinement starts from the coarse grid's primal and dual solution
        options.update({"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-5,
                        "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_mult_bound_push": 1e-6,
                        "ipopt.warm_start_slack_bound_push": 1e-6})
    options.update({f"ipopt.{k}": v for k, v in ipopt_options})
    name = f"airframe_{steps}" + ("" if realisation is None else f"_{realisation}")
    name += "_lbfgs" if limited_memory else ""
    name += "_fine" if realisation is not None and not search else ""
    iterations = IterationWatch(f"{name}_iterations", 8 * steps, 7 * steps, 7 + n_air, ENERGY_SCALE)
    options["iteration_callback"] = iterations  # the generated C is the same with or without it
    solver = compiled_nlpsol(name, nlp, options, openmp=openmp)
    return _GridNLP(steps, interval, solver, advance, iterations)


def _bounds(scenario: Scenario, grid: _GridNLP, limits: EnvelopeLimits) -> dict[str, np.ndarray]:
    n = grid.steps
    lbz = np.full((6, n), -np.inf)
    ubz = np.full((6, n), np.inf)
    h_low, v_low, v_high = limit_bounds(scenario, ALTITUDE_MARGIN, AIRSPEED_MARGIN)
    lbz[2] = h_low / _STATE_SCALE[2]
    lbz[3], ubz[3] = v_low / _STATE_SCALE[3], v_high / _STATE_SCALE[3]
    lbz[4], ubz[4] = -1.2, 1.2  # |gamma| < 69 deg: keeps cos(gamma) in the heading rate away from 0
    lbu = np.tile([[limits.alpha_min], [-limits.bank_limit]], (1, n))
    ubu = np.tile([[limits.alpha_max], [limits.bank_limit]], (1, n))
    return {
        "lbx": np.concatenate([lbz.ravel(order="F"), lbu.ravel(order="F")]),
        "ubx": np.concatenate([ubz.ravel(order="F"), ubu.ravel(order="F")]),
        "lbg": np.concatenate([np.zeros(6 * n), np.full(n, -np.inf)]),
        "ubg": np.concatenate([np.zeros(6 * n), np.full(n, limits.load_factor_limit)]),
    }


def _start(scenario: Scenario) -> np.ndarray:
    """(x, y, h, V, gamma, chi) at t = 0: the 3-DOF plant's own start state (gamma = pitch, alpha = 0)."""
    plant = make_plant(Fidelity.POINTMASS, scenario.air, scenario.airframe)
    s = scenario.start
    state = initial_state(plant, scenario.air, s.x, s.y, s.h, s.airspeed, s.heading, s.roll, s.pitch)
    return state[:6]


def _integrate(advance: ca.Function, x0: np.ndarray, controls: np.ndarray, air: np.ndarray,
               interval: float) -> np.ndarray:
    """States at every node (6, N+1) from the start, controls held per interval."""
    states = [x0]
    for k in range(controls.shape[1]):
        states.append(np.asarray(advance(states[-1], controls[:, k], air, k * interval), dtype=float).ravel())
    return np.array(states).T


def _plant_guesses(scenario: Scenario, limits: EnvelopeLimits, count: int) -> list[tuple[str, float, np.ndarray]]:
    """(label, guess energy gain, controls per 1 s) from simple flights of the 3-DOF plant."""
    plant = make_plant(Fidelity.POINTMASS, scenario.air, scenario.airframe)
    # the 3-DOF plant's theta interface spirals in at 45 deg bank and theta = 0 (its alpha follows
    # from theta through the kinematics), so its guidance flights bank at most GUESS_BANK_LIMIT
    guesses = pick_starts(candidate_guesses(plant, scenario, bank_limit=min(limits.bank_limit, GUESS_BANK_LIMIT)),
                          count)
    alpha_row = READING_NAMES.index("alpha")
    air = scenario.air.parameter_vector()
    out = []
    for guess in guesses:
        n = guess.states.shape[1]
        readings = np.asarray(plant.batch_readings(n)(guess.states, np.tile(air[:, None], (1, n))), dtype=float)
        alpha = np.clip(readings[alpha_row, :-1], limits.alpha_min, limits.alpha_max)
        bank = np.clip(guess.states[plant.index("roll"), 1:], -limits.bank_limit, limits.bank_limit)
        out.append((guess.label, guess.energy_gain, np.vstack([alpha, bank])))
    return out


@dataclass
class _Solution:
    """One IPOPT solve on a grid: outcome, primal and dual solution."""

    status: str
    iterations: int
    elapsed: float
    states: np.ndarray  # (6, N+1), node 0 = start
    controls: np.ndarray  # (2, N)
    lam_x: np.ndarray
    lam_g: np.ndarray

    @property
    def gain(self) -> float | None:
        if self.status not in CONVERGED:
            return None
        energy = _energy(self.states)
        return float(energy[-1] - energy[0])


def _solve(scenario: Scenario, grid: _GridNLP, limits: EnvelopeLimits, x0: np.ndarray,
           states: np.ndarray, controls: np.ndarray, lam_x: np.ndarray | None = None,
           lam_g: np.ndarray | None = None, what: str = "") -> _Solution:
    """One IPOPT solve from the given primal (and, for warm starts, dual) guess."""
    air = scenario.air.parameter_vector()
    w0 = np.concatenate([(states[:, 1:] / _STATE_SCALE[:, None]).ravel(order="F"),
                         np.vstack([np.clip(controls[0], limits.alpha_min, limits.alpha_max),
                                    np.clip(controls[1], -limits.bank_limit, limits.bank_limit)]).ravel(order="F")])
    duals = {} if lam_x is None else {"lam_x0": lam_x, "lam_g0": lam_g}
    started = time.perf_counter()
    sol = grid.iterations.solve(grid.solver, what, x0=w0, p=np.concatenate([x0, [0.0], air]),
                                **_bounds(scenario, grid, limits), **duals)
    elapsed = time.perf_counter() - started
    stats = grid.solver.stats()
    check_not_interrupted(str(stats.get("return_status", "unknown")), f"airframe reference of {scenario.name}")
    w = np.asarray(sol["x"]).ravel()
    n = grid.steps
    nodes = w[: 6 * n].reshape((6, n), order="F") * _STATE_SCALE[:, None]
    u = w[6 * n :].reshape((2, n), order="F")
    return _Solution(str(stats.get("return_status", "unknown")), int(stats.get("iter_count", -1)), elapsed,
                     np.column_stack([x0, nodes]), u, np.asarray(sol["lam_x"]).ravel(),
                     np.asarray(sol["lam_g"]).ravel())


def _energy(states: np.ndarray) -> np.ndarray:
    return np.asarray(specific_energy(states[2], states[3], GRAVITY), dtype=float)


def _refine(grid: _GridNLP, finer: _GridNLP, solution: _Solution, air: np.ndarray,
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Warm start on a grid ``ratio`` times finer: (states, controls, lam_x, lam_g).

    Each control is repeated and the new nodes are integrated from the coarse ones. The multipliers
    carry over too, so IPOPT starts near the dual solution: a continuity multiplier is the costate
    (grid-independent: repeated), while multipliers of pointwise bounds and of the load factor
    approximate a density times the interval (repeated and divided by the ratio).
    """
    ratio = int(round(grid.interval / finer.interval))
    n = grid.steps
    controls, states = solution.controls, solution.states
    fine_controls = np.repeat(controls, ratio, axis=1)
    fine_states = [states[:, 0]]
    for k in range(n):
        node = states[:, k]
        for j in range(1, ratio):
            node = np.asarray(finer.advance(node, controls[:, k], air, (k * ratio + j - 1) * finer.interval),
                              dtype=float).ravel()
            fine_states.append(node)
        fine_states.append(states[:, k + 1])
    lam_states = solution.lam_x[: 6 * n].reshape((6, n), order="F")
    lam_controls = solution.lam_x[6 * n :].reshape((2, n), order="F")
    lam_continuity = solution.lam_g[: 6 * n].reshape((6, n), order="F")
    lam_load = solution.lam_g[6 * n :]
    lam_x = np.concatenate([(np.repeat(lam_states, ratio, axis=1) / ratio).ravel(order="F"),
                            (np.repeat(lam_controls, ratio, axis=1) / ratio).ravel(order="F")])
    lam_g = np.concatenate([np.repeat(lam_continuity, ratio, axis=1).ravel(order="F"),
                            np.repeat(lam_load, ratio) / ratio])
    return np.array(fine_states).T, fine_controls, lam_x, lam_g


def resimulate_controls(scenario: Scenario, controls: np.ndarray, interval: float) -> tuple[float, bool, Trajectory]:
    """Fly (alpha, bank) ``controls`` (2, N), each held ``interval`` s, open loop from the start.

    RK4 with ``RESIMULATION_REFINEMENT`` times finer sub-steps than the NLP's. Returns (energy gain
    in J/kg, whether every node 1..N is within the episode's limits, the trajectory at the nodes).
    """
    states = flown_path(scenario, controls, interval)
    energy = _energy(states)
    finite = bool(np.all(np.isfinite(states)))
    # the point mass's flight-path limit too: the 3-DOF stops being a model of the glider where it does
    inside = bool(np.all(inside_limits(scenario, states[2, 1:], states[3, 1:], finite, states[4, 1:])))
    times = np.arange(controls.shape[1] + 1) * interval
    trajectory = Trajectory.from_arrays(t=times, x=states[0], y=states[1], h=states[2], airspeed=states[3],
                                        energy=energy)
    return float(energy[-1] - energy[0]), inside, trajectory


def flown_path(scenario: Scenario, controls: np.ndarray, interval: float) -> np.ndarray:
    """The 3-DOF states (x, y, h, V, gamma, chi) at every node (6, N+1) of (alpha, bank) ``controls``
    (2, N), each held ``interval`` s, flown open loop from the start with the re-simulation's sub-step."""
    substeps = _substeps(scenario, interval) * RESIMULATION_REFINEMENT
    fine = _folded_interval_function(_rates_function(scenario), scenario.air.n_parameters, interval, substeps)
    return _integrate(fine, _start(scenario), controls, scenario.air.parameter_vector(), interval)


def tracked_by_sixdof(scenario: Scenario, controls: np.ndarray, interval: float) -> Guess | None:
    """The 6-DOF flying the path of airframe ``controls`` (2, N) of ``interval`` s through the interface
    (:func:`soarbench.optimal.guesses.tracking_guess`; None if no pursuit stays within the limits): the rival
    ``--improve`` and the shipped file's export take from an airframe reference."""
    plant = make_plant(Fidelity.SIXDOF, scenario.air, scenario.airframe)
    return tracking_guess(plant, scenario, flown_path(scenario, controls, interval), controls, interval)


_MEAN_AIR_OPTIMA: dict[tuple, ReferenceResult] = {}


def _mean_air_optimum(calm: Scenario, interval: float, bank_limit: float, load_factor_limit: float,
                      max_iter: int, ipopt_options: tuple) -> ReferenceResult:
    """The airframe optimum of a turbulent flight's mean air on one grid, two starts, solved once per
    process for all the seeds of a scenario (as :func:`soarbench.optimal.references.mean_air_optimum`)."""
    key = (calm.digest(), interval, bank_limit, load_factor_limit, max_iter, ipopt_options)
    if key not in _MEAN_AIR_OPTIMA:
        _MEAN_AIR_OPTIMA[key] = airframe_optimal(calm, 2, grids=(interval,), bank_limit=bank_limit,
                                                 load_factor_limit=load_factor_limit, max_iter=max_iter,
                                                 ipopt_options=dict(ipopt_options))
    return _MEAN_AIR_OPTIMA[key]


def _checked_grids(scenario: Scenario, grids: tuple[float, ...], turbulent: bool) -> tuple[float, ...]:
    """The control intervals :func:`airframe_optimal` solves: ``grids``, through turbulence the first only
    (TURBULENT_GRIDS); raises ValueError unless each interval divides the horizon."""
    if turbulent:
        grids = grids[: len(TURBULENT_GRIDS)]
    for interval in grids:
        steps = scenario.horizon / interval
        if interval <= 0 or abs(steps - round(steps)) > 1e-9:
            raise ValueError(f"grid interval {interval!r} s must divide the horizon {scenario.horizon} s")
    return grids


def _first_grid_starts(scenario: Scenario, first: _GridNLP, interval: float, limits: EnvelopeLimits, starts: int,
                       flights: Sequence[FlightStart]) -> list[tuple[str, float, np.ndarray, np.ndarray | None]]:
    """The starts of :func:`airframe_optimal` on its first grid (``first``, of ``interval`` s), each (label, its
    energy gain, controls, node states or None: integrated from the controls): ``flights`` where given (their
    controls clipped to ``limits``), else the ``starts`` best simple flights of the plant."""
    initial = []
    for label, guess_gain, per_second in ([] if flights else _plant_guesses(scenario, limits, starts)):
        ratio = int(round(1.0 / interval)) if interval <= 1 else 1
        initial.append((label, guess_gain, (np.repeat(per_second, ratio, axis=1) if interval <= 1
                                            else per_second[:, :: int(round(interval))])[:, : first.steps], None))
    for flight in flights:
        if flight.controls.shape != (2, first.steps) or flight.states.shape != (6, first.steps + 1):
            raise ValueError(f"a flight start on the {interval:g} s grid needs (2, {first.steps}) controls and"
                             f" (6, {first.steps + 1}) states")
        energy = _energy(flight.states)
        controls = np.vstack([np.clip(flight.controls[0], limits.alpha_min, limits.alpha_max),
                              np.clip(flight.controls[1], -limits.bank_limit, limits.bank_limit)])
        initial.append((flight.label, float(energy[-1] - energy[0]), controls, flight.states))
    return initial


def _solve_starts(scenario: Scenario, first: _GridNLP, rough: _GridNLP | None, limits: EnvelopeLimits,
                  x0: np.ndarray, air: np.ndarray, initial: Sequence[tuple[str, float, np.ndarray, np.ndarray | None]],
                  interval: float, outcomes: list[StartOutcome]) -> tuple[_Solution | None, str]:
    """Every start of ``initial`` solved on :func:`airframe_optimal`'s first grid (``first``, of ``interval`` s;
    through turbulence from the solution of its limited-memory NLP ``rough``), each one's outcome appended to
    ``outcomes``. Returns (the solution that gains most, None if none converged; the last IPOPT status)."""
    best: _Solution | None = None
    last_status = ""
    for number, (label, guess_gain, controls, given) in enumerate(initial, 1):
        # a flight's own states are the nodes' start (multiple shooting needs no consistent guess)
        states = _integrate(first.advance, x0, controls, air, first.interval) if given is None else given
        what = f"start {number}/{len(initial)} ({label} @ {interval:g} s), "
        report(f"{what}from a flight of {guess_gain:+.1f} J/kg")
        rough_iterations, rough_elapsed = 0, 0.0
        if rough is not None:
            rough_solution = _solve(scenario, rough, limits, x0, states, controls, what=f"{what}limited-memory ")
            states, controls = rough_solution.states, rough_solution.controls
            rough_iterations, rough_elapsed = rough_solution.iterations, rough_solution.elapsed
        solution = _solve(scenario, first, limits, x0, states, controls, what=what)
        solution = dataclasses.replace(solution, iterations=solution.iterations + rough_iterations,
                                       elapsed=solution.elapsed + rough_elapsed)
        last_status = solution.status
        outcomes.append(StartOutcome(f"{label} @ {interval:g} s", guess_gain, solution.status, solution.gain,
                                     None, solution.iterations, solution.elapsed))
        if solution.gain is not None and (best is None or solution.gain > best.gain):
            best = solution
    return best, last_status


def airframe_optimal(scenario: Scenario, starts: int = 2, *, grids: tuple[float, ...] = DEFAULT_GRIDS,
                     bank_limit: float = ROLL_LIMIT, load_factor_limit: float = LOAD_FACTOR_LIMIT,
                     max_iter: int = 500, ipopt_options: dict | None = None, openmp: bool = False,
                     flights: Sequence[FlightStart] = ()) -> ReferenceResult:
    """Best (alpha, bank) history of the 3-DOF point mass (module docstring).

    Args:
        scenario: the flight; the 3-DOF dynamics, the episode's limits and horizon are used.
        starts: initial guesses solved on the first grid (best simple flights, both turn directions);
            the best optimum is then refined.
        grids: control intervals (s), coarse to fine; each must divide the horizon and the previous
            interval. Refinement stops as soon as two successive grids agree within 0.5 %. Through
            turbulence only the first is solved (TURBULENT_GRIDS).
        bank_limit: |mu| bound (rad); default the agents' ROLL_LIMIT.
        load_factor_limit: n bound (default 3.0, see :mod:`soarbench.optimal.limits`).
        max_iter: IPOPT iteration limit per solve.
        ipopt_options: extra IPOPT options (without the ``ipopt.`` prefix), e.g. ``{"print_level": 5}``.
        openmp: evaluate the nodes in parallel (OpenMP threads) inside the compiled NLP, on every grid.
            ``soarbench optimal`` asks for it in air without turbulence only
            (:func:`soarbench.optimal.solve.parallel_nodes`).
        flights: starts given as flights (:class:`FlightStart`, on the first grid); when given, they are
            the only starts (no simple flights, no mean-air optimum): ``--improve``'s re-solve from the
            interface reference's flight (:func:`soarbench.optimal.guesses.point_mass_path`).

    Returns:
        A :class:`ReferenceResult` of kind ``"airframe"``; ``commands`` are (alpha, bank) per
        ``control_interval_s``. ``status`` is ``"solver_failure"`` when no start converges on the
        first grid or a refinement fails, ``"grid_not_converged"`` when the last two grids still
        differ by more than 0.5 % (no energy reported), else as for the interface reference.

    Relation to the interface reference: the point mass may do everything the 6-DOF glider does
    through its autopilot and more (any alpha up to the stall, instant bank changes), so its optimum
    is normally the higher. It is not a proof: the 6-DOF model has lift the point mass lacks, from the
    pitch rate (CL_q q c / 2V) in a turn, so a tightly circling 6-DOF glider sinks slightly less than
    the point mass at the same airspeed and bank (``tests/optimal`` measures this).
    """
    started = time.perf_counter()
    if not grids:
        raise ValueError("grids must name at least one control interval")
    turbulent = is_clairvoyant(scenario)
    grids = _checked_grids(scenario, grids, turbulent)
    limits = envelope(scenario.airframe, bank_limit, load_factor_limit)
    extra = tuple(sorted((ipopt_options or {}).items()))
    x0 = _start(scenario)
    air = scenario.air.parameter_vector()
    outcomes: list[StartOutcome] = []
    notes: list[str] = [f"alpha in [{math.degrees(limits.alpha_min):.2f}, {math.degrees(limits.alpha_max):.2f}] deg, "
                        f"|bank| <= {math.degrees(limits.bank_limit):.1f} deg, n <= {limits.load_factor_limit:g}"]
    common = dict(kind="airframe", scenario_name=scenario.name, scenario_digest=scenario.digest(),
                  command_names=("alpha", "bank"), clairvoyant=turbulent)

    first = _grid_nlp(scenario, grids[0], limits, max_iter, extra, search=turbulent, openmp=openmp)
    initial = _first_grid_starts(scenario, first, grids[0], limits, starts, flights)
    if turbulent and not flights:  # through turbulence, first the optimum of the same flight in its mean air
        # two starts (both turn directions) whatever ``starts`` is: in still air (paper-t6's mean air) the
        # right-turning simple flight does not converge in 500 iterations, the left-turning one does in 271
        calm = _mean_air_optimum(mean_air(scenario), grids[0], bank_limit, load_factor_limit, max_iter, extra)
        if calm.ok:
            controls = np.array(calm.commands, dtype=float).T
            energy = _energy(_integrate(first.advance, x0, controls, air, first.interval))
            initial = [("mean-air-optimum", float(energy[-1] - energy[0]), controls, None),
                       *initial[: max(0, starts - 1)]]
    # through turbulence each start first takes limited-memory iterations (as the interface reference does)
    rough = (_grid_nlp(scenario, grids[0], limits, TURBULENT_LIMITED_MEMORY_ITERATIONS, extra, limited_memory=True,
                       search=True, openmp=openmp) if turbulent else None)
    best, last_status = _solve_starts(scenario, first, rough, limits, x0, air, initial, grids[0], outcomes)
    version = model_version(make_plant(Fidelity.POINTMASS, scenario.air, scenario.airframe),
                            f"airframe NLP: (alpha, bank) controls, RK4 <= {MAX_SUBSTEP:g} s"
                            + (f"; the realisation's winds called; first up to {TURBULENT_LIMITED_MEMORY_ITERATIONS}"
                               f" limited-memory iterations; RK4 <= {TURBULENT_SEARCH_SUBSTEP:g} s, then"
                               f" <= {TURBULENT_MAX_SUBSTEP:g} s warm-started; the first grid only"
                               if turbulent else ""))

    def failure(status: str, interval: float, iterations: int) -> ReferenceResult:
        return ReferenceResult(status="solver_failure", ipopt_status=status, energy_gain_J_per_kg=None,
                               nlp_energy_gain=None, discrepancy=None, commands=(), control_interval_s=interval,
                               trajectory=None, solve_time_s=time.perf_counter() - started,
                               iterations=iterations, starts=tuple(outcomes), model_version=version,
                               notes=tuple(notes), **common)

    if best is None:
        return failure(last_status, grids[0], outcomes[-1].iterations)
    grid, solution = first, best
    if turbulent:  # the search's optimum, warm-started (primal and dual) with the final sub-step
        final = _grid_nlp(scenario, grids[0], limits, max_iter, extra, warm=True, openmp=openmp)
        fine = _solve(scenario, final, limits, x0, best.states, best.controls, best.lam_x, best.lam_g,
                      what=f"sub-steps <= {TURBULENT_MAX_SUBSTEP:g} s, warm-started, ")
        outcomes.append(StartOutcome(f"sub-steps <= {TURBULENT_MAX_SUBSTEP:g} s @ {grids[0]:g} s", best.gain,
                                     fine.status, fine.gain, None, fine.iterations, fine.elapsed))
        # its iterations are the search's and the warm solve's together (the warm solve alone takes 3-5)
        fine = dataclasses.replace(fine, iterations=best.iterations + fine.iterations)
        if fine.gain is None:
            return failure(fine.status, grids[0], fine.iterations)
        grid, solution = final, fine
    values = [solution.gain]
    converged_grid = len(grids) == 1
    for interval in grids[1:]:
        finer = _grid_nlp(scenario, interval, limits, max_iter, extra, warm=True, openmp=openmp)
        guess = _refine(grid, finer, solution, air)
        refined = _solve(scenario, finer, limits, x0, *guess, what=f"refinement @ {interval:g} s, ")
        outcomes.append(StartOutcome(f"refinement @ {interval:g} s", values[-1], refined.status, refined.gain,
                                     None, refined.iterations, refined.elapsed))
        if refined.gain is None:
            return failure(refined.status, interval, refined.iterations)
        grid, solution = finer, refined
        values.append(refined.gain)
        if abs(values[-1] - values[-2]) <= GRID_TOLERANCE * max(abs(values[-1]), 1e-9):
            converged_grid = True
            break
    notes.append("grid values: " + ", ".join(f"{iv:g} s -> {v:.2f} J/kg" for iv, v in zip(grids, values, strict=False)))
    if turbulent:
        notes.append(f"through turbulence the {grids[0]:g} s grid only: a lower bound of finer grids' optima")
    status, iterations, controls = solution.status, solution.iterations, solution.controls

    sim_gain, inside, trajectory = resimulate_controls(scenario, controls, grid.interval)
    nlp_gain = values[-1]
    discrepancy = abs(sim_gain - nlp_gain)
    honest = discrepancy <= MAX_RELATIVE_DISCREPANCY * max(abs(sim_gain), 1e-9) and inside
    final_status = "ok" if honest else "resimulation_mismatch"
    if honest and not converged_grid:
        final_status = "grid_not_converged"
    return ReferenceResult(
        status=final_status, ipopt_status=status,
        energy_gain_J_per_kg=sim_gain if final_status == "ok" else None, nlp_energy_gain=nlp_gain,
        discrepancy=discrepancy, commands=tuple((float(a), float(b)) for a, b in controls.T),
        control_interval_s=grid.interval, trajectory=trajectory, solve_time_s=time.perf_counter() - started,
        iterations=iterations, starts=tuple(outcomes), model_version=version, notes=tuple(notes), **common)

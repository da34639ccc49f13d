"""``optimal-mpc``: a clairvoyant receding-horizon controller on the interface reference's own NLP.

At every 1 s decision it solves the interface-optimal problem (:mod:`soarbench.optimal.interface`: the same
closed-loop 6-DOF ``Plant.step``, the action box, the episode's limits as path constraints) over the
next ``horizon`` seconds from the glider's current state, maximising the specific energy at the end of
that window, and flies the first command. The next solve starts from the previous plan shifted by one
step (its last command repeated) and re-simulated, so every guess satisfies the dynamics.

Privileged [C]: it knows the air (the scenario's true thermals and this seed's gusts) and the plant.
The 6-DOF state it starts each solve from (body rates and autopilot integrators included, which no
observation carries) is its own simulation of its own commands through ``Plant.step`` from the
scenario's start state: the environment is deterministic, so this *is* the glider's state; every
decision checks it against the observed position and altitude and stops with an error if they ever
part (by more than 1 mm).

Limits, by construction: a window of 8 s sees ~65 m ahead, so from far starts the controller has no
reason to fly towards a thermal it cannot reach within the window; the terminal objective (energy at
the window's end) also rewards zooming at the window's edge. It is a strong *local* controller and a
sanity check of the interface ceiling (it should never beat it), not a ceiling itself.

Cost: one NLP of ``horizon`` nodes per decision (~0.3-2 s on this machine with the compiled NLP), so
it declares ``decision_time_budget_s`` and ``reset_time_budget_s`` (the first use of an air structure
compiles the NLP, ~30-60 s).
"""

from __future__ import annotations

import math

import numpy as np

from soarbench.controllers import Observation
from soarbench.model.plant import PITCH_MAX, PITCH_MIN, ROLL_LIMIT, Fidelity, make_plant
from soarbench.optimal.guesses import start_state
from soarbench.optimal.interface import interface_nlp
from soarbench.optimal.result import CONVERGED, OPTIMAL_VERSION
from soarbench.scenarios import Scenario

DEFAULT_HORIZON = 8  # s (nodes), the receding window [C]
MAX_ITER = 40  # IPOPT iterations per decision [C]: a warm-started window converges in ~10-30
SYNC_TOLERANCE = 1e-3  # m, own simulation vs observed position


class ClairvoyantMPC:
    """Receding-horizon interface-optimal control (module docstring)."""

    name = "optimal-mpc"
    privileged = True
    expensive = True  # ~2 s per decision: left out of `--controller all`, run it by name
    decision_time_budget_s = 20.0
    reset_time_budget_s = 300.0

    def __init__(self, horizon: int = DEFAULT_HORIZON) -> None:
        if not isinstance(horizon, int) or horizon < 2:
            raise ValueError(f"horizon must be an integer >= 2 s, got {horizon!r}")
        self.horizon = horizon
        self.version = f"{OPTIMAL_VERSION}-h{horizon}"
        self.failed_solves = 0

    def reset(self, scenario: Scenario, seed: int) -> None:
        self.scenario = scenario
        self.plant = make_plant(Fidelity.SIXDOF, scenario.air, scenario.airframe)
        self.nlp = interface_nlp(self.plant, self.horizon, "exact", False, MAX_ITER)
        self.air = scenario.air.parameter_vector()
        self.bounds = self.nlp.bounds(scenario)
        self.state = start_state(self.plant, scenario)
        self.failed_solves = 0
        # initial guess: a steady wings-level glide (theta 0: 7.9 m/s, near minimum sink), rolled out.
        # Model v1's box top, 0 deg, was its minimum-sink pitch; v2's top (+10 deg) is a stall.
        self.commands = np.tile([[0.0], [0.0]], (1, self.horizon))
        self.states = self._roll_out(self.state, self.commands)

    def _roll_out(self, state: np.ndarray, commands: np.ndarray) -> np.ndarray:
        states = [state]
        for k in range(commands.shape[1]):
            states.append(np.asarray(self.plant.native_step(states[-1], commands[:, k], self.air), dtype=float).ravel())
        return np.array(states).T

    def act(self, observation: Observation) -> tuple[float, float]:
        p = self.plant
        gap = math.dist((self.state[p.index("x")], self.state[p.index("y")], self.state[p.index("h")]),
                        (observation.x, observation.y, observation.altitude))
        if gap > SYNC_TOLERANCE:
            raise RuntimeError(f"optimal-mpc lost track of the glider ({gap:.3g} m): the flight is not the scenario's")
        parameters = np.concatenate([self.state, self.air])
        guess = self.nlp.pack(self.states, self.commands)
        solution = self.nlp.solver(x0=guess, p=parameters, **self.bounds)
        status = str(self.nlp.solver.stats().get("return_status", "unknown"))
        w = np.asarray(solution["x"]).ravel()
        states, commands = self.nlp.unpack(w, self.state)
        if status not in CONVERGED and status != "Maximum_Iterations_Exceeded":
            # keep the previous plan (already shifted) rather than a diverged iterate
            self.failed_solves += 1
            commands = self.commands
        command = np.array([np.clip(commands[0, 0], PITCH_MIN, PITCH_MAX),
                            np.clip(commands[1, 0], -ROLL_LIMIT, ROLL_LIMIT)])
        # advance the own simulation by the command actually flown, and shift the plan
        self.state = np.asarray(p.native_step(self.state, command, self.air), dtype=float).ravel()
        self.commands = np.hstack([commands[:, 1:], commands[:, -1:]])
        self.states = self._roll_out(self.state, self.commands)
        return float(command[0]), float(command[1])

"""Result records of the optimal-control references (frozen, JSON-ready)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from soarbench.model.airframe import MODEL_VERSION
from soarbench.model.plant import SUBSTEPS, Plant

# Bump whenever a reference's formulation changes (constraints, margins, solver settings that move
# the optimum): stored results are keyed by it together with the model's own description.
OPTIMAL_VERSION = "3"

# IPOPT return statuses that mean "converged" (the second to its relaxed "acceptable" tolerances);
# anything else is a solver failure and is never reported as a number.
CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

# IPOPT statuses that say nothing about the problem: an exception in a function evaluation (a SIGTERM
# or Ctrl-C arrives there, as does an out-of-memory) or a stop asked for from outside. Stored as a
# solver failure, such a solve would poison a regeneration that a busy or stopped machine interrupted.
INTERRUPTED = ("NonIpopt_Exception_Thrown", "User_Requested_Stop", "Insufficient_Memory", "Unrecoverable_Exception")


class SolveInterrupted(RuntimeError):
    """IPOPT ended with a status of :data:`INTERRUPTED`: nothing is stored, the solve is to be run again."""


def check_not_interrupted(status: str, what: str) -> None:
    """Raise :class:`SolveInterrupted` when IPOPT's ``status`` is one of :data:`INTERRUPTED`."""
    if status in INTERRUPTED:
        raise SolveInterrupted(f"{what}: IPOPT stopped with {status} (interrupted, or out of memory), not a solver"
                               f" failure; nothing stored, run it again")

# Largest allowed gap between the NLP's final energy and the re-simulated one, relative to |dE| [spec].
MAX_RELATIVE_DISCREPANCY = 0.005


# The package version the references' keys were first made under. A reference's numbers depend on the
# model, the formulation (OPTIMAL_VERSION), the sub-steps and the airframe, not on the package's version
# (a CLI or docs release changes no optimum), so the keys keep this string instead of following
# soarbench.__version__: a package release never strands the shipped references. Change OPTIMAL_VERSION
# (or the model) when the numbers change.
REFERENCE_EPOCH = "soarbench 0.1.0"


def model_version(plant: Plant, extra: str = "") -> str:
    """What the numbers depend on: reference version, model, plant fidelity, sub-steps, airframe."""
    text = (f"{REFERENCE_EPOCH}; model {MODEL_VERSION}; optimal {OPTIMAL_VERSION}; "
            f"{plant.fidelity.value} ({SUBSTEPS[plant.fidelity]} RK4/s); airframe {plant.airframe.name}; "
            f"settings {plant.settings!r}")
    return f"{text}; {extra}" if extra else text


@dataclass(frozen=True)
class Trajectory:
    """Columns of a flown trajectory at the reference's nodes (SI units).

    t (s), x north (m), y east (m), h up (m), airspeed (m/s), energy g h + V^2/2 (J/kg).
    """

    t: tuple[float, ...]
    x: tuple[float, ...]
    y: tuple[float, ...]
    h: tuple[float, ...]
    airspeed: tuple[float, ...]
    energy: tuple[float, ...]

    @classmethod
    def from_arrays(cls, **columns: np.ndarray) -> Trajectory:
        return cls(**{name: tuple(float(v) for v in np.asarray(values).ravel()) for name, values in columns.items()})

    def array(self, name: str) -> np.ndarray:
        return np.asarray(getattr(self, name), dtype=float)


@dataclass(frozen=True)
class StartOutcome:
    """One NLP solve of a multi-start: where it started and where it ended.

    Attributes:
        label: the initial guess (see :mod:`soarbench.optimal.guesses`), with the grid for refinements.
        guess_energy_gain: energy gained by the guess itself (J/kg).
        ipopt_status: IPOPT's return status.
        nlp_energy_gain: final minus initial energy of the NLP solution (J/kg), None on failure.
        energy_gain: the same, re-simulated (J/kg), None on failure.
        iterations: IPOPT iterations.
        solve_time_s: wall-clock time of the solve (s).
    """

    label: str
    guess_energy_gain: float
    ipopt_status: str
    nlp_energy_gain: float | None
    energy_gain: float | None
    iterations: int
    solve_time_s: float

    @property
    def converged(self) -> bool:
        return self.ipopt_status in CONVERGED


@dataclass(frozen=True)
class ReferenceResult:
    """An optimal-control reference for one scenario.

    Attributes:
        kind: ``"interface"`` (1 s (theta, phi) commands through the 6-DOF ``Plant.step``) or
            ``"airframe"`` (3-DOF point mass with continuous (alpha, bank) controls).
        scenario_name: the scenario's name (for people; the digest is what identifies it).
        scenario_digest: :meth:`soarbench.Scenario.digest` of the scenario solved.
        status: ``"ok"``; ``"solver_failure"`` (no start converged: IPOPT's status is in
            ``ipopt_status``); or ``"resimulation_mismatch"`` (converged, but the re-simulated energy
            differs from the NLP's by more than 0.5 % of |dE|, or the re-simulated flight leaves the
            episode's limits). Only ``"ok"`` carries an energy. Through turbulence (``clairvoyant``) an
            interface reference is ``"ok"`` when any IPOPT iterate's commands fly within the limits: its
            energy is the best such flight's, converged or not (:mod:`soarbench.optimal.interface`; ``notes`` say
            which iterate).
        ipopt_status: IPOPT's return status of the reported solve (the best converged start, or the
            last failure).
        energy_gain_J_per_kg: re-simulated E(T) - E(0) in J/kg, E = g h + V^2/2 with V the airspeed
            [P]; None unless status is ``"ok"``.
        nlp_energy_gain: the same quantity from the NLP's own variables (J/kg), None on failure.
        discrepancy: |energy_gain - nlp_energy_gain| (J/kg), None on failure.
        commands: the optimal controls, one row per interval: (theta_cmd, phi_cmd) in rad for
            ``"interface"``, (alpha, bank) in rad for ``"airframe"`` (see ``command_names``).
        command_names: names of the two columns of ``commands``.
        control_interval_s: duration of one row of ``commands`` (s).
        trajectory: the re-simulated trajectory at the nodes (every 1 s for ``"interface"``, every
            ``control_interval_s`` for ``"airframe"``).
        solve_time_s: total wall-clock time, all starts (and grid refinements) included (s).
        iterations: IPOPT iterations of the reported solve.
        starts: every solve tried, in order.
        clairvoyant: True when the air has turbulence: the reference knows the realised gusts
            (a deterministic function of seed and time), which no causal controller can.
        model_version: :func:`model_version` of the plant solved.
        notes: what else a reader needs (grid refinement history, bounds used).
    """

    kind: str
    scenario_name: str
    scenario_digest: str
    status: str
    ipopt_status: str
    energy_gain_J_per_kg: float | None
    nlp_energy_gain: float | None
    discrepancy: float | None
    commands: tuple[tuple[float, float], ...]
    command_names: tuple[str, str]
    control_interval_s: float
    trajectory: Trajectory | None
    solve_time_s: float
    iterations: int
    starts: tuple[StartOutcome, ...]
    clairvoyant: bool
    model_version: str
    notes: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def relative_discrepancy(self) -> float | None:
        """discrepancy / |dE| (dimensionless), None on failure."""
        if self.discrepancy is None or self.energy_gain_J_per_kg is None:
            return None
        return self.discrepancy / max(abs(self.energy_gain_J_per_kg), 1e-9)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready; NaN never appears, missing numbers are None)."""
        data = dataclasses.asdict(self)
        data["starts"] = [dataclasses.asdict(s) for s in self.starts]
        return data


@dataclass(frozen=True)
class CirclingResult:
    """Best steady climb once centred in a thermal (3-DOF point mass, steady coordinated circle).

    Attributes:
        climb_rate: w(r) - sink(V, mu) in m/s (positive up), the best over (alpha, bank).
        bank: bank angle mu (rad, positive).
        airspeed: V (m/s).
        radius: circle radius r (m) around the thermal centre.
        alpha: angle of attack (rad).
        sink_rate: the glider's sink through the air at that (V, mu) (m/s, positive down).
        updraft: w(r) at the circle (m/s).
        load_factor: n = L / (m g).
        altitude: h at which the thermal was evaluated (m).
        active_limit: which bound the optimum rests on ("bank", "alpha", "load_factor" or "none").
        ipopt_status: status of the polishing solve.
    """

    climb_rate: float
    bank: float
    airspeed: float
    radius: float
    alpha: float
    sink_rate: float
    updraft: float
    load_factor: float
    altitude: float
    active_limit: str
    ipopt_status: str

    @property
    def energy_rate(self) -> float:
        """Specific-energy rate of the steady climb, g * climb_rate (W/kg = J/kg/s)."""
        from soarbench.model.airframe import GRAVITY

        return GRAVITY * self.climb_rate


def finite_or_none(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)

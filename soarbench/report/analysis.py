"""What the report computes from a list of :class:`EpisodeRecord`: groups, scores and flight facts.

Nothing here renders; every function takes records (from the store or made by hand) and returns
plain values, in a fixed order, so that the same records always give the same report.

Conventions [C]:

* an episode is *flown* when its status is ``ok`` or ``terminated``. Controller errors and solver
  failures are counted and listed, never averaged: their energies say nothing about the controller's
  flying;
* a controller is identified by (name, version); its label is the name, with ``v<version>`` appended
  only when the records hold more than one version of that name;
* the normalised score S = (E - E_ref) / (E_opt - E_ref) (docs/spec.md section 2) pairs a record with the
  ``wings-level`` record (E_ref) and the ``optimal-interface`` record (E_opt) flown on the same
  scenario digest, seed and fidelity; S is *not defined* where E_opt - E_ref < ``MIN_SCORE_SPAN``
  (98.1 J/kg, the energy of 10 m of height): below it the two references are too close for the ratio
  to mean anything (with a floor of 1e-6 J/kg, one S reaches 6.8 on a 50 J/kg span);
* **an early end cannot be gamed**: E is the *scored* energy gain, ``scored_energy_gain``. A flight
  that ends at a limit before the horizon (status ``terminated``) is charged the airframe's still-air
  minimum-sink loss, g w_min, for every second it did not fly, and never scores above the floor: the
  lowest energy gain any flight that survives the horizon can end with, g h_min + V_min^2/2 - E0
  (-804 J/kg for the paper's start). So no terminated flight scores above a surviving one with the same
  energy history, and a crash at 50 s scores below a crash at 99 s. The raw gain at the end,
  ``raw_energy_gain``, is kept as its own column; a terminated flight counts as not surviving.
"""

from __future__ import annotations

import functools
import json
import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np

from soarbench.harness.metrics import CAPTURE_WINDOW_S  # the window of the ``captured`` metric
from soarbench.harness.records import EpisodeRecord, Status
from soarbench.model.airframe import GRAVITY

# The score roles are declared by the plug-ins that provide them, through this entry-point group:
#   E_ref      the trivial glide's controller (baselines: wings-level),
#   E_opt      the interface-optimal reference record (optimal: optimal-interface),
#   references every optimal-control reference record (optimal): drawn as references, never flagged for
#              being above E_opt (the airframe reference is an independent estimate and steady circling an
#              equilibrium climb rate: neither is a flight of the scored plant, so neither can "beat" it).
# ``optimal-mpc`` is a privileged *controller*, scored and flagged like any other. Read them as
# REFERENCE_CONTROLLER, OPTIMAL_CONTROLLER and REFERENCE_NAMES (module attributes, resolved on first use).
SCORE_ROLES_GROUP = "soarbench.score_roles"
_ROLE_ATTRIBUTES = {"REFERENCE_CONTROLLER": "E_ref", "OPTIMAL_CONTROLLER": "E_opt", "REFERENCE_NAMES": "references"}
if TYPE_CHECKING:  # what __getattr__ resolves them to (score_roles: E_ref and E_opt are names)
    REFERENCE_CONTROLLER: str
    OPTIMAL_CONTROLLER: str
    REFERENCE_NAMES: tuple[str, ...]


@functools.cache
def score_roles() -> dict[str, str | tuple[str, ...]]:
    """The declared roles: E_ref and E_opt a controller name each, references a tuple of names.

    An entry point may name a string, a tuple of strings or a controller class (its ``name``). A role no
    installed plug-in declares is a name no record carries, so S is "not computed" and says why; a
    plug-in that fails to load is one warning line.
    """
    import importlib.metadata
    import warnings

    roles: dict[str, str | tuple[str, ...]] = {
        "E_ref": "(no plug-in declares E_ref)", "E_opt": "(no plug-in declares E_opt)", "references": ()}
    for entry in sorted(importlib.metadata.entry_points(group=SCORE_ROLES_GROUP), key=lambda ep: ep.name):
        if entry.name not in roles:
            continue
        try:
            value = entry.load()
        except Exception as error:  # a broken plug-in: the role stays undeclared
            warnings.warn(f"score role {entry.name} ({entry.value}) not loaded: {type(error).__name__}: {error}",
                          stacklevel=2)
            continue
        value = getattr(value, "name", value)
        roles[entry.name] = tuple(value) if entry.name == "references" else str(value)
    return roles


def __getattr__(name: str) -> str | tuple[str, ...]:  # PEP 562: the roles resolve on first use
    if name in _ROLE_ATTRIBUTES:
        return score_roles()[_ROLE_ATTRIBUTES[name]]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def is_reference(name: str) -> bool:
    """True for the optimal-control reference records (the ``references`` score role)."""
    return name in score_roles()["references"]
ENERGY = "energy_gain_J_per_kg"
# S needs a span E_opt - E_ref that means something: at least the energy of 10 m of height [C].
MIN_SCORE_SPAN = GRAVITY * 10.0
# A controller "beats" E_opt when S exceeds 1 by more than this: the reference is then wrong (docs/spec.md section 2).
BEATS_REFERENCE_TOLERANCE = 1e-3


@functools.cache
def is_thermal_kind(kind: object) -> bool:
    """Whether air component ``kind`` (a suite file's ``kind``) is a :class:`~soarbench.atmosphere.Thermal`:
    a built-in one or a registered plug-in's (entry-point group ``soarbench.air``); unknown: False."""
    from soarbench.atmosphere import Thermal
    from soarbench.atmosphere.registry import component_class

    try:
        return isinstance(kind, str) and issubclass(component_class(kind), Thermal)
    except Exception:  # an unknown kind or a plug-in that does not load draws no thermal: never a crash
        return False

FLOWN = (Status.OK, Status.TERMINATED)


def is_flown(record: EpisodeRecord) -> bool:
    """True for ``ok`` and ``terminated`` episodes (the module docstring's convention)."""
    return record.status in FLOWN


def metric(record: EpisodeRecord, name: str) -> float:
    """``record.metrics[name]`` as a float; NaN when absent or not a number."""
    try:
        return float(record.metrics.get(name, math.nan))
    except (TypeError, ValueError):
        return math.nan


def raw_energy_gain(record: EpisodeRecord) -> float:
    """The raw energy gain per unit mass at the episode's end (J/kg) [P], as flown (the stored metric
    ``energy_gain_J_per_kg``), not scored; NaN unless flown."""
    return metric(record, ENERGY) if is_flown(record) else math.nan


def survived(record: EpisodeRecord) -> bool:
    """True for a flight that reached the horizon (status ``ok``)."""
    return record.status == Status.OK


@functools.lru_cache(maxsize=16)
def _min_sink_loss(airframe_json: str) -> float:
    """g w_min (J/kg per s): the airframe's still-air minimum-sink energy loss, from its own polar."""
    from soarbench.atmosphere import Air
    from soarbench.model.airframe import Airframe
    from soarbench.model.plant import make_plant
    from soarbench.model.polar import glide_polar

    airframe = Airframe(**json.loads(airframe_json))
    return GRAVITY * glide_polar("pointmass", plant=make_plant("pointmass", Air(), airframe)).min_sink_rate


def survival_floor(scenario: dict) -> float:
    """The lowest energy gain (J/kg) a flight that survives the horizon can end with:
    g h_min + V_min^2/2 - (g h0 + V0^2/2), the limits and the start of ``scenario`` (a record's dict)."""
    start = scenario["start"]
    start_energy = GRAVITY * float(start["h"]) + 0.5 * float(start["airspeed"]) ** 2
    return GRAVITY * float(scenario["min_altitude"]) + 0.5 * float(scenario["min_airspeed"]) ** 2 - start_energy


def early_end_charge(record: EpisodeRecord) -> float:
    """What a terminated flight is charged (J/kg, >= 0) for the seconds it did not fly (module docstring)."""
    scenario = record.scenario
    flown = metric(record, "duration_s")
    # a record without its duration is charged the whole horizon: the conservative reading
    remaining = float(scenario["horizon"]) - (flown if math.isfinite(flown) else 0.0)
    remaining = max(remaining, 0.0)
    airframe = json.dumps(scenario["airframe"], sort_keys=True)
    return _min_sink_loss(airframe) * remaining


def scored_energy_gain(record: EpisodeRecord) -> float:
    """The *scored* energy gain per unit mass (J/kg): the raw gain for a flight that survived the horizon;
    for one ended at a limit, the raw gain less the early-end charge, at most the survival floor
    (module docstring). NaN unless flown."""
    raw = raw_energy_gain(record)
    if record.status != Status.TERMINATED or not math.isfinite(raw):
        return raw
    return min(raw - early_end_charge(record), survival_floor(record.scenario))


ControllerId = tuple[str, str]  # (name, version)


def controller_id(record: EpisodeRecord) -> ControllerId:
    return (record.controller, record.controller_version)


def controller_labels(records: Iterable[EpisodeRecord]) -> dict[ControllerId, str]:
    """Display label of every (name, version): the name, plus ``v<version>`` where a name has several."""
    versions: dict[str, set[str]] = defaultdict(set)
    for record in records:
        versions[record.controller].add(record.controller_version)
    labels = {}
    for name, found in versions.items():
        for version in found:
            labels[(name, version)] = name if len(found) == 1 else f"{name} v{version}"
    return labels


def controller_sort_key(name: str, roles: Sequence[str] = ()) -> tuple[int, int, str]:
    """Order of controllers in every table: paper roles, the rest, then the references."""
    if name in roles:
        return (0, list(roles).index(name), name)
    roles_declared = score_roles()
    if name == roles_declared["E_ref"]:
        return (2, 0, name)
    if is_reference(name):
        return (3, roles_declared["references"].index(name), name)
    return (1, 0, name)


def ordered_controllers(ids: Iterable[ControllerId], roles: Sequence[str] = ()) -> list[ControllerId]:
    return sorted(set(ids), key=lambda cid: (*controller_sort_key(cid[0], roles), cid[1]))


def populations(ids: Iterable[ControllerId]) -> dict[str, list[ControllerId]]:
    """Training-seed populations among ``ids``: base name -> its members ``base@N`` (two or more seeds)."""
    groups: dict[str, list[ControllerId]] = defaultdict(list)
    for cid in ids:
        base, at, seed = cid[0].rpartition("@")
        if at and seed.isdigit():
            groups[base].append(cid)
    return {base: sorted(group, key=lambda cid: int(cid[0].rpartition("@")[2]))
            for base, group in sorted(groups.items()) if len(group) >= 2}


def population_members(ids: Iterable[ControllerId]) -> set[ControllerId]:
    """The ids among ``ids`` that belong to a training-seed population (:func:`populations`)."""
    return {cid for group in populations(ids).values() for cid in group}


def privileged_ids(records: Iterable[EpisodeRecord]) -> set[ControllerId]:
    """Controllers of which any record is privileged (it read the true air)."""
    return {controller_id(r) for r in records if r.privileged}


# ----------------------------------------------------------------------------- normalised score

PairKey = tuple[str, int, str]  # (scenario digest, seed, fidelity)
ANY_SEED = -1  # the seed of a pair key on a deterministic scenario: every seed flies the same air


def is_seeded(scenario: dict) -> bool:
    """Whether the seed changes the air of a ``Scenario.to_dict()``: some air component has a ``seed``
    field (``Scenario.with_seed`` draws those, e.g. Dryden turbulence); without one every seed is the same air."""
    return any(isinstance(c, dict) and "seed" in c for c in scenario.get("air", []) or [])


def pair_key(record: EpisodeRecord) -> PairKey:
    """What a record is paired on with E_ref and E_opt; on a deterministic scenario any seed's references."""
    seed = int(record.seed) if is_seeded(record.scenario) else ANY_SEED
    return (record.scenario_digest, seed, record.fidelity)


def _flight_identity(record: EpisodeRecord) -> tuple:
    """What makes two records of one controller, scenario and fidelity the same flight (decision times aside)."""
    outcome = tuple(np.float64(metric(record, name)).tobytes() for name in (ENERGY, "duration_s", "altitude_gain_m"))
    return (record.suite, controller_id(record), record.scenario_digest, record.fidelity, record.status,
            record.end_reason, outcome)


def distinct_flights(records: Sequence[EpisodeRecord]) -> tuple[list[EpisodeRecord], int]:
    """``records`` without copies, and how many were dropped: on a deterministic scenario (not
    :func:`is_seeded`) records of other seeds with the same outcome are the same flight flown again, so
    only the first (in ``records``' order) counts [C]. A controller whose flight depends on its seed
    (its own random draws) keeps each distinct flight."""
    seen: set[tuple] = set()
    kept = []
    for record in records:
        if not is_seeded(record.scenario):
            identity = _flight_identity(record)
            if identity in seen:
                continue
            seen.add(identity)
        kept.append(record)
    return kept, len(records) - len(kept)


@dataclass(frozen=True)
class ScoreSet:
    """The normalised score of every record that has both references, and what stopped the others.

    ``scores`` maps the record's position in the input list to S (dimensionless; 0 = wings-level,
    1 = interface-optimal). ``missing`` lists one line per (suite, fidelity, reason) and ``beats`` one line per
    record that scored above 1 (docs/spec.md section 2: that reference is then wrong).
    """

    scores: dict[int, float]
    missing: tuple[str, ...]
    beats: tuple[str, ...]
    references_present: bool


def energies_by_pair(records: Sequence[EpisodeRecord], name: str) -> dict[PairKey, float]:
    """:func:`pair_key` -> the scored energy gain (J/kg, :func:`scored_energy_gain`) of controller ``name``'s
    flown records with a finite one: E_ref or E_opt of S for the reference controllers."""
    energies: dict[PairKey, float] = {}
    for record in records:
        if record.controller != name or not is_flown(record):
            continue
        value = scored_energy_gain(record)
        # several versions of a reference on one key: the first in the records' order wins, so the
        # choice is deterministic; provenance lists the versions.
        if math.isfinite(value) and pair_key(record) not in energies:
            energies[pair_key(record)] = value
    return energies


def normalised_scores(records: Sequence[EpisodeRecord]) -> ScoreSet:
    """S = (E - E_ref) / (E_opt - E_ref) for every flown record (module docstring)."""
    reference, optimal = cast(str, score_roles()["E_ref"]), cast(str, score_roles()["E_opt"])
    e_ref = energies_by_pair(records, reference)
    e_opt = energies_by_pair(records, optimal)
    scores: dict[int, float] = {}
    counts: dict[tuple[str, str, str], int] = defaultdict(int)
    totals: dict[tuple[str, str], int] = defaultdict(int)
    beats = []
    for index, record in enumerate(records):
        if not is_flown(record):
            continue
        energy = scored_energy_gain(record)
        if not math.isfinite(energy):
            continue
        group = (record.suite, record.fidelity)
        totals[group] += 1
        key = pair_key(record)
        if key not in e_ref:
            counts[(*group, f"no flown {reference} record (E_ref)")] += 1
            continue
        if key not in e_opt:
            counts[(*group, f"no flown {optimal} record (E_opt)")] += 1
            continue
        span = e_opt[key] - e_ref[key]
        if span < MIN_SCORE_SPAN:
            counts[(*group, f"S not defined: E_opt - E_ref < {MIN_SCORE_SPAN:.1f} J/kg (the energy of 10 m;"
                            " the optimum hardly beats wings-level)")] += 1
            continue
        score = (energy - e_ref[key]) / span
        scores[index] = score
        # only a flight that reached the horizon can beat the reference, which must fly all of it: an
        # episode ended early by a limit stopped losing energy there, and its score says nothing about E_opt
        if (score > 1.0 + BEATS_REFERENCE_TOLERANCE and not is_reference(record.controller)
                and record.status == Status.OK):
            beats.append(f"{record.suite} / {record.scenario_name} / {record.fidelity} / seed {record.seed}:"
                         f" {record.controller}"
                         f" scores S = {score:.3f} > 1, above {optimal}: that reference is wrong"
                         " there (docs/spec.md section 2)")
    missing = tuple(f"{suite} ({fidelity}): S not computed for {count} of {totals[(suite, fidelity)]} flown"
                    f" episodes: {reason}" for (suite, fidelity, reason), count in sorted(counts.items()))
    return ScoreSet(scores, missing, tuple(beats), bool(e_ref) and bool(e_opt))


# ------------------------------------------------------------------------------ flight facts


def column(record: EpisodeRecord, name: str) -> np.ndarray | None:
    """A trajectory column as float64, or None when the record has none (or it is empty)."""
    values = record.trajectory.get(name) if record.trajectory else None
    if values is None or len(values) == 0:
        return None
    return np.asarray(values, dtype=float)


def airspeed_series(record: EpisodeRecord) -> np.ndarray | None:
    """Airspeed (m/s) at 1 s: the ``airspeed`` column, else from E = g h + V^2/2 [P].

    The 6-DOF trajectory stores body velocities over the ground, not the airspeed; the energy column
    holds the airspeed's kinetic term, so V = sqrt(2 (E - g h)) recovers it for either fidelity.
    """
    direct = column(record, "airspeed")
    if direct is not None:
        return direct
    energy, altitude = column(record, "energy"), column(record, "h")
    if energy is None or altitude is None or energy.size != altitude.size:
        return None
    return np.sqrt(np.clip(2.0 * (energy - GRAVITY * altitude), 0.0, None))


def turn_direction(record: EpisodeRecord, window_s: float = CAPTURE_WINDOW_S) -> str | None:
    """``"cw"`` or ``"ccw"`` seen from above over the last ``window_s`` seconds, None if unknown.

    From the ground track: in the x-north / y-east frame the track angle atan2(dy, dx) grows when
    the glider turns clockwise (right) seen from above, so the sign of its net change decides [P: the
    paper's clockwise = right turn]. Needs at least three samples in the window.
    """
    t, x, y = column(record, "t"), column(record, "x"), column(record, "y")
    if t is None or x is None or y is None:
        return None
    window = t >= t[-1] - window_s
    dx, dy = np.diff(x[window]), np.diff(y[window])
    moving = np.hypot(dx, dy) > 1e-9
    if np.count_nonzero(moving) < 2:
        return None
    track = np.unwrap(np.arctan2(dy[moving], dx[moving]))
    change = float(track[-1] - track[0])
    if abs(change) < 1e-6:
        return None
    return "cw" if change > 0 else "ccw"


def first_thermal(scenario: dict) -> dict | None:
    """The first thermal component of a ``Scenario.to_dict()``, or None."""
    for component in scenario.get("air", []) or []:
        if isinstance(component, dict) and is_thermal_kind(component.get("kind")):
            return component
    return None


def has_kind(scenario: dict, kind: str) -> bool:
    return any(isinstance(c, dict) and c.get("kind") == kind for c in scenario.get("air", []) or [])


def start_of(scenario: dict) -> tuple[float, float]:
    """Start (x north, y east) in m of a ``Scenario.to_dict()``; NaN where absent."""
    start = scenario.get("start", {}) or {}
    try:
        return float(start.get("x", math.nan)), float(start.get("y", math.nan))
    except (TypeError, ValueError):
        return math.nan, math.nan


def regrets(records: Sequence[EpisodeRecord]) -> dict[int, float]:
    """Regret E_opt - E (J/kg) of every flown record with a flown ``optimal-interface`` record on the
    same scenario digest, seed and fidelity; keyed by the record's position in ``records``."""
    e_opt = energies_by_pair(records, cast(str, score_roles()["E_opt"]))
    out: dict[int, float] = {}
    for index, record in enumerate(records):
        energy = scored_energy_gain(record)
        if math.isfinite(energy) and pair_key(record) in e_opt:
            out[index] = e_opt[pair_key(record)] - energy
    return out

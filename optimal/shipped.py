"""Shipped optimal references: the built-in suites' ceilings as data that every run re-checks.

Solving the paper suite's references takes hours on two cores; re-flying them takes milliseconds. So
the references of the built-in suites ship with the package (``optimal/data/references.json``), one
entry per solve, keyed by

    (scenario digest, seed, fidelity, reference, reference version, model version)

(``seed`` is ``null`` for air without turbulence: one solve serves every seed). An interface entry
holds the 1 s (theta_cmd, phi_cmd) sequence; an airframe entry the (alpha, bank) controls and their
interval; both hold the re-simulated energy, the NLP's own energy, IPOPT's status and iterations and
how the solve was made. A stored solver failure ships too (no commands, no energy), so a run lists it
instead of spending ten minutes to fail again.

Nothing is taken on trust: before a run uses an entry, its commands are flown again from the
scenario's start through the same ``Plant.step`` the environment steps (the airframe controls through
the airframe reference's own re-simulation), and the entry is refused, with one line naming the
scenario, when the flown energy differs from the shipped one by more than ``RESIMULATION_TOLERANCE``
(``TURBULENT_RESIMULATION_TOLERANCE`` for a turbulent seed, whose flight is chaotic) or the flight
leaves the episode's limits. A model change cannot reach a stale entry at all: the model and
reference versions are in the key.

The file is a function of a results store (:func:`export_entries`): no wall-clock time, date or path
is in it, entries are sorted and numbers written with Python's shortest round-trip ``repr``, so the
same solves give the same bytes (``tests/optimal/test_shipped.py``).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from soarbench.harness.records import EpisodeRecord, Status
from soarbench.model.airframe import MODEL_VERSION
from soarbench.optimal.names import REFERENCES, reference_version
from soarbench.optimal.result import OPTIMAL_VERSION, ReferenceResult, Trajectory
from soarbench.scenarios import Scenario

SHIPPED_FILE = Path(__file__).parent / "data" / "references.json"
FORMAT = 1
# sha256 of SHIPPED_FILE as the maintainers exported it (``soarbench optimal export`` rewrites this line when it
# writes the package's file; tests/optimal/test_shipped_pin.py checks the two agree). A package file with any
# other content is refused: its commands would still be re-flown, but a consistent forgery (any commands plus
# the energy they really fly to) re-flies perfectly and would pass for the ceiling.
SHIPPED_SHA256 = "3cc41de72d148abb70658182a8d605e36b5965c56118f5dad9f0280793cbb2ff"
# the words that mark a record made from a user's --shipped FILE (its message; the report's provenance counts them)
USER_SUPPLIED = "user-supplied references file"

# The flown energy of an entry must match the shipped one to this (J/kg): the same commands through
# the same Plant.step give the same flight to rounding (~1e-9 J/kg between compiled C and CasADi's
# virtual machine), while one command changed by 0.01 rad moves a 100 s flight by far more.
RESIMULATION_TOLERANCE = 1e-6
# The same for a turbulent entry (seed given), whose flight can be chaotic. Measured on paper-t6 seeds 0 and 1
# as first solved (2026-12-20): compiled C and the virtual machine still fly them bit-identically, but every
# command moved by one ulp (random signs) moves the energy by up to 1.0e-6 J/kg, and by 1e-12 rad up to
# 0.04 J/kg; the first command alone moved by 1e-9 rad, by 13-44 J/kg (the 90th: by 1e-7 J/kg, little time
# is left to amplify it). Chaos belongs to the flight, not to the scenario: seed 1's re-solved flight and the
# bell-dryden entries re-fly within 1e-3 J/kg after that 1e-9 rad change. So a machine whose libm rounds one
# cosine differently could miss 1e-6; 1e-3 J/kg keeps ~1000x that margin over the sharpest flight measured,
# and an entry is still used only where its commands fly its energy to 1e-3 J/kg.
TURBULENT_RESIMULATION_TOLERANCE = 1e-3

# A stored record's energy and its commands re-flown may differ by this much (J/kg): records flown before
# the runner drove the plant directly saw each command through a [-1, 1] action and back (~1e-13 rad),
# which turbulence amplifies to ~1e-3 J/kg over 100 s. The file holds the re-flown value.
EXPORT_TOLERANCE = 0.05

# `soarbench optimal --verify`: a fresh solve agrees with a shipped ceiling within this fraction of
# |dE| (IPOPT's tolerances on O(1)-scaled variables give ~1e-6; other compilers or BLAS may take
# another path to the same optimum).
VERIFY_TOLERANCE = 1e-3

_KINDS = {"optimal-interface": "interface", "optimal-airframe": "airframe"}
SHIPPED_REFERENCES = tuple(_KINDS)


class RefusedReference(ValueError):
    """A shipped entry whose commands do not re-fly to its energy (one line, naming the scenario)."""


@dataclass(frozen=True)
class ShippedKey:
    """What a shipped entry answers; ``seed`` is None for air without turbulence."""

    scenario_digest: str
    seed: int | None
    fidelity: str
    reference: str
    reference_version: str
    model_version: str


def _key_of(entry: Mapping[str, Any]) -> ShippedKey:
    return ShippedKey(entry["scenario_digest"], entry["seed"], entry["fidelity"], entry["reference"],
                      entry["reference_version"], entry["model_version"])


def is_package_file(path: str | Path) -> bool:
    """Whether ``path`` is the package's own shipped file (pinned by SHIPPED_SHA256), not a user's."""
    try:
        return Path(path).resolve() == SHIPPED_FILE.resolve()
    except OSError:
        return False


def _read(path: Path) -> dict[str, Any]:
    raw = path.read_bytes()
    if is_package_file(path) and hashlib.sha256(raw).hexdigest() != SHIPPED_SHA256:
        raise ValueError(f"{path}: the package's shipped references do not match the sha256 pinned in"
                         f" optimal/shipped.py (SHIPPED_SHA256 {SHIPPED_SHA256[:12]}..., the file"
                         f" {hashlib.sha256(raw).hexdigest()[:12]}...): changed after export; reinstall soarbench,"
                         " or pass your own file as --shipped FILE (re-flown and marked user-supplied)")
    data = json.loads(raw.decode("utf-8"))
    if data.get("format") != FORMAT:
        raise ValueError(f"{path}: shipped references format {data.get('format')!r}, this soarbench reads {FORMAT}")
    return data


_warned: set[Path] = set()  # user files whose untrusted failures were already warned of (one line per file)


def load_entries(path: str | Path = SHIPPED_FILE) -> dict[ShippedKey, dict[str, Any]]:
    """The entries of a shipped file by key (an absent file has none).

    The package's file must match SHIPPED_SHA256. Any other file is user-supplied: each entry is marked
    (``user_supplied``: its records say so in their message, :func:`result_of`), and its ``solver_failure``
    entries are not taken at all (a failure cannot be re-flown, so it would be trusted blindly: the solve is
    run instead), with one warning line on stderr per file.
    """
    path = Path(path)
    if not path.exists():
        return {}
    entries = _read(path)["entries"]
    if is_package_file(path):
        return {_key_of(e): e for e in entries}
    kept = {_key_of(e): {**e, "user_supplied": path.name} for e in entries if e.get("status") == Status.OK}
    failures = len(entries) - len(kept)
    if failures and path.resolve() not in _warned:
        _warned.add(path.resolve())
        print(f"warning: --shipped {path}: {failures} solver_failure entr{'y' if failures == 1 else 'ies'} of a"
              f" {USER_SUPPLIED} not trusted (a failure cannot be re-flown): solved instead", file=sys.stderr)
    return kept


def verify_tolerance(path: str | Path = SHIPPED_FILE) -> float:
    """The relative tolerance a fresh solve must meet to agree with the file's ceilings (stored in it)."""
    return float(_read(Path(path))["verify_tolerance"])


def entry_from_record(record: EpisodeRecord, turbulent: bool) -> dict[str, Any] | None:
    """The shipped entry of one stored reference record (None for a kind that is not shipped).

    ``turbulent``: the record's air has turbulence, so the entry is for its seed only.
    """
    if record.controller not in _KINDS or record.status not in (Status.OK, Status.SOLVER_FAILURE):
        return None
    m = record.metrics

    def number(name: str) -> float | None:
        value = m.get(name)
        return None if value is None or not math.isfinite(value) else float(value)

    entry: dict[str, Any] = {
        "reference": record.controller, "scenario_digest": record.scenario_digest,
        "scenario_name": record.scenario_name, "seed": int(record.seed) if turbulent else None,
        "fidelity": record.fidelity, "reference_version": record.controller_version,
        "model_version": MODEL_VERSION, "optimal_version": OPTIMAL_VERSION, "status": record.status,
        "how": _how_it_was_made(record.message or "", record.status),
        "ipopt_iterations": int(m.get("ipopt_iterations", -1)),
        "starts_tried": int(m.get("starts_tried", 0)), "starts_converged": int(m.get("starts_converged", 0)),
        "energy_gain_J_per_kg": number("energy_gain_J_per_kg") if record.status == Status.OK else None,
        "nlp_energy_gain_J_per_kg": number("nlp_energy_gain_J_per_kg"),
    }
    if record.status != Status.OK:
        return entry
    tr = record.trajectory
    if record.controller == "optimal-interface":
        entry["commands"] = [[float(a), float(b)] for a, b in zip(tr["pitch_cmd"][1:], tr["roll_cmd"][1:], strict=True)]
    else:
        entry["control_interval_s"] = float(tr["t"][1] - tr["t"][0])
        entry["controls"] = [[float(a), float(b)] for a, b in zip(tr["alpha"][1:], tr["bank"][1:], strict=True)]
    return entry


# The parts of a reference record's message that say how it was solved, in the order they are kept.
_HOW = ("IPOPT", "best flown iterate", "a flight of these commands", "3-DOF point mass", "alpha in", "grid values",
        "through turbulence", "re-solved from", "warm start", "the mirror image", "clairvoyant")


def _how_it_was_made(message: str, status: str) -> str:
    """How a stored reference was solved, from its message, in a canonical order (so a record made
    from a shipped entry exports the same text again). A failure's message is kept whole."""
    if status != Status.OK:
        return message.removesuffix(" (shipped reference)")
    parts = [p.strip().removeprefix("shipped: ") for p in message.split(";")]
    kept = []
    for prefix in _HOW:
        kept += [p for p in dict.fromkeys(parts) if p.startswith(prefix) and p not in kept]
    return "; ".join(kept)


def export_entries(records: Iterable[EpisodeRecord], scenarios: Mapping[str, Scenario]) -> list[dict[str, Any]]:
    """Shipped entries of the stored references of ``scenarios`` (digest -> scenario), one per solve.

    A solve stored under several suites (or, without turbulence, several seeds) is one entry; the
    scenario name kept is the first in (suite, name) order, for people only (the digest is the key).
    Where the records of one key differ (stores of an older solve and of its ``--improve`` re-solve), the
    best one is kept, whatever order the records come in: a solved reference over a failure, then the one
    that gains more by over EXPORT_TOLERANCE (within it, the first).
    """
    from soarbench.optimal.interface import is_clairvoyant

    by_key: dict[ShippedKey, dict[str, Any]] = {}
    for record in sorted(records, key=lambda r: (r.suite, r.scenario_name, r.seed)):
        scenario = scenarios.get(record.scenario_digest)
        if scenario is None or record.controller_version != reference_version(record.controller):
            continue  # not of these suites, or solved by another version of the reference
        entry = entry_from_record(record, is_clairvoyant(scenario))
        if entry is None or not _better(entry, by_key.get(_key_of(entry))):
            continue
        if entry["reference"] == "optimal-interface" and entry["status"] == Status.OK:
            # the shipped energy is what the commands fly to through Plant.step, as result_of checks it
            flight = scenario.with_seed(int(record.seed))
            flown, _, _ = _fly_interface(flight, np.asarray(entry["commands"], dtype=float).T)
            if abs(flown - entry["energy_gain_J_per_kg"]) > EXPORT_TOLERANCE:
                raise ValueError(f"{_where(entry)}: its commands fly to {flown:.6f} J/kg, its record says"
                                 f" {entry['energy_gain_J_per_kg']:.6f}: not exported")
            entry["energy_gain_J_per_kg"] = flown
        by_key[_key_of(entry)] = entry
    return sorted(by_key.values(), key=entry_order)


def entry_order(entry: Mapping[str, Any]) -> tuple[str, str, int]:
    """The order of a shipped file's entries: reference, scenario digest, seed (none first)."""
    return entry["reference"], entry["scenario_digest"], -1 if entry["seed"] is None else int(entry["seed"])


def _better(entry: Mapping[str, Any], kept: Mapping[str, Any] | None) -> bool:
    """Whether ``entry`` replaces ``kept``, the entry of the same key so far (None: there is none)."""
    if kept is None:
        return True
    energy, kept_energy = entry["energy_gain_J_per_kg"], kept["energy_gain_J_per_kg"]
    if energy is None:
        return False
    # the same solve stored twice gains the same to EXPORT_TOLERANCE; it keeps its first record (and name)
    return kept_energy is None or energy > kept_energy + EXPORT_TOLERANCE


def beaten_entries(entries: Iterable[Mapping[str, Any]], records: Iterable[EpisodeRecord]) -> list[str]:
    """One line per interface entry that a stored controller flight gains more than (by EXPORT_TOLERANCE, J/kg).

    A controller flies the same (theta_cmd, phi_cmd) interface through the same 6-DOF plant, so a flight
    above the interface ceiling shows the NLP stopped at a poorer local optimum: ``soarbench optimal
    --improve`` re-solves from that flight (README, "Shipped references"). A shipped failure is beaten by
    any whole flight. Airframe entries are not checked here: the point mass lacks the 6-DOF's pitch-rate
    lift, so a 6-DOF flight may lie a little above its ceiling without any solve being at fault. The
    clairvoyant ``optimal-mpc`` is a controller here, as for ``--improve``.
    """
    best: dict[tuple[str, int], EpisodeRecord] = {}  # the best whole 6-DOF flight of each (digest, seed)
    for r in records:
        if r.fidelity != "sixdof" or r.status != Status.OK or r.controller in REFERENCES:
            continue
        key = (r.scenario_digest, int(r.seed))
        if key not in best or r.metrics["energy_gain_J_per_kg"] > best[key].metrics["energy_gain_J_per_kg"]:
            best[key] = r
    lines = []
    for entry in entries:
        if entry["reference"] != "optimal-interface":
            continue
        flights = [r for (digest, seed), r in best.items() if digest == entry["scenario_digest"]
                   and (entry["seed"] is None or seed == entry["seed"])]
        if not flights:
            continue
        rival = max(flights, key=lambda r: r.metrics["energy_gain_J_per_kg"])
        energy, shipped = rival.metrics["energy_gain_J_per_kg"], entry["energy_gain_J_per_kg"]
        if shipped is None or energy > shipped + EXPORT_TOLERANCE:
            ceiling = "a solver failure" if shipped is None else f"{shipped:.1f} J/kg"
            lines.append(f"{_where(entry)}: {rival.controller} (seed {rival.seed}) flew {energy:.1f} J/kg, above"
                         f" the ceiling ({ceiling}); run `soarbench optimal --improve` on the store that holds both")
    return lines


def below_tracked_airframe(entries: Iterable[Mapping[str, Any]], scenarios: Mapping[str, Scenario]) -> list[str]:
    """One line per turbulent interface entry that the 6-DOF flying its own airframe entry's path beats.

    Through turbulence the interface reference is only the best flight IPOPT visited, so where its
    airframe reference gains more, the 6-DOF tracking that path (:func:`soarbench.optimal.guesses.tracking_guess`)
    is the rival ``--improve`` tries; after ``--improve`` it gains no more than the entry (to 1e-3 J/kg,
    the turbulent re-flight's tolerance). Each check flies ~5 s of CPU, so it runs where the file is
    written, not in ``make test`` (which checks one flight).
    """
    from soarbench.optimal.airframe import tracked_by_sixdof

    entries = [e for e in entries if e["seed"] is not None and e["status"] == Status.OK]
    interface = {(e["scenario_digest"], e["seed"]): e for e in entries if e["reference"] == "optimal-interface"}
    lines = []
    for entry in entries:
        rival = interface.get((entry["scenario_digest"], entry["seed"]))
        if entry["reference"] != "optimal-airframe" or rival is None or entry["scenario_digest"] not in scenarios:
            continue
        if entry["energy_gain_J_per_kg"] <= rival["energy_gain_J_per_kg"] + TURBULENT_RESIMULATION_TOLERANCE:
            continue  # the airframe entry is no better: its path is no rival (as for --improve)
        flight = scenarios[entry["scenario_digest"]].with_seed(entry["seed"])
        guess = tracked_by_sixdof(flight, np.asarray(entry["controls"], dtype=float).T,
                                  float(entry["control_interval_s"]))
        if guess is not None and guess.energy_gain > rival["energy_gain_J_per_kg"] + TURBULENT_RESIMULATION_TOLERANCE:
            lines.append(f"{_where(rival)}: its airframe path flown by the 6-DOF ({guess.label}) gains"
                         f" {guess.energy_gain:.1f} J/kg, above the entry's {rival['energy_gain_J_per_kg']:.1f};"
                         f" run `soarbench optimal --improve` on the store that holds both")
    return lines


def write_entries(path: str | Path, entries: list[dict[str, Any]]) -> None:
    """Write a shipped file: sorted, deterministic (module docstring), one entry per line.

    Writing the package's own file also pins it: the SHIPPED_SHA256 line of this module is rewritten to the
    new file's sha256 (a maintainer's step, in a source checkout; commit both together).
    """
    header = {"format": FORMAT, "resimulation_tolerance_J_per_kg": RESIMULATION_TOLERANCE,
              "turbulent_resimulation_tolerance_J_per_kg": TURBULENT_RESIMULATION_TOLERANCE,
              "verify_tolerance": VERIFY_TOLERANCE}
    lines = [json.dumps(e, sort_keys=True, separators=(",", ":"), allow_nan=False) for e in entries]
    head = json.dumps(header, sort_keys=True, allow_nan=False)[:-1]  # one entry per line: a diff shows the solve
    text = head + ', "entries": [\n' + ",\n".join(lines) + "\n]}\n"
    json.loads(text)  # the file is plain JSON
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(text)
    if is_package_file(path):
        pin(hashlib.sha256(text.encode("utf-8")).hexdigest())


def pin(digest: str, module: Path = Path(__file__)) -> None:
    """Rewrite this module's SHIPPED_SHA256 line to ``digest`` (the exporter's step: the code pins the data)."""
    source = module.read_text()
    pinned, count = re.subn(r'^SHIPPED_SHA256 = "[0-9a-f]*"$', f'SHIPPED_SHA256 = "{digest}"', source, flags=re.M)
    if count != 1:
        raise RuntimeError(f"{module}: no single SHIPPED_SHA256 line to pin the shipped file's sha256 in")
    module.write_text(pinned)


def _where(entry: Mapping[str, Any]) -> str:
    seed = "" if entry["seed"] is None else f" seed {entry['seed']}"
    return f"{entry['reference']} of {entry['scenario_name']}{seed} ({entry['scenario_digest']})"


def result_of(entry: Mapping[str, Any], scenario: Scenario) -> ReferenceResult:
    """The entry as a :class:`ReferenceResult`, after flying its commands again (module docstring).

    Raises:
        RefusedReference: the flown energy differs from the shipped one, or the flight leaves limits.
    """
    kind = _KINDS[entry["reference"]]
    common = dict(kind=kind, scenario_name=scenario.name, scenario_digest=scenario.digest(),
                  command_names=("pitch_cmd", "roll_cmd") if kind == "interface" else ("alpha", "bank"),
                  solve_time_s=math.nan, iterations=int(entry["ipopt_iterations"]), starts=(),
                  clairvoyant=entry["seed"] is not None, model_version=f"model {entry['model_version']}",
                  # the mark is a part of its own: _how_it_was_made drops it, so a store filled from a file
                  # exports the same file again
                  notes=(f"shipped: {entry['how']}" + (f"; {USER_SUPPLIED} {entry['user_supplied']}, re-flown here,"
                                                      " not the package's pinned references"
                                                      if entry.get("user_supplied") else ""),))
    if entry["status"] != Status.OK:
        return ReferenceResult(status="solver_failure", ipopt_status=entry["how"], energy_gain_J_per_kg=None,
                               nlp_energy_gain=None, discrepancy=None, commands=(), trajectory=None,
                               control_interval_s=1.0, **common)
    if kind == "interface":
        commands, interval = np.asarray(entry["commands"], dtype=float).T, 1.0
        flown, inside, trajectory = _fly_interface(scenario, commands)
    else:
        commands = np.asarray(entry["controls"], dtype=float).T
        interval = float(entry["control_interval_s"])
        flown, inside, trajectory = _fly_airframe(scenario, commands, interval)
    shipped = float(entry["energy_gain_J_per_kg"])
    tolerance = RESIMULATION_TOLERANCE if entry["seed"] is None else TURBULENT_RESIMULATION_TOLERANCE
    if not (math.isfinite(flown) and abs(flown - shipped) <= tolerance and inside):
        why = "leaves the episode's limits" if not inside and math.isfinite(flown) else \
            f"re-flies to {flown:.6f} J/kg, shipped {shipped:.6f} J/kg"
        raise RefusedReference(f"shipped reference {_where(entry)} refused: its commands {why}"
                               f" (the data file was changed, or the plant differs); not used")
    nlp = entry["nlp_energy_gain_J_per_kg"]
    return ReferenceResult(status="ok", ipopt_status=entry["how"].split(";")[0].removeprefix("IPOPT ").strip(),
                           energy_gain_J_per_kg=flown, nlp_energy_gain=nlp,
                           discrepancy=None if nlp is None else abs(flown - nlp),
                           commands=tuple((float(a), float(b)) for a, b in commands.T),
                           trajectory=trajectory, control_interval_s=interval, **common)


def _fly_interface(scenario: Scenario, commands: np.ndarray) -> tuple[float, bool, Trajectory]:
    from soarbench.model.plant import Fidelity, make_plant
    from soarbench.optimal.interface import fly_commands

    if commands.shape != (2, scenario.steps):
        raise RefusedReference(f"shipped reference of {scenario.name} refused: {commands.shape[1]} commands,"
                               f" the horizon needs {scenario.steps}")
    return fly_commands(make_plant(Fidelity.SIXDOF, scenario.air, scenario.airframe), scenario, commands)


def _fly_airframe(scenario: Scenario, controls: np.ndarray, interval: float) -> tuple[float, bool, Trajectory]:
    from soarbench.optimal.airframe import resimulate_controls

    steps = scenario.horizon / interval
    if controls.shape[0] != 2 or abs(steps - round(steps)) > 1e-9 or controls.shape[1] != round(steps):
        raise RefusedReference(f"shipped reference of {scenario.name} refused: {controls.shape[1]} controls of"
                               f" {interval:g} s do not span the {scenario.horizon:g} s horizon")
    gain, inside, trajectory = resimulate_controls(scenario, controls, interval)
    return gain, inside, trajectory


@dataclass(frozen=True)
class Export:
    """What :func:`export_references` wrote: the entries, and the interface ceilings a rival flight beats."""

    entries: list[dict[str, Any]]
    beaten: list[str]


def export_references(stores: Iterable[str | Path], suites: Iterable[str], out: str | Path = SHIPPED_FILE) -> Export:
    """Write the shipped file ``out`` of the references stored in ``stores`` (``soarbench optimal export``).

    The maintainers' step after ``make paper`` (docs/references.md): every interface and airframe reference of the
    ``suites``' scenarios stored in the stores, one entry per solve (a solve stored under several suites is kept once,
    as :func:`export_entries` says). It lists, and writes the file all the same, every interface entry that lies below
    a rival flight ``--improve`` would try: a stored controller's (:func:`beaten_entries`) or its own airframe path
    flown (:func:`below_tracked_airframe`). Raises ``ValueError`` (one line, nothing written) for a suite that does not
    load or a store that does not open.
    """
    from soarbench.harness.store import ResultStore
    from soarbench.suites import SuiteError, load_suite

    try:
        scenarios = {sc.digest(): sc for name in suites for sc in load_suite(name).scenarios}
    except SuiteError as error:
        raise ValueError(str(error)) from None
    records, flights = [], []
    for path in stores:
        with ResultStore(path, readonly=True) as store:
            for name in SHIPPED_REFERENCES:
                records += store.records(controller=name, with_trajectories=True)
            flights += [r for r in store.records() if r.scenario_digest in scenarios]
    entries = export_entries(records, scenarios)
    write_entries(out, entries)
    return Export(entries, beaten_entries(entries, flights) + below_tracked_airframe(entries, scenarios))

"""The source paper's Tables 2-6: its findings, and a stated rule that checks each against soarbench.

The paper (Aerospace 10(10):895, 2023) lost every J/kg number of its tables in extraction; what is
left is qualitative (docs/spec.md section 1, the table "The paper's tables, as scenario suites"). Each
finding below is that text, hard-coded with its source, and comes with a rule that turns soarbench's
numbers into a verdict per scenario (the "reproduces?" column) and per table.

Definitions used by every rule [C]:

* a controller *succeeds* on a scenario when more than half of its flown seeds end ``captured``
  (metric ``captured`` = 1: circling inside one thermal radius over the last 30 s without losing
  height, ``soarbench.harness.metrics``) **and** gain energy (scored energy gain > 0,
  ``soarbench.report.analysis.scored_energy_gain``); it *fails* otherwise;
* it *gains energy* when its mean scored energy gain over the flown seeds is > 0 J/kg;
* a scenario's verdict is "no" when any check fails, "n/a" when a check cannot be made (the controller
  is missing from the results, flew no episode, or a trajectory is missing) and none failed, "yes"
  when all pass, and "—" where the paper states nothing for that scenario;
* a table's verdict combines its scenarios' verdicts and its table-wide checks the same way.

The controllers are found by role (``td3``, ``optimised-td3``, ``fixed-attitude``); ``roles`` maps a
role to the controller name in the results (default: the role's own name).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from soarbench.harness.records import FAILED_STATUSES, EpisodeRecord, Status
from soarbench.report import analysis as an

TD3, OPTIMISED, FIXED = "td3", "optimised-td3", "fixed-attitude"
ROLES = (TD3, OPTIMISED, FIXED)
DEFAULT_ROLES: dict[str, str] = {role: role for role in ROLES}
# The paper's fixed-attitude agent is tuned per scenario [P]: where the records hold the tuned variant
# (soarbench.baselines.fixed_attitude), it plays the role; the untuned one otherwise.
TUNED_FIXED = "fixed-attitude-tuned"


def default_roles(records: Sequence[EpisodeRecord]) -> dict[str, str]:
    """Role -> controller name for ``records`` (module docstring; the tuned fixed attitude when present)."""
    roles = dict(DEFAULT_ROLES)
    if any(r.controller == TUNED_FIXED for r in records):
        roles[FIXED] = TUNED_FIXED
    return roles
_TOL = 1e-6  # m or m/s: scenario parameters are compared with this tolerance

PAPER_SOURCE = ("Aerospace 10(10):895 (2023), \"Energy-Harvesting Strategy Investigation for Glider"
                " Autonomous Soaring Using Reinforcement Learning\"")


@dataclass(frozen=True)
class Finding:
    """One paper table: what it tested, what the paper found, where it says so, and the rule."""

    table: str  # "t2" ... "t6"
    number: int
    suite: str
    scenario: str
    finding: str  # docs/spec.md section 1, verbatim
    source: str
    figures: str  # the paper's figures of this table, which the report redraws
    rule: str


PAPER_FINDINGS: dict[str, Finding] = {
    "t2": Finding(
        "t2", 2, "paper-t2", "round thermal, starts (±50, ±50) m, heading +x",
        "TD3 locates and circles the centre from all four; prefers clockwise",
        f"{PAPER_SOURCE}, section 3.3, Table 2, Figure 5 (and section 4.2, Figure 10); via docs/spec.md section 1",
        "Figures 5 and 10",
        "per start: td3 succeeds (captured and scored energy gain > 0). Table: every start reproduces, and td3's"
        " captured flights turn clockwise (net track-angle change over the last 30 s > 0 seen from"
        " above) at more starts than anticlockwise.",
    ),
    "t3": Finding(
        "t3", 3, "paper-t3", "round thermal, start (x0, −50), x0 ∈ {−40, −50, −70, −90, −100}; Fig. 11 adds"
        " −500, −780",
        "TD3 succeeds to −90, fails at −100 (flies away); gain at −40 lower than at −50/−70; optimised TD3"
        " succeeds at −100, −500, −780",
        f"{PAPER_SOURCE}, section 3.3, Table 3, Figure 6a (and section 4.2, Figure 11);"
        " via docs/spec.md section 1",
        "Figures 6a and 11",
        "per start (x0, −50): td3 succeeds for −90 ≤ x0 ≤ −40; td3 fails for x0 ≤ −100 (the paper shows"
        " −100, and says TD3 misses the centre at both far starts of Figure 11 [I]); optimised-td3 succeeds"
        " at x0 = −100, −500, −780. Table: every start reproduces, and td3's mean scored energy gain at x0 = −40 is"
        " below its gains at both −50 and −70.",
    ),
    "t4": Finding(
        "t4", 4, "paper-t4", "round thermal, start (−50, −50), w_max swept (2 … 8 m/s)",
        "TD3 succeeds for w_max ≥ 4, fails at ≤ 2; optimised TD3 succeeds at 2",
        f"{PAPER_SOURCE}, section 3.3, Table 4, Figure 6b (and section 4.2, Figure 12);"
        " via docs/spec.md section 1",
        "Figures 6b and 12",
        "per w_max (of the first thermal): td3 succeeds for w_max ≥ 4 m/s and fails for w_max ≤ 2 m/s;"
        " optimised-td3 succeeds at w_max = 2 m/s; nothing is checked in between. Table: every w_max"
        " reproduces.",
    ),
    "t5": Finding(
        "t5", 5, "paper-t5", "Gedeon thermal, starts (−50, −50) and (−60, −50)",
        "at (−50, −50) TD3 fails, optimised TD3 climbs; at (−60, −50) both fail",
        f"{PAPER_SOURCE}, section 4.3, Table 5, Figure 14; via docs/spec.md section 1",
        "Figure 14",
        "at (−50, −50): td3 fails and optimised-td3 succeeds (climbing to the centre and circling: captured"
        " and scored energy gain > 0); at (−60, −50): neither td3 nor optimised-td3 gains energy (the paper:"
        " \"neither ... can achieve energy gain\"). Table: both starts reproduce.",
    ),
    "t6": Finding(
        "t6", 6, "paper-t6", "Dryden turbulence only",
        "only optimised TD3 gains energy; TD3 dives (peak 19.2, final 15.4 m/s); optimised TD3 peak 14.5,"
        " final 7.8 m/s; fixed attitude in between",
        f"{PAPER_SOURCE}, section 4.4, Table 6, Figure 15; via docs/spec.md section 1",
        "Figure 15",
        "per scenario (mean over its seeds): optimised-td3 gains energy, td3 does not, fixed-attitude does"
        " not; and the peak airspeeds order as td3 > fixed-attitude > optimised-td3 (\"TD3 dives\", fixed"
        " attitude in between [I]: the paper gives no fixed-attitude speeds). Table: every scenario"
        " reproduces.",
    ),
}


# --------------------------------------------------------------------------------- outcomes


@dataclass(frozen=True)
class Outcome:
    """One controller on one scenario, over its seeds (energies J/kg, airspeeds m/s)."""

    n: int
    n_flown: int
    n_failed: int  # controller errors and solver failures
    mean_energy: float  # mean scored energy gain over the flown seeds (finite ones); NaN without any
    n_success: int
    n_captured: int
    cw: int  # captured flown seeds circling clockwise / anticlockwise (seen from above)
    ccw: int
    peak_airspeed: float  # mean over flown seeds with a trajectory; NaN without
    final_airspeed: float

    @property
    def success(self) -> bool | None:
        return None if self.n_flown == 0 else 2 * self.n_success > self.n_flown

    @property
    def gains(self) -> bool | None:
        return None if not math.isfinite(self.mean_energy) else self.mean_energy > 0.0


def outcome(records: Sequence[EpisodeRecord]) -> Outcome:
    flown = [r for r in records if an.is_flown(r)]
    energies = np.array([an.scored_energy_gain(r) for r in flown], dtype=float)
    finite = energies[np.isfinite(energies)]
    captured = [r for r in flown if an.metric(r, "captured") == 1.0]
    success = [r for r in captured if an.scored_energy_gain(r) > 0.0]
    turns = [an.turn_direction(r) for r in captured]
    peaks, finals = [], []
    for r in flown:
        speed = an.airspeed_series(r)
        if speed is not None:
            peaks.append(float(np.max(speed)))
            finals.append(float(speed[-1]))
    return Outcome(
        n=len(records), n_flown=len(flown),
        n_failed=sum(r.status in (*FAILED_STATUSES, Status.SOLVER_FAILURE) for r in records),
        mean_energy=float(np.mean(finite)) if finite.size else math.nan,
        n_success=len(success), n_captured=len(captured),
        cw=turns.count("cw"), ccw=turns.count("ccw"),
        peak_airspeed=float(np.mean(peaks)) if peaks else math.nan,
        final_airspeed=float(np.mean(finals)) if finals else math.nan,
    )


# ----------------------------------------------------------------------------------- checks

Outcomes = dict[str, Outcome | None]  # role -> outcome (None: the controller flew nothing here)


@dataclass(frozen=True)
class Check:
    """A statement of the paper about some roles, evaluated on their outcomes (None: cannot tell)."""

    label: str
    roles: tuple[str, ...]
    test: Callable[[Outcomes], bool | None]


def _predicate(role: str, name: str, expected: bool) -> Check:
    words = {("success", True): "succeeds", ("success", False): "fails",
             ("gains", True): "gains energy", ("gains", False): "gains no energy"}

    def test(outcomes: Outcomes) -> bool | None:
        result = outcomes.get(role)
        value = None if result is None else getattr(result, name)
        return None if value is None else value == expected

    return Check(f"{role} {words[(name, expected)]}", (role,), test)


def _peak_order(outcomes: Outcomes) -> bool | None:
    values = [outcomes.get(role) for role in (TD3, FIXED, OPTIMISED)]
    peaks = [math.nan if v is None else v.peak_airspeed for v in values]
    if not all(math.isfinite(p) for p in peaks):
        return None
    return peaks[0] > peaks[1] > peaks[2]


def _near(value: float, target: float) -> bool:
    return math.isfinite(value) and abs(value - target) <= _TOL


def _thermal_w_max(scenario: dict) -> float:
    thermal = an.first_thermal(scenario)
    try:
        return float(thermal["w_max"]) if thermal is not None else math.nan
    except (KeyError, TypeError, ValueError):
        return math.nan


def _checks_t2(scenario: dict) -> list[Check]:
    x, y = an.start_of(scenario)
    if all(_near(abs(v), 50.0) for v in (x, y)):
        return [_predicate(TD3, "success", True)]
    return []


def _checks_t3(scenario: dict) -> list[Check]:
    x0, y0 = an.start_of(scenario)
    if not _near(y0, -50.0):
        return []
    checks = []
    if -90.0 - _TOL <= x0 <= -40.0 + _TOL:
        checks.append(_predicate(TD3, "success", True))
    if x0 <= -100.0 + _TOL:
        checks.append(_predicate(TD3, "success", False))
    if any(_near(x0, far) for far in (-100.0, -500.0, -780.0)):
        checks.append(_predicate(OPTIMISED, "success", True))
    return checks


def _checks_t4(scenario: dict) -> list[Check]:
    w_max = _thermal_w_max(scenario)
    checks = []
    if w_max >= 4.0 - _TOL:
        checks.append(_predicate(TD3, "success", True))
    if w_max <= 2.0 + _TOL:
        checks.append(_predicate(TD3, "success", False))
    if _near(w_max, 2.0):
        checks.append(_predicate(OPTIMISED, "success", True))
    return checks


def _checks_t5(scenario: dict) -> list[Check]:
    x0, y0 = an.start_of(scenario)
    if not _near(y0, -50.0):
        return []
    if _near(x0, -50.0):
        return [_predicate(TD3, "success", False), _predicate(OPTIMISED, "success", True)]
    if _near(x0, -60.0):
        return [_predicate(TD3, "gains", False), _predicate(OPTIMISED, "gains", False)]
    return []


def _checks_t6(scenario: dict) -> list[Check]:
    if not an.has_kind(scenario, "dryden"):
        return []
    return [
        _predicate(OPTIMISED, "gains", True), _predicate(TD3, "gains", False),
        _predicate(FIXED, "gains", False),
        Check("peak airspeed td3 > fixed-attitude > optimised-td3", (TD3, FIXED, OPTIMISED), _peak_order),
    ]


def _parameter_t2(scenario: dict) -> tuple[tuple[float, ...], str]:
    x, y = an.start_of(scenario)
    return (x, y), f"start ({_num(x)}, {_num(y)}) m"


def _parameter_t3(scenario: dict) -> tuple[tuple[float, ...], str]:
    x, y = an.start_of(scenario)
    return (-x, y), f"x0 = {_num(x)} m (y0 = {_num(y)} m)"


def _parameter_t4(scenario: dict) -> tuple[tuple[float, ...], str]:
    w_max = _thermal_w_max(scenario)
    return (w_max,), f"w_max = {_num(w_max)} m/s"


def _parameter_t5(scenario: dict) -> tuple[tuple[float, ...], str]:
    x, y = an.start_of(scenario)
    return (-x, y), f"start ({_num(x)}, {_num(y)}) m"


def _parameter_t6(scenario: dict) -> tuple[tuple[float, ...], str]:
    intensity = next((c.get("intensity") or f"W20 = {c.get('w20')} m/s" for c in scenario.get("air", [])
                      if isinstance(c, dict) and c.get("kind") == "dryden"), "no turbulence")
    return (), f"Dryden {intensity}"


def _num(value: float) -> str:
    return "?" if not math.isfinite(value) else f"{value:g}"


def _t2_clockwise(rows: Sequence[PaperRow]) -> bool | None:
    cw = sum(1 for row in rows if (o := row.outcomes.get(TD3)) is not None and o.cw > o.ccw)
    ccw = sum(1 for row in rows if (o := row.outcomes.get(TD3)) is not None and o.ccw > o.cw)
    return None if cw + ccw == 0 else cw > ccw


def _t3_near_start_lower(rows: Sequence[PaperRow]) -> bool | None:
    energies = {}
    for row in rows:
        x0, y0 = an.start_of(row.scenario)
        result = row.outcomes.get(TD3)
        for target in (-40.0, -50.0, -70.0):
            if _near(x0, target) and _near(y0, -50.0) and result is not None:
                energies[target] = result.mean_energy
    values = [energies.get(target, math.nan) for target in (-40.0, -50.0, -70.0)]
    if not all(math.isfinite(v) for v in values):
        return None
    return values[0] < min(values[1], values[2])


@dataclass(frozen=True)
class _Spec:
    checks: Callable[[dict], list[Check]]
    parameter: Callable[[dict], tuple[tuple[float, ...], str]]
    table_checks: tuple[tuple[str, tuple[str, ...], Callable[[Sequence[PaperRow]], bool | None]], ...] = ()
    airspeeds: bool = False  # show peak/final airspeed instead of capture counts (t6)


_SPECS: dict[str, _Spec] = {
    "t2": _Spec(_checks_t2, _parameter_t2,
                (("td3 circles clockwise at most starts", (TD3,), _t2_clockwise),)),
    "t3": _Spec(_checks_t3, _parameter_t3,
                (("td3 gains less at x0 = −40 than at −50 and −70", (TD3,), _t3_near_start_lower),)),
    "t4": _Spec(_checks_t4, _parameter_t4),
    "t5": _Spec(_checks_t5, _parameter_t5),
    "t6": _Spec(_checks_t6, _parameter_t6, airspeeds=True),
}


# ------------------------------------------------------------------------------------ tables


@dataclass(frozen=True)
class Verdict:
    """``value`` is "yes", "no", "n/a" or "—"; ``detail`` says why (empty for "yes")."""

    value: str
    detail: str = ""

    @property
    def text(self) -> str:
        return f"{self.value}: {self.detail}" if self.detail else self.value

    @property
    def style(self) -> str:
        return {"yes": "yes", "no": "no"}.get(self.value, "na")


@dataclass(frozen=True)
class PaperRow:
    scenario_name: str
    scenario_digest: str
    scenario: dict
    parameter: str
    sort_key: tuple[float, ...]
    outcomes: dict[str, Outcome | None]  # role -> outcome
    by_controller: dict[an.ControllerId, Outcome]  # every controller of the suite
    checks: tuple[str, ...]  # labels, the "paper expects" column
    verdict: Verdict


@dataclass(frozen=True)
class PaperTable:
    """One paper table from the records of one fidelity ("" when the suite has no records at all)."""

    finding: Finding
    fidelity: str
    controllers: tuple[an.ControllerId, ...]
    rows: tuple[PaperRow, ...]
    table_checks: tuple[tuple[str, Verdict], ...]
    verdict: Verdict
    notes: tuple[str, ...]
    airspeeds: bool


def _combine(results: Sequence[tuple[str, bool | None, str]]) -> Verdict:
    """(failure text, value, why-unknown) triples -> one verdict (module docstring)."""
    if not results:
        return Verdict("—", "not stated by the paper")
    failed = [text for text, value, _ in results if value is False]
    if failed:
        return Verdict("no", "; ".join(failed))
    unknown = sorted({why for _, value, why in results if value is None})
    if unknown:
        return Verdict("n/a", "; ".join(unknown))
    return Verdict("yes")


def _why_unknown(roles: Sequence[str], outcomes: Outcomes, present: set[str], roles_map: dict[str, str],
                 airspeeds: bool = False) -> str:
    for role in roles:
        name = roles_map.get(role, role)
        if name not in present:
            return f"{name} is not in the results"
        result = outcomes.get(role)
        if result is None:
            return f"{name} did not fly this scenario"
        if result.n_flown == 0:
            return f"{name} flew no episode here (errors only)"
    if airspeeds:
        return "a trajectory is missing (airspeed unknown)"
    return "not enough data"


def paper_tables(records: Sequence[EpisodeRecord], roles: dict[str, str] | None = None) -> list[PaperTable]:
    """The paper tables from ``records`` (those of suites ``paper-t2`` ... ``paper-t6``).

    One table per paper table and fidelity in the records (sixdof, the paper's plant, first): flights
    of different plants are never pooled into one verdict. A suite without records gives one table
    with fidelity "" and verdict "n/a".
    """
    roles_map = dict(default_roles(records), **(roles or {}))
    labels = an.controller_labels(records)
    tables = []
    for key, finding in PAPER_FINDINGS.items():
        in_suite = [r for r in records if r.suite == finding.suite]
        fidelities = sorted({r.fidelity for r in in_suite}, key=lambda f: (f != "sixdof", f)) or [""]
        for fidelity in fidelities:
            suite_records = [r for r in in_suite if r.fidelity == fidelity]
            tables.append(_paper_table(key, finding, fidelity, suite_records, roles_map, labels))
    return tables


def _paper_table(key: str, finding: Finding, fidelity: str, suite_records: Sequence[EpisodeRecord],
                 roles_map: dict[str, str], labels: dict[an.ControllerId, str]) -> PaperTable:
    """One paper table from the records of one suite and one fidelity (:func:`paper_tables`)."""
    spec = _SPECS[key]
    present = {r.controller for r in suite_records}
    ids = an.ordered_controllers((an.controller_id(r) for r in suite_records),
                                 roles=[roles_map[role] for role in ROLES])
    notes = []
    role_ids: dict[str, an.ControllerId] = {}
    for role in ROLES:
        candidates = [cid for cid in ids if cid[0] == roles_map[role]]
        if candidates:
            role_ids[role] = candidates[-1]
            if len(candidates) > 1:
                notes.append(f"{role}: several versions in the results; the checks use"
                             f" {labels[candidates[-1]]}")
    by_scenario: dict[str, list[EpisodeRecord]] = defaultdict(list)
    for record in suite_records:
        by_scenario[record.scenario_digest].append(record)
    rows = []
    for digest, scenario_records in by_scenario.items():
        first = scenario_records[0]
        groups: dict[an.ControllerId, list[EpisodeRecord]] = defaultdict(list)
        for record in scenario_records:
            groups[an.controller_id(record)].append(record)
        by_controller = {cid: outcome(groups[cid]) for cid in ids if cid in groups}
        outcomes = {role: by_controller.get(cid) for role, cid in role_ids.items()}
        checks = spec.checks(first.scenario)
        results = []
        for check in checks:
            value = check.test(outcomes)
            why = "" if value is not None else _why_unknown(
                check.roles, outcomes, present, roles_map, airspeeds=spec.airspeeds)
            results.append((f"not ({check.label})", value, why))
        sort_key, parameter = spec.parameter(first.scenario)
        rows.append(PaperRow(first.scenario_name, digest, first.scenario, parameter, sort_key, outcomes,
                             by_controller, tuple(c.label for c in checks), _combine(results)))
    rows.sort(key=lambda row: (tuple(-math.inf if math.isnan(v) else v for v in row.sort_key),
                               row.scenario_name, row.scenario_digest))
    table_results = []
    table_checks = []
    for label, needed, test in spec.table_checks:
        value = test(rows) if rows else None
        why = ""
        if value is None:
            missing = [roles_map[r] for r in needed if roles_map[r] not in present]
            why = (f"{', '.join(missing)} is not in the results" if missing
                   else "the scenarios it compares are missing or unflown")
        table_results.append((f"not ({label})", value, why))
        table_checks.append((label, _combine([(f"not ({label})", value, why)])))
    row_results = [(f"{row.scenario_name}: {row.verdict.detail}",
                    {"yes": True, "no": False}.get(row.verdict.value),
                    f"{row.scenario_name}: {row.verdict.detail}")
                   for row in rows if row.verdict.value != "—"]
    if not suite_records:
        verdict = Verdict("n/a", f"no records of suite {finding.suite}")
    elif not row_results:
        verdict = Verdict("n/a", "none of the scenarios is one the paper states a finding for")
    else:
        verdict = _combine(row_results + table_results)
    return PaperTable(finding, fidelity, tuple(ids), tuple(rows), tuple(table_checks), verdict,
                      tuple(notes), spec.airspeeds)


# ------------------------------------------------------------------------------- over the seeds

# The rule a finding over the trained population is judged by, fixed before any seed was looked at [C]:
# a finding "holds" for a seed when its check passes with that seed's agents in the TD3 roles; over all
# the seeds flown, it reproduces when it holds for at least 4 in 5 of them, is mixed for 2-3 in 5, and
# does not reproduce for at most 1 in 5; n/a when a seed's check cannot be made.
POPULATION_RULE = ("a finding reproduces when it holds for ≥ 4/5 of the training seeds, is mixed for 2–3/5,"
                   " does not reproduce for ≤ 1/5 (each seed's own td3@N and optimised-td3@N in the roles)")


@dataclass(frozen=True)
class PopulationFinding:
    """One check of one paper table, evaluated with each training seed's agents in the TD3 roles."""

    table: str  # "t2" ... "t6"
    where: str  # the scenario's parameter, or "table" for a table-wide check
    check: str
    per_seed: tuple[tuple[int, bool | None], ...]

    @property
    def held(self) -> int:
        return sum(1 for _, value in self.per_seed if value is True)

    @property
    def verdict(self) -> str:
        """By :data:`POPULATION_RULE`."""
        values = [value for _, value in self.per_seed]
        if not values or any(value is None for value in values):
            return "n/a"
        share = self.held / len(values)
        return "reproduces" if share >= 0.8 - 1e-12 else "mixed" if share >= 0.4 - 1e-12 else "does not reproduce"


def population_seeds(records: Sequence[EpisodeRecord]) -> tuple[int, ...]:
    """The training seeds N whose ``td3@N`` flew the paper suites in ``records``."""
    seeds = {int(r.controller.rpartition("@")[2]) for r in records
             if r.controller.startswith(f"{TD3}@") and r.controller.rpartition("@")[2].isdigit()
             and r.suite.startswith("paper-")}
    return tuple(sorted(seeds))


def population_findings(records: Sequence[EpisodeRecord], fidelity: str = "sixdof") -> list[PopulationFinding]:
    """Every check of Tables 2-6 with each seed's agents (``td3@N``, ``optimised-td3@N``) in the roles."""
    seeds = population_seeds(records)
    flown = [r for r in records if r.fidelity == fidelity]
    values: dict[tuple[str, str, str], list[tuple[int, bool | None]]] = defaultdict(list)
    order: list[tuple[str, str, str]] = []
    for seed in seeds:
        roles = {TD3: f"{TD3}@{seed}", OPTIMISED: f"{OPTIMISED}@{seed}"}
        for table in paper_tables(flown, roles):
            if table.fidelity != fidelity:
                continue
            key = table.finding.table
            for row in table.rows:
                checks = _SPECS[key].checks(row.scenario)
                for check in checks:
                    item = (key, row.parameter, check.label)
                    if item not in values:
                        order.append(item)
                    values[item].append((seed, check.test(row.outcomes)))
            for (label, _, test) in _SPECS[key].table_checks:
                item = (key, "table", label)
                if item not in values:
                    order.append(item)
                values[item].append((seed, test(table.rows) if table.rows else None))
    return [PopulationFinding(table, where, check, tuple(values[(table, where, check)]))
            for table, where, check in order]

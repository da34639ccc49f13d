"""Attack the shipped interface references: fly the searches of :mod:`soarbench.optimal.search` against each one.

A reference is only worth shipping when searches it did not use fail to beat it (DESIGN.md). For every
shipped interface reference of the named suites (``optimal/data/references.json``, matched by
scenario digest, seed, fidelity, reference and model versions as ``soarbench.optimal.references.shipped_key``
does; a turbulent scenario's first ``max_seeds`` seeds, a deterministic one once), each family searches
with its own budget of flights, and every confirmed flight above the shipped energy (by more than the
entry's own re-flight tolerance) is a finding::

    python -m soarbench.optimal.attack --suite paper-t4 --max-seeds 1 --budget 6000 --seed 0 --out attack.json

prints one line per reference (its best search) and exits 0 whether or not anything was beaten; a bad
option is one line and exit 2. ``main(argv)`` is what ``soarbench optimal --attack`` calls.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

from soarbench.harness.records import Status
from soarbench.optimal.search import FAMILIES, POPULATION, SEGMENTS, SearchResult, search, search_runs
from soarbench.optimal.shipped import (
    RESIMULATION_TOLERANCE,
    SHIPPED_FILE,
    TURBULENT_RESIMULATION_TOLERANCE,
    RefusedReference,
    ShippedKey,
    load_entries,
    result_of,
)
from soarbench.scenarios import Scenario

INTERFACE = "optimal-interface"
FIDELITY = "sixdof"
DEFAULT_SEED = 1  # not the solver's own search seed (soarbench.optimal.references.SEARCH_SEED = 0)
DEFAULT_BUDGET = 6000  # flights per family and reference: the reviewer's ~5,700 (DE) and 2,560 (segments)


@dataclass(frozen=True)
class Target:
    """One shipped interface reference to attack."""

    suite: str
    scenario: Scenario
    seed: int | None  # the turbulence seed; None for deterministic air
    entry: dict[str, Any] = field(repr=False)

    @property
    def shipped(self) -> float | None:
        """The shipped energy gain, J/kg (None for a shipped solver failure: any survivor beats it)."""
        return self.entry["energy_gain_J_per_kg"] if self.entry["status"] == Status.OK else None

    @property
    def tolerance(self) -> float:
        return RESIMULATION_TOLERANCE if self.seed is None else TURBULENT_RESIMULATION_TOLERANCE


@dataclass(frozen=True)
class Finding:
    """One search against one reference: the confirmed best flight and whether it beats the shipped value."""

    suite: str
    scenario_name: str
    scenario_digest: str
    seed: int | None
    shipped: float | None  # J/kg
    found: float  # J/kg, confirmed by fly_commands
    beats: bool
    result: SearchResult = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        data = {k: getattr(self, k) for k in ("suite", "scenario_name", "scenario_digest", "seed", "shipped",
                                              "found", "beats")}
        data["margin"] = None if self.shipped is None else self.found - self.shipped
        data.update(family=self.result.family, flights=self.result.flights, search=self.result.to_dict())
        return data


def _interface_key(scenario: Scenario, seed: int | None) -> ShippedKey:
    from soarbench.model.airframe import MODEL_VERSION
    from soarbench.optimal.references import reference_version

    return ShippedKey(scenario.digest(), seed, FIDELITY, INTERFACE, reference_version(INTERFACE), MODEL_VERSION)


def targets(suite_names: Sequence[str], max_seeds: int, shipped: str | Path = SHIPPED_FILE,
            scenario_names: Sequence[str] = (), seeds: Sequence[int] = ()) -> list[Target]:
    """The shipped interface references of ``suite_names``: each turbulent scenario's first ``max_seeds``
    seeds (or those of them in ``seeds``), each deterministic scenario once; ``scenario_names`` keeps only
    those. Each entry's commands are flown again first (:func:`soarbench.optimal.shipped.result_of`). Raises
    ``ValueError`` (one line) for an unknown suite or scenario name or a refused entry."""
    from soarbench.optimal.interface import is_clairvoyant
    from soarbench.suites import load_suite

    entries = load_entries(shipped)
    found: list[Target] = []
    seen: set[tuple[str, int | None]] = set()
    named: set[str] = set()
    for suite_name in suite_names:
        suite = load_suite(suite_name)
        for scenario, suite_seeds in suite.entries:
            if scenario_names and scenario.name not in scenario_names:
                continue
            named.add(scenario.name)
            chosen = [s for s in suite_seeds if not seeds or s in seeds][:max_seeds]
            for seed in chosen if is_clairvoyant(scenario) else [None]:
                key = _interface_key(scenario, seed)
                if (key.scenario_digest, seed) in seen or key not in entries:
                    continue
                seen.add((key.scenario_digest, seed))
                try:  # the shipped value is what its commands fly to, or the entry is no reference
                    result_of(entries[key], scenario if seed is None else scenario.with_seed(seed))
                except RefusedReference as error:
                    raise ValueError(str(error)) from None
                found.append(Target(suite.name, scenario, seed, entries[key]))
    missing = [n for n in scenario_names if n not in named]
    if missing:
        raise ValueError(f"--scenario {missing[0]!r} is in none of the suites {', '.join(suite_names)}")
    return found


def attack_all(suite_names: Sequence[str], max_seeds: int = 1, budget: int = DEFAULT_BUDGET,
               seed: int = DEFAULT_SEED, *,
               shipped: str | Path = SHIPPED_FILE, scenario_names: Sequence[str] = (), seeds: Sequence[int] = (),
               families: Sequence[str] = FAMILIES, segments: int = SEGMENTS, population: int = POPULATION,
               progress=None) -> list[Finding]:
    """Every search against every reference of :func:`targets` (module docstring), in order."""
    outcomes = []
    for target in targets(suite_names, max_seeds, shipped, scenario_names, seeds):
        for family, thermal in search_runs(target.scenario, families):
            result = search(target.scenario, family, budget, seed, segments=segments, population=population,
                            thermal=thermal, air_seed=target.seed)
            shipped_value = target.shipped
            beats = result.survived and (shipped_value is None
                                         or result.energy_gain_J_per_kg > shipped_value + target.tolerance)
            finding = Finding(target.suite, target.scenario.name, target.scenario.digest(), target.seed,
                              shipped_value, result.energy_gain_J_per_kg, beats, result)
            if progress is not None:
                progress(finding)
            outcomes.append(finding)
    return outcomes


def attack(suite_names: Sequence[str], max_seeds: int = 1, budget: int = DEFAULT_BUDGET, seed: int = DEFAULT_SEED,
           **options: Any) -> list[Finding]:
    """The searches of :func:`attack_all` whose confirmed flight beats its shipped reference."""
    return [f for f in attack_all(suite_names, max_seeds, budget, seed, **options) if f.beats]


def table_lines(outcomes: Sequence[Finding]) -> list[str]:
    """One line per reference: its best search against the shipped value."""
    best: dict[tuple[str, int | None], Finding] = {}
    flights: dict[tuple[str, int | None], int] = {}
    for f in outcomes:
        key = (f.scenario_digest, f.seed)
        flights[key] = flights.get(key, 0) + f.result.flights
        if key not in best or f.found > best[key].found:
            best[key] = f
    lines = [f"{'suite':<10} {'scenario':<22} {'seed':>4} {'shipped':>9} {'found':>9} {'margin':>8}  "
             f"{'family':<8} {'flights':>7} {'wall s':>7}  verdict"]
    for key, f in best.items():
        seed = "-" if f.seed is None else str(f.seed)
        shipped = "failure" if f.shipped is None else f"{f.shipped:.1f}"
        margin = "" if f.shipped is None else f"{f.found - f.shipped:+.1f}"
        wall = sum(o.result.wall_s for o in outcomes if (o.scenario_digest, o.seed) == key)
        verdict = "BEATEN" if any(o.beats for o in outcomes if (o.scenario_digest, o.seed) == key) else "stands"
        lines.append(f"{f.suite:<10} {f.scenario_name:<22} {seed:>4} {shipped:>9} {f.found:>9.1f} {margin:>8}  "
                     f"{f.result.family:<8} {flights[key]:>7} {wall:>7.1f}  {verdict}")
    return lines


def _other_versions(args: argparse.Namespace) -> str:
    """Why nothing matched, where the file holds interface entries of these scenarios for other versions."""
    from soarbench.suites import load_suite

    digests = {sc.digest() for name in args.suite for s in name.split(",") if s.strip()
               for sc in load_suite(s).scenarios if not args.scenario or sc.name in args.scenario}
    key = _interface_key(load_suite(args.suite[0].split(",")[0]).scenarios[0], None)
    others = [k for k in load_entries(args.shipped) if k.reference == INTERFACE and k.scenario_digest in digests
              and (k.reference_version, k.model_version) != (key.reference_version, key.model_version)]
    if not others:
        return ""
    entries = "1 entry" if len(others) == 1 else f"{len(others)} entries"
    verb = "is" if len(others) == 1 else "are"
    return (f"; {entries} of these scenarios in {Path(args.shipped).name} {verb} of another reference or model"
            f" version (this soarbench: reference version {key.reference_version}, model {key.model_version})")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2 (DESIGN.md: errors at the boundary)
        print(f"{self.prog}: {message}", file=sys.stderr)
        raise SystemExit(2)


def _count(label: str, low: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{label} must be an integer >= {low}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{label} must be an integer >= {low}, got {text!r}")
        return value
    return parse


def _seed_list(text: str) -> list[int]:
    try:
        values = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seeds must be integers >= 0, comma separated, got {text!r}") from None
    if not values or min(values) < 0:
        raise argparse.ArgumentTypeError(f"--seeds must be integers >= 0, comma separated, got {text!r}")
    return values


def _families(text: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    bad = [n for n in names if n not in FAMILIES]
    if not names or bad:
        raise argparse.ArgumentTypeError(f"--families must be among {', '.join(FAMILIES)}, got {text!r}")
    return names


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m soarbench.optimal.attack``: attack the shipped interface references (module docstring); returns 0."""
    from soarbench.suites import SuiteError

    parser = _Parser(prog="python -m soarbench.optimal.attack", description=__doc__.splitlines()[0])
    parser.add_argument("--suite", action="append", required=True,
                        help="suite name or TOML path (repeat, or comma separated)")
    parser.add_argument("--max-seeds", type=_count("--max-seeds", 1), default=1,
                        help="turbulent seeds per scenario, the suite's first (default 1)")
    parser.add_argument("--seeds", type=_seed_list, default=[], help="only these turbulent seeds, e.g. 0,2,3")
    parser.add_argument("--scenario", action="append", default=[], help="only this scenario (repeatable)")
    parser.add_argument("--budget", type=_count("--budget", 1), default=DEFAULT_BUDGET,
                        help=f"flights per family and reference (default {DEFAULT_BUDGET})")
    parser.add_argument("--seed", type=_count("--seed", 0), default=DEFAULT_SEED,
                        help=f"the searches' seed (default {DEFAULT_SEED}; the solver's own search uses 0)")
    parser.add_argument("--families", type=_families, default=list(FAMILIES),
                        help=f"search families, comma separated (default {','.join(FAMILIES)})")
    parser.add_argument("--segments", type=_count("--segments", 1), default=SEGMENTS,
                        help=f"command segments of the segments family (default {SEGMENTS})")
    parser.add_argument("--population", type=_count("--population", 4), default=POPULATION,
                        help=f"gliders per DE generation (default {POPULATION})")
    parser.add_argument("--shipped", default=str(SHIPPED_FILE), help="shipped references file (default: the package's)")
    parser.add_argument("--out", help="write the findings as JSON here")
    args = parser.parse_args(None if argv is None else list(argv))
    suites = [s for text in args.suite for s in text.split(",") if s.strip()]
    if not Path(args.shipped).is_file():
        parser.error(f"--shipped {args.shipped!r}: no such file")
    if args.out is not None and not Path(args.out).resolve().parent.is_dir():
        parser.error(f"--out {args.out!r}: its folder does not exist")

    def progress(f: Finding) -> None:
        shipped = "failure" if f.shipped is None else f"{f.shipped:.1f}"
        seed = "" if f.seed is None else f" seed {f.seed}"
        print(f"  {f.scenario_name}{seed} {f.result.family}: {f.found:.1f} J/kg against {shipped}"
              f" ({f.result.flights} flights, {f.result.wall_s:.0f} s)", file=sys.stderr, flush=True)

    started = time.perf_counter()
    try:
        outcomes = attack_all(suites, args.max_seeds, args.budget, args.seed, shipped=args.shipped,
                              scenario_names=args.scenario, seeds=args.seeds, families=args.families,
                              segments=args.segments, population=args.population, progress=progress)
    except (SuiteError, ValueError) as error:
        parser.error(str(error).splitlines()[0])
    if not outcomes:
        print(f"no shipped interface reference among those suites, scenarios and seeds{_other_versions(args)}")
    else:
        print("\n".join(table_lines(outcomes)))
        beaten = len({(f.scenario_digest, f.seed) for f in outcomes if f.beats})
        print(f"{beaten} of {len({(f.scenario_digest, f.seed) for f in outcomes})} references beaten;"
              f" {sum(f.result.flights for f in outcomes)} flights, {time.perf_counter() - started:.0f} s")
    if args.out is not None:
        data = {"suites": suites, "max_seeds": args.max_seeds, "seeds": args.seeds, "scenarios": args.scenario,
                "budget": args.budget, "seed": args.seed, "families": args.families, "shipped": Path(args.shipped).name,
                "shipped_sha256": hashlib.sha256(Path(args.shipped).read_bytes()).hexdigest(),
                "outcomes": [f.to_dict() for f in outcomes]}
        Path(args.out).write_text(json.dumps(data, indent=1, allow_nan=False) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

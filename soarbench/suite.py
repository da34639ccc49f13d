"""Suites: named, ordered sets of scenarios, each with the seeds it is flown with.

A :class:`Suite` is built in code or read from a TOML suite file (:func:`soarbench.suite_file.parse_suite`;
the built-in ones and :func:`~soarbench.suites.load_suite`: :mod:`soarbench.suites`).

``Suite.entries`` is a tuple of :class:`SuiteEntry`, a named tuple ``(scenario, seeds)`` (so
``for scenario, seeds in suite.entries`` works); each entry's scenario carries ``seed = seeds[0]``, and
:meth:`SuiteEntry.flights` gives the scenario once per seed (:meth:`Scenario.with_seed`).
``Suite.scenarios`` is the tuple of the entries' scenarios, ``Suite.sub_suites`` a tuple of
:class:`SubSuite` ``(name, description, scenario_names)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

from soarbench.scenario_checks import SuiteError, Where, checked_seed_list, show_value
from soarbench.scenarios import Scenario


class SuiteEntry(NamedTuple):
    """One scenario of a suite and the seeds it is flown with: ``scenario, seeds = entry``.

    Attributes:
        scenario: the scenario; in a :class:`Suite` it carries ``seed = seeds[0]``.
        seeds: non-empty tuple of distinct non-negative integers.
    """

    scenario: Scenario
    seeds: tuple[int, ...] = (0,)

    def flights(self) -> tuple[Scenario, ...]:
        """The scenario once per seed, each with :meth:`Scenario.with_seed` applied."""
        return tuple(self.scenario.with_seed(seed) for seed in self.seeds)


class SubSuite(NamedTuple):
    """A named part of a suite: its description and the names of its scenarios, in file order."""

    name: str
    description: str
    scenario_names: tuple[str, ...]


@dataclass(frozen=True)
class Suite:
    """A named, ordered set of scenarios with their seeds (built-in or loaded from a TOML file).

    Attributes:
        name: the suite's (or sub-suite's) name.
        description: what it is for.
        entries: the scenarios in file order, each with its seeds: a tuple of :class:`SuiteEntry`
            ``(scenario, seeds)``. Plain ``(scenario, seeds)`` pairs are accepted; on construction
            the seeds are checked and each scenario gets ``seed = seeds[0]``.
        sub_suites: the sub-suites declared, in file order (:class:`SubSuite`).
        source: where it was loaded from (built-in file name or path; "" if built in code).
    """

    name: str
    description: str = ""
    entries: tuple[SuiteEntry, ...] = ()
    sub_suites: tuple[SubSuite, ...] = ()
    source: str = ""

    def __post_init__(self) -> None:
        entries = []
        seen: set[str] = set()
        for entry in self.entries:
            if not (isinstance(entry, tuple) and len(entry) == 2 and isinstance(entry[0], Scenario)):
                raise SuiteError(f"suite {self.name!r}: each entry must be (scenario, seeds), "
                                 f"got {show_value(entry)}")
            scenario, seeds = entry
            where = Where(None, f"suite {self.name!r}: scenario {scenario.name!r}")
            seeds = checked_seed_list(list(seeds) if isinstance(seeds, Sequence) else seeds, where, "seeds")
            if scenario.name in seen:
                raise SuiteError(f"suite {self.name!r}: duplicate scenario name {scenario.name!r}")
            seen.add(scenario.name)
            entries.append(SuiteEntry(scenario.with_seed(seeds[0]), seeds))
        object.__setattr__(self, "entries", tuple(entries))
        subs = tuple(SubSuite(name, text, tuple(names)) for name, text, names in self.sub_suites)
        for sub in subs:
            missing = [n for n in sub.scenario_names if n not in seen]
            if missing:
                raise SuiteError(f"suite {self.name!r}: sub-suite {sub.name!r} names unknown scenario "
                                 f"{missing[0]!r}")
        object.__setattr__(self, "sub_suites", subs)

    @property
    def scenarios(self) -> tuple[Scenario, ...]:
        """The entries' scenarios (each with its first seed)."""
        return tuple(entry.scenario for entry in self.entries)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(entry.scenario.name for entry in self.entries)

    def __len__(self) -> int:
        return len(self.entries)

    def __contains__(self, name: object) -> bool:
        return name in self.names

    def __getitem__(self, name: str) -> SuiteEntry:
        """The entry of the scenario called ``name``."""
        for entry in self.entries:
            if entry.scenario.name == name:
                return entry
        raise KeyError(f"suite {self.name!r} has no scenario {name!r}")

    def seeds(self, name: str) -> tuple[int, ...]:
        """The seeds of the scenario called ``name``."""
        return self[name].seeds

    def flights(self) -> tuple[Scenario, ...]:
        """Every (scenario, seed) pair of the suite as a seeded scenario, in order."""
        return tuple(flight for entry in self.entries for flight in entry.flights())

    def with_tag(self, tag: str) -> Suite:
        """The entries whose scenario has ``tag``, as a suite named ``name[tag]`` (no sub-suites)."""
        entries = tuple(e for e in self.entries if tag in e.scenario.tags)
        return Suite(name=f"{self.name}[{tag}]", description=self.description, entries=entries,
                     source=self.source)

    def sub_suite(self, name: str) -> Suite:
        """The entries of sub-suite ``name``, as a suite of that name.

        Raises:
            SuiteError: no such sub-suite (the message lists the declared ones).
        """
        declared = {sub.name: sub for sub in self.sub_suites}
        if name not in declared:
            known = ", ".join(declared) or "none"
            raise SuiteError(f"{self.source or self.name}: no sub-suite {name!r}; declared: {known}")
        sub = declared[name]
        entries = tuple(e for e in self.entries if e.scenario.name in sub.scenario_names)
        return Suite(name=name, description=sub.description or self.description, entries=entries,
                     sub_suites=(sub,), source=self.source)

    def parts(self) -> tuple[Suite, ...]:
        """The suite as it is flown and stored: every scenario exactly once, under a suite name.

        A scenario of a sub-suite belongs to that sub-suite (so the paper suite is flown as
        ``paper-t2`` ... ``paper-t6``, each record naming its table); a scenario that joins no
        sub-suite belongs to the suite itself. Parts come in the order their first scenario has in
        the file. A suite without sub-suites is one part: itself.
        """
        # a selected sub-suite (load_suite("paper-t2")) declares itself: it is its own one part
        owner = {name: sub.name for sub in self.sub_suites if sub.name != self.name for name in sub.scenario_names}
        if not owner:
            return (self,)
        order = list(dict.fromkeys(owner.get(entry.scenario.name, self.name) for entry in self.entries))
        parts = []
        for part in order:
            if part != self.name:
                parts.append(self.sub_suite(part))
                continue
            rest = tuple(e for e in self.entries if e.scenario.name not in owner)
            parts.append(Suite(name=self.name, description=self.description, entries=rest, source=self.source))
        return tuple(parts)

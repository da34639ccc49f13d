"""Ship a search's flight where it beats a shipped interface reference: the best flight found is the reference.

A reference is the best flight anybody has found (DESIGN.md, "What a reference is"). When
``python -m soarbench.optimal.attack --out FILE`` found a confirmed flight above a shipped interface reference, that
flight
becomes the entry: its 1 s commands, the energy they fly to (re-flown here through the same ``Plant.step`` and
checked, as every shipped entry is), and how it was found (family, flights, seed, the IPOPT reference it beat).
``python -m soarbench.optimal.adopt FINDINGS.json [--shipped FILE]`` rewrites the shipped file; nothing else changes.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from soarbench.optimal.shipped import (
    SHIPPED_FILE,
    RefusedReference,
    entry_order,
    load_entries,
    result_of,
    write_entries,
)


def adopted_entry(entry: Mapping[str, Any], finding: Mapping[str, Any], command: str) -> dict[str, Any]:
    """``entry`` (a shipped interface reference) replaced by the search flight of ``finding``."""
    search = finding["search"]
    how = (f"global search: {search['family']} family, {search['flights']} flights, search seed {search['seed']}"
           f" ({command}); beat the IPOPT reference {float(entry['energy_gain_J_per_kg']):.1f} J/kg"
           f" ({entry['how']})")
    return {**entry, "commands": [list(map(float, c)) for c in search["commands"]],
            "energy_gain_J_per_kg": float(finding["found"]), "nlp_energy_gain_J_per_kg": None,
            "ipopt_iterations": 0, "starts_tried": 0, "starts_converged": 0, "status": "ok", "how": how}


def adopt(findings: Sequence[Mapping[str, Any]], suites: Sequence[str], command: str,
          shipped: str | Path = SHIPPED_FILE) -> list[str]:
    """Replace every shipped interface entry a finding beats; returns one line per adopted flight.

    ``suites``: the attack's ``--suite`` names or files, where each finding's scenario is looked up by digest.
    """
    from soarbench.suites import load_suite

    scenarios = {s.digest(): s for name in suites for s in load_suite(name).scenarios}
    entries = load_entries(shipped)
    adopted: list[str] = []
    for finding in sorted(findings, key=lambda f: -float(f["found"])):  # the best flight of each reference first
        if not finding.get("beats"):
            continue
        scenario = scenarios.get(finding["scenario_digest"])
        if scenario is None:
            raise ValueError(f"{finding['scenario_name']}: its scenario is in none of the suites {', '.join(suites)}")
        flight = scenario if finding["seed"] is None else scenario.with_seed(int(finding["seed"]))
        key = next((k for k, e in entries.items() if k.scenario_digest == finding["scenario_digest"]
                    and k.seed == finding["seed"] and e["reference"] == "optimal-interface"), None)
        if key is None:
            raise ValueError(f"{finding['scenario_name']}: no shipped interface reference to replace")
        current = float(entries[key]["energy_gain_J_per_kg"])
        if float(finding["found"]) <= current:
            continue  # the file already holds a better flight
        candidate = adopted_entry(entries[key], finding, command)
        result_of(candidate, flight)  # flies to its energy within the limits, or RefusedReference
        entries[key] = candidate
        seed = "" if finding["seed"] is None else f" seed {finding['seed']}"
        adopted.append(f"{finding['scenario_name']}{seed}: {current:.1f} -> {float(finding['found']):.1f} J/kg"
                       f" ({finding['search']['family']}, {finding['search']['flights']} flights)")
    if adopted:
        write_entries(shipped, sorted(entries.values(), key=entry_order))
    return adopted


def main(argv: list[str] | None = None) -> None:
    args = sys.argv[1:] if argv is None else list(argv)
    shipped: str | Path = SHIPPED_FILE
    if "--shipped" in args:
        i = args.index("--shipped")
        if i + 1 >= len(args):
            print("error: --shipped needs a file", file=sys.stderr)
            raise SystemExit(2)
        shipped = args[i + 1]
        del args[i:i + 2]
    if not args:
        print("usage: python -m soarbench.optimal.adopt FINDINGS.json [...] [--shipped FILE]", file=sys.stderr)
        raise SystemExit(2)
    for path in args:
        try:
            data = json.loads(Path(path).read_text())
            runs = data.get("runs", [data])
            for run in runs:
                suites = [name for text in run["suites"] for name in str(text).split(",") if name.strip()]
                command = run.get("command", "python -m soarbench.optimal.attack")
                for line in adopt(run["outcomes"], suites, command, shipped):
                    print(line)
        except (OSError, ValueError, KeyError, TypeError, RefusedReference) as error:
            print(f"error: {path}: {str(error).splitlines()[0] if str(error) else type(error).__name__}",
                  file=sys.stderr)
            raise SystemExit(2) from None


if __name__ == "__main__":
    main()

"""Where ``make bench`` spends its time: each controller's share of the paper suite, then each later phase.

Run: ``.venv/bin/python benchmarks/bench_phases.py [--jobs 2]``. Flies ``make bench``'s steps into a
fresh results store, one controller at a time (the same episodes ``--controller all`` flies, so the
sum is the run step's cost, plus one worker start-up per controller), then the references (shipped,
re-flown and checked), ``soarbench results`` and ``soarbench report``, each through the installed
command. Prints a table of wall seconds per phase and its share of the whole.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from soarbench.controllers import everyday_controllers


def timed(*args: str) -> float:
    command = Path(sys.executable).with_name("soarbench")
    started = time.perf_counter()
    subprocess.run([str(command), *args], check=True, capture_output=True, text=True)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    phases: list[tuple[str, float]] = []
    with tempfile.TemporaryDirectory() as tmp:
        results = str(Path(tmp) / "results")
        for name in everyday_controllers():
            phases.append((f"run {name}", timed("run", "--suite", "paper", "--controller", name,
                                                "--results", results, "-j", str(args.jobs))))
            print(f"{phases[-1][0]:<40} {phases[-1][1]:7.1f} s", flush=True)
        for label, command in (
            ("optimal (shipped references)", ("optimal", "--suite", "paper", "--max-seeds", "5", "--results", results)),
            ("results", ("results", results)),
            ("report", ("report", results, "--out", str(Path(tmp) / "report"))),
        ):
            phases.append((label, timed(*command)))
            print(f"{label:<40} {phases[-1][1]:7.1f} s", flush=True)
    total = sum(wall for _, wall in phases)
    print("\n| phase | wall (s) | share |\n|---|---|---|")
    for label, wall in sorted(phases, key=lambda p: -p[1]):
        print(f"| {label} | {wall:.1f} | {100 * wall / total:.0f} % |")
    print(f"| total | {total:.1f} | |")


if __name__ == "__main__":
    main()

"""Where ``make bench`` spends its time: each controller's share of the paper suite, then each later phase.

Run: ``.venv/bin/python benchmarks/bench_phases.py [--jobs 2] [--quick]``. Flies ``make bench``'s steps into
a fresh results store, one controller at a time (the same episodes ``--controller all`` flies, so the
sum is the run step's cost, plus one worker start-up per controller), then the references (shipped,
re-flown and checked), ``soarbench results`` and ``soarbench report``, each through the installed
command. Prints a table of wall seconds (and CPU seconds of all its processes) per phase and its share
of the whole; writes them with the machine to ``benchmarks/results/bench_phases.json``. The full run is
``make bench``'s episodes (about 5 minutes); ``--quick`` flies the paper-t2 sub-suite (4 scenarios) only.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import Recording  # noqa: E402

from soarbench.controllers import everyday_controllers  # noqa: E402


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed(*args: str) -> tuple[float, float]:
    """Wall and CPU seconds (the command and all its processes) of one installed ``soarbench`` command."""
    command = Path(sys.executable).with_name("soarbench")
    started, cpu = time.perf_counter(), _children_cpu()
    subprocess.run([str(command), *args], check=True, capture_output=True, text=True)
    return time.perf_counter() - started, _children_cpu() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--quick", action="store_true", help="the paper-t2 sub-suite only")
    parser.add_argument("--out", default=None, help="JSON file (default benchmarks/results/bench_phases.json)")
    args = parser.parse_args()
    suite = "paper-t2" if args.quick else "paper"
    phases: list[tuple[str, float, float]] = []
    with Recording("bench_phases", quick=args.quick, out=args.out) as recording, \
            tempfile.TemporaryDirectory() as tmp:
        results = str(Path(tmp) / "results")
        for name in everyday_controllers():
            phases.append((f"run {name}", *timed("run", "--suite", suite, "--controller", name,
                                                 "--results", results, "-j", str(args.jobs))))
            print(f"{phases[-1][0]:<40} {phases[-1][1]:7.1f} s", flush=True)
        for label, command in (
            ("optimal (shipped references)", ("optimal", "--suite", suite, "--max-seeds", "5", "--results", results)),
            ("results", ("results", results)),
            ("report", ("report", results, "--out", str(Path(tmp) / "report"))),
        ):
            phases.append((label, *timed(*command)))
            print(f"{label:<40} {phases[-1][1]:7.1f} s", flush=True)
        total = sum(wall for _, wall, _ in phases)
        print("\n| phase | wall (s) | CPU (s) | share |\n|---|---|---|---|")
        for label, wall, cpu in sorted(phases, key=lambda p: -p[1]):
            print(f"| {label} | {wall:.1f} | {cpu:.1f} | {100 * wall / total:.0f} % |")
        print(f"| total | {total:.1f} | {sum(cpu for *_, cpu in phases):.1f} | |")
        recording.figures = {"suite": suite, "jobs": args.jobs, "total_wall_s": total,
                             "phases": {label: {"wall_s": wall, "cpu_s": cpu, "share": wall / total}
                                        for label, wall, cpu in phases}}
    recording.save()


if __name__ == "__main__":
    main()

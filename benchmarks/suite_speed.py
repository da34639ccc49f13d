"""Harness speed: episodes per second for the paper suite, 1 and 2 local workers, in the same run.

Run: ``.venv/bin/python benchmarks/suite_speed.py [--controller NAME] [--fidelity sixdof] [--out FILE.json]``.
Each measurement flies the whole paper suite (every scenario x seed) into a fresh results store, so
the figure includes controller decisions, trajectory recording, metrics and the SQLite writes. Takes
well under a minute (no ``--quick``); figures and machine to ``benchmarks/results/suite_speed.json``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import Recording  # noqa: E402

from soarbench.harness.executors import run_tasks
from soarbench.harness.runner import EpisodeTask
from soarbench.harness.store import ResultStore
from soarbench.suites import load_suite


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--controller", default="fixed-attitude")
    parser.add_argument("--fidelity", default="sixdof")
    parser.add_argument("--out", default=None, help="JSON file (default benchmarks/results/suite_speed.json)")
    args = parser.parse_args()
    with Recording("suite_speed", out=args.out) as recording:
        recording.figures.update(_measure(args))
    recording.save()


def _measure(args: argparse.Namespace) -> dict:
    suite = load_suite("paper")
    tasks = [EpisodeTask(suite.name, scenario, args.controller, seed, args.fidelity)
             for scenario, seeds in suite.entries for seed in seeds]
    print(f"paper suite: {len(tasks)} episodes, controller {args.controller}, {args.fidelity}")
    rates, figures = {}, {"controller": args.controller, "fidelity": args.fidelity, "episodes": len(tasks)}
    for jobs in (1, 2):
        with tempfile.TemporaryDirectory() as tmp, ResultStore(Path(tmp) / "r.sqlite") as store:
            start = time.perf_counter()
            summary = run_tasks(tasks, store, jobs=jobs)
            wall = time.perf_counter() - start
        rates[jobs] = summary.flown / wall
        figures[f"jobs_{jobs}"] = {"wall_s": wall, "episodes_per_s": rates[jobs]}
        print(f"  -j {jobs}: {summary.flown} episodes in {wall:6.2f} s = {rates[jobs]:6.2f} episodes/s")
    print(f"  speed-up of 2 workers over 1: {rates[2] / rates[1]:.2f}x (worker start-up included)")
    figures["speedup_2_over_1"] = rates[2] / rates[1]
    return figures


if __name__ == "__main__":
    main()

"""Harness speed: episodes per second for the paper suite, 1 and 2 local workers, in the same run.

Run: ``.venv/bin/python benchmarks/suite_speed.py [--controller NAME] [--fidelity sixdof]``.
Each measurement flies the whole paper suite (every scenario x seed) into a fresh results store, so
the figure includes controller decisions, trajectory recording, metrics and the SQLite writes.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from soarbench.harness.executors import run_tasks
from soarbench.harness.runner import EpisodeTask
from soarbench.harness.store import ResultStore
from soarbench.scenarios import load_suite


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--controller", default="fixed-attitude")
    parser.add_argument("--fidelity", default="sixdof")
    args = parser.parse_args()
    suite = load_suite("paper")
    tasks = [EpisodeTask(suite.name, scenario, args.controller, seed, args.fidelity)
             for scenario, seeds in suite.entries for seed in seeds]
    print(f"paper suite: {len(tasks)} episodes, controller {args.controller}, {args.fidelity}")
    rates = {}
    for jobs in (1, 2):
        with tempfile.TemporaryDirectory() as tmp, ResultStore(Path(tmp) / "r.sqlite") as store:
            start = time.perf_counter()
            summary = run_tasks(tasks, store, jobs=jobs)
            wall = time.perf_counter() - start
        rates[jobs] = summary.flown / wall
        print(f"  -j {jobs}: {summary.flown} episodes in {wall:6.2f} s = {rates[jobs]:6.2f} episodes/s")
    print(f"  speed-up of 2 workers over 1: {rates[2] / rates[1]:.2f}x (worker start-up included)")


if __name__ == "__main__":
    main()

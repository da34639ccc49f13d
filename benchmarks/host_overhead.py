"""Cost of the controller host (issue 31): the paper suite's wall time, hosted against in-worker, in one run.

Run: ``.venv/bin/python benchmarks/host_overhead.py [--controllers pilot-centring,td3] [--out FILE.json]``
(about a minute; no ``--quick``).
For each controller and each worker count (-j 1, -j 2) the whole paper suite (every scenario x seed) is
flown twice into fresh stores: with the controller in its host process (``run_tasks``' default) and with
it in the episode worker beside the simulator (``hosted=False``, the path before the host, not isolated).
Both include worker start-up, the controller's build (and the host's start-up and imports), decisions,
recording, metrics and the SQLite writes. The ratios, the host's start-up (bare, and with the controller
built) and the per-decision round trip, with the machine's description (``_machine.py``), are printed and
written to ``benchmarks/results/host_overhead.json``.
The two stores' metrics are compared: the host must fly the same numbers.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import Recording  # noqa: E402

from soarbench.harness.executors import controller_versions, run_tasks  # noqa: E402
from soarbench.harness.host import HostedController  # noqa: E402
from soarbench.harness.runner import BUILD_WALL_LIMIT_S, EpisodeTask  # noqa: E402
from soarbench.harness.store import ResultStore  # noqa: E402
from soarbench.scenarios import load_suite  # noqa: E402


def _fly(tasks: list[EpisodeTask], jobs: int, hosted: bool, versions: dict[str, str]) -> tuple[float, dict]:
    with tempfile.TemporaryDirectory() as tmp, ResultStore(Path(tmp) / "r.sqlite") as store:
        start = time.perf_counter()
        run_tasks(tasks, store, jobs=jobs, versions=versions, hosted=hosted)
        wall = time.perf_counter() - start
        gains = {(r.scenario_name, r.seed): (r.status, r.metrics.get("energy_gain_J_per_kg"))
                 for r in store.records()}
    return wall, gains


def _start_up(spec: str, repeats: int = 3) -> dict[str, float]:
    """Seconds to start a host and build ``spec`` in it; then to build a fresh object in the warm host; and
    the median round trip of one decision (the observation out, the command back)."""
    first, again, trips = [], [], []
    observation = [0.0, 0.0, 0.5, 0.5, 0.5, 8.0, 100.0, -50.0, -50.0, 0.0, 0.0, 0.0, -0.5, -0.5, 1013.0]
    for _ in range(repeats):
        start = time.perf_counter()
        host = HostedController(spec, BUILD_WALL_LIMIT_S)
        first.append(time.perf_counter() - start)
        start = time.perf_counter()
        host.build(BUILD_WALL_LIMIT_S)
        again.append(time.perf_counter() - start)
        from soarbench.controllers import PublicScenario
        from soarbench.env import training_scenario

        public = PublicScenario.of(training_scenario())
        host.reset((public.horizon, public.min_altitude, public.min_airspeed, public.max_airspeed,
                    *public.start_values), dict(public.airframe_values), 60.0, 600.0)
        for _ in range(200):
            _, elapsed = host.act(observation, 60.0, 600.0, 0.0)
            trips.append(elapsed)
        host.close()
    return {"start_and_build_s": statistics.median(first), "build_in_warm_host_s": statistics.median(again),
            "decision_round_trip_ms": 1e3 * statistics.median(trips)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--controllers", default="pilot-centring,td3")
    parser.add_argument("--fidelity", default="sixdof")
    parser.add_argument("--out", default=None, help="JSON file (default benchmarks/results/host_overhead.json)")
    args = parser.parse_args()
    with Recording("host_overhead", out=args.out) as recording:
        recording.figures.update(_measure(args))
    recording.save()


def _measure(args: argparse.Namespace) -> dict:
    suite = load_suite("paper")
    results: dict = {"suite": suite.name, "fidelity": args.fidelity, "runs": []}
    bare_start = time.perf_counter()
    HostedController("tests.harness.faulty_controllers:Circling", BUILD_WALL_LIMIT_S).close()
    results["bare_host_start_s"] = time.perf_counter() - bare_start
    for spec in args.controllers.split(","):
        tasks = [EpisodeTask(suite.name, scenario, spec, seed, args.fidelity)
                 for scenario, seeds in suite.entries for seed in seeds]
        versions = controller_versions([spec])
        results[f"host_{spec}"] = _start_up(spec)
        print(f"{spec}: {results[f'host_{spec}']}", flush=True)
        for jobs in (1, 2):
            beside, beside_gains = _fly(tasks, jobs, False, versions)
            hosted, hosted_gains = _fly(tasks, jobs, True, versions)
            same = beside_gains == hosted_gains
            row = {"controller": spec, "jobs": jobs, "episodes": len(tasks), "in_worker_s": beside,
                   "hosted_s": hosted, "ratio": hosted / beside, "same_numbers": same}
            results["runs"].append(row)
            print(f"  -j {jobs}: {len(tasks)} episodes, in the worker {beside:6.2f} s, hosted {hosted:6.2f} s:"
                  f" x{hosted / beside:.3f}; same numbers: {same}", flush=True)
    return results


if __name__ == "__main__":
    main()

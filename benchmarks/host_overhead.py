"""Cost of the controller host (issue 31): the paper suite's wall time, hosted against in-worker, in one run.

Run: ``.venv/bin/python benchmarks/host_overhead.py [--controllers pilot-centring,td3,all] [--jobs 1,2] [--repeats 3]
[--spawned] [--blocks 3] [--out FILE]`` (about half an hour on 2 cores with ``all``, which is every controller of
``--controller all`` flown together: the wall time of ``soarbench run --suite paper --controller all``; no
``--quick``). For each controller and each worker count (-j 1, -j 2) the whole paper suite (every scenario x
seed) is flown ``--repeats`` times each way into fresh stores, the ways alternating (so a change of the
machine's load meets each): with the controller in its host process (``run_tasks``' default: forked by the
worker's zygote), with it in the episode worker beside the simulator (``hosted=False``, the path before the
host, not isolated) and, with ``--spawned``, in a host spawned afresh for each controller (the path before
the zygote).
Both include worker start-up, the controller's build (and the host's start-up and imports), decisions,
recording, metrics and the SQLite writes; a warm-up flight first writes the byte-code caches a host may
not write. Kept: the medians of the wall time, of the CPU time (this process and every process it
started, the hosts included: it is their subreaper and reaps them) and of the decisions' wall time in
flight (the records' ``decision_time_ms`` x steps: the pipe's round trip where hosted), and whether
every flight flew the same numbers (the host must).

Where the time goes, per controller (``costs``): the host's start-up with the controller built
(``host_start_s``) against building it in a process that has soarbench's harness imported, as a forked
worker has (``in_worker_build_s``); one decision's round trip back to back (``round_trip_ms``) against the
same ``act`` called here (``in_process_act_ms``); and the host's import time per top-level package
(``python -X importtime``, self times summed: ``imports_s``). ``explained_overhead_s`` = the start-up's
difference plus the in-flight decisions' difference per worker, beside the measured ``overhead_s``
(median hosted minus median in-worker). On a machine with more runnable processes than cores each round
trip also waits for the scheduler to run the host, then the worker: the in-flight decision times show it.
With ``--blocks N`` (``_blocks``) the paper suite is also flown controller by controller, each controller's
episodes both ways back to back, N rounds: the ratio this machine's changes of speed disturb least (whole
flights of the suite, one way after the other, were seen to differ by 1.4x within an hour). The ratio is
judged against ``TARGET_RATIO`` (issue 31: at most 15 % over).
Written through ``_machine.py`` to ``benchmarks/results/host_overhead.json``.
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import Recording  # noqa: E402

from soarbench.controllers import everyday_controllers  # noqa: E402
from soarbench.harness import host as host_module  # noqa: E402
from soarbench.harness import runner  # noqa: E402
from soarbench.harness.executors import controller_versions, run_tasks  # noqa: E402
from soarbench.harness.host import OBSERVATION_FIELDS, HostedController  # noqa: E402
from soarbench.harness.runner import BUILD_WALL_LIMIT_S, EpisodeTask  # noqa: E402
from soarbench.harness.store import ResultStore  # noqa: E402
from soarbench.suites import load_suite  # noqa: E402

OBSERVATION = [0.0, 0.0, 0.5, 0.5, 0.5, 8.0, 100.0, -50.0, -50.0, 0.0, 0.0, 0.0, -0.5, -0.5, 1013.0]
IN_WORKER_BUILD = ("import sys, time\nimport soarbench.harness.runner\n"  # what a forked worker has imported
                   "from soarbench.controllers import make_controller\n"
                   "start = time.perf_counter(); make_controller(sys.argv[1]); print(time.perf_counter() - start)")


def _cpu_s() -> float:
    """CPU seconds (user + system) of this process and of every descendant reaped so far."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _reap_strays(wait_s: float = 5.0) -> None:
    """Reap the orphans this subreaper inherited (a worker's kept host, ended with it), so their CPU counts."""
    until = time.monotonic() + wait_s
    while time.monotonic() < until:
        try:
            pid, _ = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            time.sleep(0.02)


WAYS = {"in_worker": False, "hosted": True, "spawned": True}  # spawned: hosted, each host a fresh interpreter


def _fly(tasks: list[EpisodeTask], jobs: int, way: str, versions: dict[str, str]) -> dict:
    """One flight of ``tasks`` into a fresh store, the controllers flown ``way`` (:data:`WAYS`): wall and CPU
    seconds, the decisions' wall seconds (the records' ``decision_time_ms``: the in-flight round trip where
    hosted), the numbers and the decisions."""
    runner.USE_ZYGOTE = way != "spawned"  # the workers fork from this process and inherit it
    with tempfile.TemporaryDirectory() as tmp, ResultStore(Path(tmp) / "r.sqlite") as store:
        cpu, start = _cpu_s(), time.perf_counter()
        run_tasks(tasks, store, jobs=jobs, versions=versions, hosted=WAYS[way])
        wall = time.perf_counter() - start
        _reap_strays()
        cpu = _cpu_s() - cpu
        records = store.records()
    steps = {r.key: round(r.metrics.get("duration_s", 0.0)) for r in records}  # one act per 1 s step
    return {"wall": wall, "cpu": cpu, "decisions": sum(steps.values()),
            "decision_wall": sum(r.metrics.get("decision_time_ms", 0.0) / 1e3 * steps[r.key] for r in records),
            "numbers": {(r.controller, r.scenario_name, r.seed): (r.status, r.metrics.get("energy_gain_J_per_kg"))
                        for r in records}}


def _public_reset(host: HostedController) -> None:
    from soarbench.controllers import PublicScenario
    from soarbench.env import training_scenario

    public = PublicScenario.of(training_scenario())
    host.reset((public.horizon, public.min_altitude, public.min_airspeed, public.max_airspeed,
                *public.start_values), dict(public.airframe_values), 60.0, 600.0)


def _where_the_time_goes(spec: str, repeats: int = 3, acts: int = 2000) -> dict[str, float]:
    """Start-up and per-decision costs of ``spec`` in a host and in a worker (this module's docstring)."""
    from soarbench.controllers import Observation, PublicScenario, make_controller
    from soarbench.env import training_scenario

    starts, rebuilds, trips = [], [], []
    for _ in range(repeats):
        start = time.perf_counter()
        host = HostedController(spec, BUILD_WALL_LIMIT_S)
        starts.append(time.perf_counter() - start)
        start = time.perf_counter()
        host.build(BUILD_WALL_LIMIT_S)
        rebuilds.append(time.perf_counter() - start)
        _public_reset(host)
        start = time.perf_counter()
        for _ in range(acts):
            host.act(OBSERVATION, 60.0, 600.0, 1.0)
        trips.append((time.perf_counter() - start) / acts)
        host.close()
    builds = [float(subprocess.run([sys.executable, "-c", IN_WORKER_BUILD, spec], capture_output=True, text=True,
                                   check=True).stdout.split()[-1]) for _ in range(repeats)]
    controller = make_controller(spec)
    controller.reset(PublicScenario.of(training_scenario()), 0)
    observation = Observation(**dict(zip(OBSERVATION_FIELDS, OBSERVATION, strict=True)))
    local = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(acts):
            controller.act(observation)
        local.append((time.perf_counter() - start) / acts)
    return {"host_start_s": statistics.median(starts), "in_worker_build_s": statistics.median(builds),
            "build_in_warm_host_s": statistics.median(rebuilds),
            "round_trip_ms": 1e3 * statistics.median(trips), "in_process_act_ms": 1e3 * statistics.median(local)}


def _host_imports(spec: str, top: int = 6) -> dict[str, float]:
    """Seconds the host spends importing each top-level package while it builds ``spec`` (self times summed
    over the package's modules, ``python -X importtime``), the ``top`` largest and the rest."""
    log = tempfile.NamedTemporaryFile("w+", suffix=".txt", delete=False)
    plain = subprocess.Popen

    def with_importtime(args, *rest, **options):  # the host's command line, with -X importtime after python
        options["stderr"] = log
        return plain([args[0], "-X", "importtime", *args[1:]], *rest, **options)

    host_module.subprocess.Popen = with_importtime  # type: ignore[assignment]
    try:
        HostedController(spec, BUILD_WALL_LIMIT_S).close()
    finally:
        host_module.subprocess.Popen = plain  # type: ignore[assignment]
    totals: collections.Counter[str] = collections.Counter()
    for line in Path(log.name).read_text().splitlines():
        if line.startswith("import time:") and "|" in line:
            fields = line.split("|")
            if fields[0].split(":")[1].strip().isdigit():
                totals[fields[2].strip().split(".")[0]] += int(fields[0].split(":")[1]) / 1e6
    Path(log.name).unlink()
    largest = dict(totals.most_common(top))
    return {**largest, "other": sum(totals.values()) - sum(largest.values())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--controllers", default="pilot-centring,td3,all",
                        help="comma-separated; 'all' flies every controller of `--controller all` together")
    parser.add_argument("--jobs", default="1,2", help="worker counts, comma-separated")
    parser.add_argument("--fidelity", default="sixdof")
    parser.add_argument("--repeats", type=int, default=3, help="flights of the suite each way (medians kept)")
    parser.add_argument("--spawned", action="store_true",
                        help="a third way: hosted, every host spawned instead of forked by the worker's zygote")
    parser.add_argument("--blocks", type=int, default=0,
                        help="rounds of the paper suite flown controller by controller, both ways per block (_blocks)")
    parser.add_argument("--out", default=None, help="JSON file (default benchmarks/results/host_overhead.json)")
    args = parser.parse_args()
    with Recording("host_overhead", out=args.out) as recording:
        recording.figures.update(_measure(args))
    recording.notes.append("medians of the repeated flights; both ways alternate, the first way swapped each"
                           " repeat; the load averages say how busy the machine was")
    recording.save()


def _differences(flights: dict[str, list[dict]], jobs: int) -> list[dict]:
    """Every episode that flew other numbers (a status, an energy) than in the first in-worker flight."""
    first = flights["in_worker"][0]["numbers"]
    return [{"controller": key[0], "jobs": jobs, "way": way, "flight": index, "scenario": key[1], "seed": key[2],
             "first_in_worker": str(first.get(key)), "this": str(value)}
            for way, ways_flights in flights.items() for index, flight in enumerate(ways_flights)
            for key, value in flight["numbers"].items() if first.get(key) != value]


def _row(spec: str, jobs: int, tasks: list[EpisodeTask], flights: dict[str, list[dict]], costs: dict) -> dict:
    def median(way: str, key: str) -> float:
        return statistics.median(flight[key] for flight in flights[way])

    beside, hosted = median("in_worker", "wall"), median("hosted", "wall")
    decisions = (median("hosted", "decision_wall") - median("in_worker", "decision_wall")) / jobs
    row = {"controller": spec, "jobs": jobs, "episodes": len(tasks), "decisions": flights["hosted"][0]["decisions"],
           "in_worker_s": beside, "hosted_s": hosted, "ratio": hosted / beside, "overhead_s": hosted - beside,
           "in_worker_cpu_s": median("in_worker", "cpu"), "hosted_cpu_s": median("hosted", "cpu"),
           "cpu_ratio": median("hosted", "cpu") / median("in_worker", "cpu"),
           "decisions_in_worker_s": median("in_worker", "decision_wall"),
           "decisions_hosted_s": median("hosted", "decision_wall"),
           # "all": the decisions only (start-up costs are per controller)
           "explained_overhead_s": costs.get("host_start_s", 0.0) - costs.get("in_worker_build_s", 0.0) + decisions,
           **{f"{way}_runs_s": ", ".join(f"{f['wall']:.2f}" for f in flights[way]) for way in flights},
           "same_numbers": all(f["numbers"] == flights["in_worker"][0]["numbers"]
                               for way in flights for f in flights[way])}
    if "spawned" in flights:  # the hosts spawned, not forked by the worker's zygote
        row.update(spawned_s=median("spawned", "wall"), spawned_ratio=median("spawned", "wall") / beside,
                   spawned_cpu_s=median("spawned", "cpu"))
    return row


def _measure(args: argparse.Namespace) -> dict:
    if sys.platform.startswith("linux"):  # the hosts a killed worker leaves become this process's to reap
        ctypes.CDLL(None).prctl(36, 1, 0, 0, 0)  # PR_SET_CHILD_SUBREAPER
    suite = load_suite("paper")
    results: dict = {"suite": suite.name, "fidelity": args.fidelity, "repeats": args.repeats, "costs": {},
                     "imports_s": {}, "differences": []}
    bare = []
    for _ in range(3):
        start = time.perf_counter()
        HostedController("tests.harness.faulty_controllers:Circling", BUILD_WALL_LIMIT_S).close()
        bare.append(time.perf_counter() - start)
    results["bare_host_start_s"] = statistics.median(bare)
    runs = []
    for spec in filter(None, args.controllers.split(",")):
        # "all": what `soarbench run --suite paper --controller all` flies (the privileged ones in the worker
        # both ways), the wall time issue 31's target is stated on
        specs = everyday_controllers() if spec == "all" else [spec]
        tasks = [EpisodeTask(suite.name, scenario, one, seed, args.fidelity)
                 for one in specs for scenario, seeds in suite.entries for seed in seeds]
        versions = controller_versions(specs)
        for one in specs:  # warm-up: byte code and compiled libraries written outside a host
            _fly([next(t for t in tasks if t.controller == one)], 1, "in_worker", versions)
        ways = ["in_worker", "hosted", *(["spawned"] if args.spawned else [])]
        by_jobs: dict[int, dict[str, list[dict]]] = {}
        for jobs in map(int, args.jobs.split(",")):
            flights: dict[str, list[dict]] = by_jobs.setdefault(jobs, {way: [] for way in ways})
            for repeat in range(args.repeats):
                for way in (ways if repeat % 2 == 0 else ways[::-1]):
                    flights[way].append(_fly(tasks, jobs, way, versions))
        costs: dict = {}
        if spec != "all":  # only after the flights: it builds and resets the controller in this process, and
            # workers forked after that would inherit what it computed (a polar, a network)
            costs = results["costs"][spec] = _where_the_time_goes(spec)
            results["imports_s"][spec] = _host_imports(spec)
        for jobs, flights in by_jobs.items():
            row = _row(spec, jobs, tasks, flights, costs)
            runs.append(row)
            results["differences"] += _differences(flights, jobs)
            spawned = (f", hosts spawned {row['spawned_s']:6.2f} s: x{row['spawned_ratio']:.3f}"
                       if "spawned_s" in row else "")
            print(f"{spec} -j {jobs}: in the worker {row['in_worker_s']:6.2f} s, hosted {row['hosted_s']:6.2f} s:"
                  f" x{row['ratio']:.3f} (explained {row['explained_overhead_s']:.2f} s; CPU x{row['cpu_ratio']:.3f})"
                  f"{spawned}; same numbers: {row['same_numbers']}", flush=True)
        if costs:
            print(f"{spec}: {costs}", flush=True)
    results["runs"] = runs
    if args.blocks:
        results["blocks"] = _blocks(args, suite)
    return results


TARGET_RATIO = 1.15  # issue 31: the hosted paper suite's wall time at most 15 % over the in-worker one


def _blocks(args: argparse.Namespace, suite: Any) -> list[dict]:
    """The paper suite flown controller by controller, each controller's episodes as a block flown both ways back
    to back (the first way alternating), ``--blocks`` rounds of every block: a change of the machine's speed
    then meets both ways of a block within seconds, not minutes apart as whole flights of the suite are.
    Per round, the ratio of the summed hosted blocks to the summed in-worker ones. Each block starts its own
    workers and, hosted, their zygotes, which a flight of the whole suite starts once: so a block's overhead is
    if anything larger than its share of the whole flight's."""
    specs = everyday_controllers()
    versions = controller_versions(specs)
    rows = []
    for jobs in map(int, args.jobs.split(",")):
        walls: dict[str, dict[str, list[float]]] = {one: {"in_worker": [], "hosted": []} for one in specs}
        same = True
        for repeat in range(args.blocks):
            for index, one in enumerate(specs):
                tasks = [EpisodeTask(suite.name, scenario, one, seed, args.fidelity)
                         for scenario, seeds in suite.entries for seed in seeds]
                ways = ["in_worker", "hosted"] if (repeat + index) % 2 == 0 else ["hosted", "in_worker"]
                flown = {way: _fly(tasks, jobs, way, versions) for way in ways}
                same = same and flown["hosted"]["numbers"] == flown["in_worker"]["numbers"]
                for way in ways:
                    walls[one][way].append(flown[way]["wall"])
            totals = [sum(walls[one][way][-1] for one in specs) for way in ("in_worker", "hosted")]
            print(f"-j {jobs} round {repeat + 1}/{args.blocks}: in the worker {totals[0]:.2f} s, hosted"
                  f" {totals[1]:.2f} s: x{totals[1] / totals[0]:.3f}", flush=True)
        ratios = [sum(walls[one]["hosted"][r] for one in specs) / sum(walls[one]["in_worker"][r] for one in specs)
                  for r in range(args.blocks)]
        overheads = {one: statistics.median(h - w for h, w in zip(walls[one]["hosted"], walls[one]["in_worker"],
                                                                   strict=True)) for one in specs}
        beside = sum(statistics.median(walls[one]["in_worker"]) for one in specs)
        rows.append({"jobs": jobs, "rounds": args.blocks,
                     "in_worker_s": beside, "overhead_s": sum(overheads.values()),
                     "ratio": 1 + sum(overheads.values()) / beside,
                     "round_ratios": ", ".join(f"{r:.3f}" for r in ratios),
                     "rounds_within_target": f"{sum(r <= TARGET_RATIO for r in ratios)}/{len(ratios)}",
                     "largest_overheads_s": ", ".join(f"{one} {overheads[one]:+.2f}" for one in
                                                      sorted(specs, key=lambda o: -overheads[o])[:4]),
                     "same_numbers": same})
    return rows

if __name__ == "__main__":
    main()

"""Chaos: ``soarbench run`` killed with -9 at random points, beside a CPU hog, over a damaged compile cache.

Run: ``.venv/bin/python benchmarks/chaos.py [--quick] [--kills 8] [--hogs 2] [--jobs 2] [--seed 0]``.
``--quick`` (about a minute instead of several): paper-t2 with fixed-attitude and wings-level, 3 kills, 1 hog.
The counts and the machine go to ``benchmarks/results/chaos.json`` (``_machine.py``).

1. An undisturbed run of the suite (``--suite``, default the paper suite) with cheap, well-behaved
   controllers into a fresh store: the reference. It uses a private copy of the compile cache, so
   the libraries it loads have their hashes written beside them (those are the ones damaged next).
2. The same command into a second store, disturbed: ``--hogs`` busy-looping processes on the CPUs
   throughout, the cached compiled libraries corrupted (bytes flipped in one, another truncated)
   before the first try, and the run killed with SIGKILL at a random moment ``--kills`` times, each
   time started again (resume = rerun); then run once more to the end.
3. Printed: rows lost (in the reference, not in the disturbed store), duplicated (a key stored twice),
   differing (same key, different status, message, metrics or trajectory; wall-clock timing metrics
   aside) and failures blamed on a controller that did not fail (a failed status on a row whose
   reference row is ok). All four should be 0.
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import Recording  # noqa: E402

from soarbench.harness.records import FAILED_STATUSES
from soarbench.harness.runner import TIMING_METRICS
from soarbench.harness.store import ResultStore
from soarbench.model.compiled import cache_dir

HOG = "while True: pass"


def _rows(path: Path) -> dict:
    with ResultStore(path, readonly=True) as store:
        return {r.key: (r.status, r.end_reason, r.message,
                        sorted((k, repr(v)) for k, v in r.metrics.items() if k not in TIMING_METRICS),
                        repr(sorted(r.trajectory.items())))
                for r in store.records(with_trajectories=True)}


def _duplicates(path: Path) -> int:
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as conn:
        return sum(count - 1 for (count,) in conn.execute(
            "SELECT COUNT(*) FROM episodes GROUP BY scenario_digest, controller, controller_version, seed,"
            " fidelity, suite HAVING COUNT(*) > 1"))


def _damage_cache(cache: Path, records: Path, rng: random.Random) -> list[str]:
    # the libraries the reference run loaded: those it built and recorded (its state folder is its own)
    libraries = [lib for lib in sorted(cache.glob("step_*.so")) + sorted(cache.glob("readings_*.so"))
                 if (records / f"{lib.name}.sha256").exists()]
    damaged = []
    for index, library in enumerate(rng.sample(libraries, min(4, len(libraries)))):
        data = bytearray(library.read_bytes())
        if index % 2 == 0:
            start = rng.randrange(len(data) // 4, len(data) // 2)
            data[start:start + 256] = bytes(b ^ 0x5A for b in data[start:start + 256])
            library.write_bytes(bytes(data))
            damaged.append(f"{library.name} (bytes flipped)")
        else:
            library.write_bytes(bytes(data[: len(data) // 3]))
            damaged.append(f"{library.name} (truncated)")
    return damaged


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--suite", default="paper")
    parser.add_argument("--controller", default="fixed-attitude,wings-level,ardusoar")
    parser.add_argument("--fidelity", default="sixdof")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--kills", type=int, default=8)
    parser.add_argument("--hogs", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="paper-t2, two controllers, 3 kills, 1 hog")
    parser.add_argument("--out", default=None, help="JSON file (default benchmarks/results/chaos.json)")
    args = parser.parse_args()
    if args.quick:
        args.suite, args.controller, args.kills, args.hogs = "paper-t2", "fixed-attitude,wings-level", 3, 1
    with Recording("chaos", quick=args.quick, out=args.out) as recording:
        recording.figures.update(_chaos(args))
    recording.save()


def _chaos(args: argparse.Namespace) -> dict:
    rng = random.Random(args.seed)
    work = Path(tempfile.mkdtemp(prefix="soarbench-chaos-"))
    cache = work / "cache"
    # with a state folder of its own, so without records: the reference run rebuilds and records exactly the
    # libraries it loads
    shutil.copytree(cache_dir(), cache, ignore=shutil.ignore_patterns("build-*", "*.lock", "*.sha256"))
    state = work / "state"
    env = dict(os.environ, SOARBENCH_CACHE=str(cache), SOARBENCH_STATE=str(state), PYTHONUNBUFFERED="1")

    def command(store: Path) -> list[str]:
        return [sys.executable, "-m", "soarbench.cli", "run", "--suite", args.suite, "--controller", args.controller,
                "--fidelity", args.fidelity, "--results", str(store), "-j", str(args.jobs)]

    reference, disturbed = work / "reference.sqlite", work / "disturbed.sqlite"
    started = time.perf_counter()
    subprocess.run(command(reference), env=env, check=True, stdout=subprocess.DEVNULL)
    undisturbed_s = time.perf_counter() - started
    print(f"chaos: {args.suite} x {args.controller} ({args.fidelity}, -j {args.jobs}); undisturbed run"
          f" {undisturbed_s:.1f} s, {len(_rows(reference))} rows")

    hogs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(args.hogs)]
    try:
        damaged = _damage_cache(cache, state / "libraries", rng)
        print(f"  damaged cache: {', '.join(damaged) or 'no libraries found'}")
        kills = 0
        for attempt in range(args.kills):
            child = subprocess.Popen(command(disturbed), env=env, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL)
            delay = rng.uniform(1.0, max(1.5, 0.8 * undisturbed_s))
            try:
                child.wait(timeout=delay)
                print(f"  try {attempt + 1}: finished before its kill at {delay:.1f} s: nothing left to disturb")
                break
            except subprocess.TimeoutExpired:
                child.send_signal(signal.SIGKILL)
                child.wait()
                kills += 1
                stored = len(_rows(disturbed)) if disturbed.exists() else 0
                print(f"  try {attempt + 1}: kill -9 at {delay:.1f} s, {stored} rows stored")
        final = subprocess.run(command(disturbed), env=env, capture_output=True, text=True)
        print(f"  final run: exit {final.returncode}")
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    expected, got = _rows(reference), _rows(disturbed)
    lost = len(set(expected) - set(got))
    differing = sum(1 for key in set(expected) & set(got) if expected[key] != got[key])
    blamed = sum(1 for key in set(expected) & set(got)
                 if got[key][0] in FAILED_STATUSES and expected[key][0] not in FAILED_STATUSES)
    duplicated = _duplicates(disturbed)
    print(f"rows lost: {lost}, duplicated: {duplicated}, differing from the undisturbed run:"
          f" {differing}, failures blamed on a controller that did not fail: {blamed}"
          f" (of {len(expected)} rows; {kills} kill -9, {args.hogs} CPU hogs, damaged compile cache)")
    leftovers = subprocess.run(["pgrep", "-f", str(disturbed)], capture_output=True, text=True).stdout.split()
    print(f"processes of the disturbed run still alive: {len(leftovers)}")
    shutil.rmtree(work, ignore_errors=True)
    return {"suite": args.suite, "controllers": args.controller, "jobs": args.jobs, "rows": len(expected),
            "undisturbed_run_s": undisturbed_s, "kills": kills, "cpu_hogs": args.hogs,
            "damaged_libraries": len(damaged), "final_exit_status": final.returncode, "rows_lost": lost,
            "rows_duplicated": duplicated, "rows_differing": differing,
            "failures_blamed_wrongly": blamed, "processes_left": len(leftovers)}


if __name__ == "__main__":
    main()

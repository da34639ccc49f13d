"""What the tuned fixed attitude costs in ``make bench``: its paper-suite episodes through ``soarbench run``.

Run: ``.venv/bin/python benchmarks/tuned_speed.py [--baseline REV] [--jobs 2] [--suite paper]``.

Flies ``--controller`` (default ``fixed-attitude-tuned``) on every scenario x seed of the suite into a
fresh results store through the installed ``soarbench run -j JOBS``, as ``make bench`` does, and records
the wall seconds and the CPU seconds of the command and all its processes (workers, controller hosts:
``RUSAGE_CHILDREN``). Nearly all of it is the tuner's trial flights (:mod:`soarbench.baselines.fixed_attitude`).

``--baseline REV`` first flies the same episodes with the source of git revision REV (``git archive`` into
a temporary folder, put first on ``PYTHONPATH``; same venv, same compile cache), then this checkout, so
that both figures come from one session on one machine and their ratio is fair; it also compares the two
stores' energy gains per episode. ``--changed FILE ...`` with it flies, instead of the whole checkout,
REV's source with this checkout's versions of those files laid over it: the change alone, when other
work in the checkout is not committed yet. Writes ``benchmarks/results/tuned_speed.json`` (``_machine.py``).
About 2-3 minutes of two cores per run on the paper suite (most of it paper-t6's 20 turbulent seeds);
``--quick`` flies the paper-t2 sub-suite instead (4 calm scenarios, seconds).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import Recording  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _gains(store: Path) -> dict[tuple[str, int], float | None]:
    """(scenario name, seed) -> stored energy gain (J/kg)."""
    from soarbench.harness.store import ResultStore

    with ResultStore(store, readonly=True) as results:
        return {(r.scenario_name, int(r.seed)): r.metrics.get("energy_gain_J_per_kg") for r in results.records()}


def fly(suite: str, controller: str, jobs: int, source: Path | None) -> dict:
    """One ``soarbench run`` into a fresh store: wall and CPU seconds, episodes, the store's gains."""
    environment = dict(os.environ)
    if source is not None:
        environment["PYTHONPATH"] = os.pathsep.join(filter(None, [str(source), environment.get("PYTHONPATH")]))
    command = Path(sys.executable).with_name("soarbench")
    with tempfile.TemporaryDirectory() as tmp:
        store = Path(tmp) / "results.sqlite"
        cpu, wall = _children_cpu(), time.perf_counter()
        subprocess.run([str(command), "run", "--suite", suite, "--controller", controller, "--results",
                        str(store), "-j", str(jobs)], check=True, capture_output=True, text=True, env=environment,
                       cwd=tmp)  # not the checkout: a process started there would import its source first
        wall, cpu = time.perf_counter() - wall, _children_cpu() - cpu
        gains = _gains(store)
    return {"wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "episodes": len(gains), "gains": gains}


def _export(revision: str, folder: Path, changed: list[str] = ()) -> Path:
    """REV's tracked files in ``folder`` (``git archive``), with this checkout's ``changed`` files over them."""
    folder.mkdir()
    archive = subprocess.run(["git", "archive", revision], cwd=ROOT, capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive.stdout, check=True)
    for name in changed:
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes((ROOT / name).read_bytes())
    return folder


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", help="git revision flown first, for the ratio")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--suite", default="paper")
    parser.add_argument("--quick", action="store_true", help="the paper-t2 sub-suite instead of --suite")
    parser.add_argument("--controller", default="fixed-attitude-tuned")
    parser.add_argument("--changed", nargs="+", default=[], help="with --baseline: the files of the change")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    if args.changed and not args.baseline:
        parser.error("--changed needs --baseline")
    if args.quick:
        args.suite = "paper-t2"
    with Recording("tuned_speed", quick=args.quick, out=args.out) as recording, tempfile.TemporaryDirectory() as tmp:
        runs = {}
        if args.baseline:
            source = _export(args.baseline, Path(tmp) / "baseline")
            runs[f"baseline {args.baseline}"] = fly(args.suite, args.controller, args.jobs, source)
        if args.changed:
            changed = _export(args.baseline, Path(tmp) / "changed", args.changed)
            runs[f"{args.baseline} + {', '.join(args.changed)}"] = fly(args.suite, args.controller, args.jobs, changed)
        else:
            runs["this checkout"] = fly(args.suite, args.controller, args.jobs, None)
        for label, run in runs.items():
            print(f"{label:<28} {run['episodes']:3d} episodes  wall {run['wall_s']:7.1f} s  CPU {run['cpu_s']:7.1f} s",
                  flush=True)
        recording.figures = {"suite": args.suite, "controller": args.controller, "jobs": args.jobs,
                             "runs": {label: {k: v for k, v in run.items() if k != "gains"}
                                      for label, run in runs.items()}}
        if args.baseline:
            before, after = runs.values()
            recording.figures["cpu_ratio"] = round(after["cpu_s"] / before["cpu_s"], 3)
            recording.figures["wall_ratio"] = round(after["wall_s"] / before["wall_s"], 3)
            common = set(before["gains"]) & set(after["gains"])
            differences = [abs(after["gains"][k] - before["gains"][k]) for k in common
                           if before["gains"][k] is not None and after["gains"][k] is not None]
            recording.figures["episodes_compared"] = len(differences)
            recording.figures["max_energy_gain_change_J_per_kg"] = max(differences, default=None)
            print(f"CPU ratio {recording.figures['cpu_ratio']:.3f}, wall ratio {recording.figures['wall_ratio']:.3f};"
                  f" largest change of an episode's energy gain {recording.figures['max_energy_gain_change_J_per_kg']}"
                  f" J/kg over {len(differences)} episodes")
    recording.save()


if __name__ == "__main__":
    main()

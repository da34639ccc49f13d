"""What every benchmark records beside its figures: the machine, the load, the versions, one JSON layout.

A benchmark wraps its measurement in :class:`Recording` and saves its figures through it::

    with Recording("sim_speed", quick=args.quick) as recording:
        recording.figures["batched"] = ...
    recording.save()          # benchmarks/results/sim_speed.json (or quick: the same name)

The file holds ``benchmark``, ``command`` (how it was run), ``quick`` (a shortened run), ``started`` /
``finished`` (UTC, ISO 8601), ``wall_s``, ``git_commit``, ``machine`` (:func:`describe`: CPU model from
``/proc/cpuinfo``, logical cores, the affinity mask this process may run on, the load average at the start
and at the end, platform and package versions; a package that is not installed is ``null``, and
``not_installed`` names it), ``figures`` (the benchmark's own, SI units or as its keys say) and ``notes``
(lines a reader needs: what was left out and why). ``benchmarks/render_performance.py`` turns the files
of ``benchmarks/results/`` into ``docs/performance.md``.

A figure measured on a busy machine is still a figure: the load averages say how busy it was.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"
PACKAGES = ("numpy", "casadi", "torch", "gymnasium", "numba", "jax")  # versions recorded; numba/jax optional


def cpu_model() -> str:
    """The CPU's model name from ``/proc/cpuinfo`` (Linux), else the platform's processor string."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def affinity() -> list[int] | None:
    """The CPUs this process may run on (``os.sched_getaffinity``: taskset, cpusets); None where unknown."""
    try:
        return sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None


def load_average() -> list[float] | None:
    """1, 5 and 15 minute load averages, or None where the platform has none."""
    try:
        return [round(value, 2) for value in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def versions() -> dict[str, str | None]:
    """Installed versions of python, soarbench and :data:`PACKAGES` (None: not installed), read without importing."""
    found: dict[str, str | None] = {"python": platform.python_version()}
    for name in ("soarbench", *PACKAGES):
        try:
            found[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            found[name] = None
    return found


def describe() -> dict[str, Any]:
    """The machine as the JSON records it (load averages are added by :class:`Recording`)."""
    mask = affinity()
    installed = versions()
    return {
        "cpu_model": cpu_model(),
        "logical_cores": os.cpu_count(),
        "affinity": mask,
        "usable_cores": len(mask) if mask is not None else os.cpu_count(),
        "platform": platform.platform(),
        "versions": installed,
        "not_installed": sorted(name for name, version in installed.items() if version is None),
    }


def git_commit() -> str | None:
    """The checkout's commit (with ``+dirty`` when files differ from it), or None outside a git checkout."""
    root = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                                check=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, check=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("+dirty" if dirty else "")


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


class Recording:
    """One run of a benchmark: the machine and the load around it, its figures and notes, saved as JSON."""

    def __init__(self, benchmark: str, quick: bool = False, out: str | Path | None = None) -> None:
        self.benchmark = benchmark
        self.quick = bool(quick)
        self.path = Path(out) if out is not None else RESULTS / f"{benchmark}.json"
        self.figures: dict[str, Any] = {}
        self.notes: list[str] = []
        self.data: dict[str, Any] = {}

    def __enter__(self) -> Recording:
        self._wall = time.perf_counter()
        self.data = {"benchmark": self.benchmark,
                     "command": " ".join([Path(sys.argv[0]).as_posix(), *sys.argv[1:]]) if sys.argv else "",
                     "quick": self.quick, "started": _now(), "git_commit": git_commit(),
                     "machine": {**describe(), "load_average_start": load_average()}}
        return self

    def __exit__(self, *exc: object) -> None:
        self.data["finished"] = _now()
        self.data["wall_s"] = round(time.perf_counter() - self._wall, 3)
        self.data["machine"]["load_average_end"] = load_average()

    def save(self) -> Path:
        """Write the JSON file (folders made as needed); returns its path."""
        self.data["figures"] = self.figures
        self.data["notes"] = self.notes
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.write_text(json.dumps(self.data, indent=2, default=_plain) + "\n")
        print(f"-> {self.path}")
        return self.path


def _plain(value: Any) -> Any:
    """numpy scalars and arrays as plain JSON numbers and lists."""
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"cannot write {type(value).__name__} as JSON")

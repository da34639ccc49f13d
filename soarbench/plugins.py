"""The installed plug-ins' entry points, read once per import path.

``importlib.metadata.entry_points`` reads every installed distribution's metadata on each call (3 ms here
with this environment's ~200 distributions); the harness asks for the registered controllers and metrics
in every episode. The scan is kept per (group, ``sys.path``): a folder added to the import path (the working
directory, a plug-in's site) is scanned afresh. A distribution installed into a folder already on the path
while a process runs is seen by the next process.
"""

from __future__ import annotations

import functools
import importlib.metadata
import sys


def entry_points(group: str) -> tuple[importlib.metadata.EntryPoint, ...]:
    """The entry points of ``group`` visible on the current import path, sorted by name."""
    return _scanned(group, tuple(sys.path))


@functools.lru_cache(maxsize=32)
def _scanned(group: str, path: tuple[str, ...]) -> tuple[importlib.metadata.EntryPoint, ...]:
    return tuple(sorted(importlib.metadata.entry_points(group=group), key=lambda ep: ep.name))

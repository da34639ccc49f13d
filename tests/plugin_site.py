"""A stand-in for ``pip install`` of a plug-in package in the tests: a module and its dist-info on a path
that the test puts on ``PYTHONPATH`` (entry points are read from ``*.dist-info/entry_points.txt``)."""

from __future__ import annotations

from pathlib import Path


def install_plugin(site: Path, distribution: str, group: str, entry_points: dict[str, str],
                   module: str | None = None, module_code: str | None = None) -> None:
    """Write ``module``'s code (if any) and ``distribution``'s metadata declaring ``entry_points`` in ``group``."""
    site.mkdir(parents=True, exist_ok=True)
    if module_code is not None:
        (site / f"{module}.py").write_text(module_code)
    info = site / f"{distribution}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {distribution}\nVersion: 0.1\n")
    lines = [f"{name} = {target}" for name, target in entry_points.items()]
    (info / "entry_points.txt").write_text(f"[{group}]\n" + "\n".join(lines) + "\n")

"""The layout rule: the core package ``soarbench`` depends on nothing in ``baselines/`` or ``optimal/``.

The plug-ins join through entry points (controllers: ``soarbench.controllers``; commands:
``soarbench.commands``), exactly as a user's package would; an import of a plug-in anywhere in the
core, even one inside a function that runs only for one command, breaks that.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import soarbench

CORE = Path(soarbench.__file__).resolve().parent
PLUG_INS = ("baselines", "optimal")


def plug_in_imports(source: str, filename: str = "<source>") -> list[tuple[int, str]]:
    """(line, imported module) of every import of a plug-in package in ``source``, at any depth of the tree."""
    found = []
    for node in ast.walk(ast.parse(source, filename=filename)):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:  # a relative import stays inside soarbench
            continue
        found += [(node.lineno, name) for name in names if name.split(".")[0] in PLUG_INS]
    return sorted(found)


def test_the_check_sees_imports_at_any_depth():
    source = ("import os\n"
              "def command():\n"
              "    from optimal.references import REFERENCES\n"
              "    if True:\n"
              "        import baselines.td3.train as train\n"
              "from soarbench import optimality\n"
              "from . import optimal\n")
    assert plug_in_imports(source) == [(3, "optimal.references"), (5, "baselines.td3.train")]


@pytest.mark.parametrize("path", sorted(CORE.rglob("*.py")), ids=lambda path: str(path.relative_to(CORE.parent)))
def test_the_core_imports_no_plug_in(path):
    found = plug_in_imports(path.read_text(encoding="utf-8"), str(path))
    assert not found, f"{path.relative_to(CORE.parent)} imports " + ", ".join(
        f"{name} (line {line})" for line, name in found) + ": the core may not depend on baselines/ or optimal/"


def test_the_core_has_python_files():
    # a wrong CORE would make the check above pass vacuously
    assert len(list(CORE.rglob("*.py"))) > 10 and (CORE / "cli.py").is_file()

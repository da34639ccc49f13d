"""The layout rule: the core package ``soarbench`` depends on nothing in ``baselines/`` or ``optimal/``.

Both install inside the namespace, as ``soarbench.baselines`` and ``soarbench.optimal``, but they are plug-ins:
they join through entry points (controllers: ``soarbench.controllers``; commands: ``soarbench.commands``), exactly
as a user's package would; an import of a plug-in anywhere in the core, absolute or relative, even one inside a
function that runs only for one command, breaks that.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import soarbench

CORE = Path(soarbench.__file__).resolve().parent
PLUG_INS = ("soarbench.baselines", "soarbench.optimal")


def plug_in_imports(source: str, filename: str = "<source>", package: str = "soarbench") -> list[tuple[int, str]]:
    """(line, imported module) of every import of a plug-in package in ``source``, at any depth of the tree;
    ``package``: the package the source is in, which its relative imports start from."""
    found = []
    for node in ast.walk(ast.parse(source, filename=filename)):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            parts = package.split(".")
            base = ".".join(parts[:len(parts) - node.level + 1]) if node.level else ""
            module = ".".join(p for p in (base, node.module or "") if p)
            # "from soarbench import optimal" imports the plug-in as much as "import soarbench.optimal" does
            names = [module, *(f"{module}.{alias.name}" for alias in node.names)]
        else:
            continue
        hits = [name for name in names if any(name == p or name.startswith(p + ".") for p in PLUG_INS)]
        found += [(node.lineno, hits[0])] if hits else []
    return sorted(found)


def test_the_check_sees_imports_at_any_depth():
    source = ("import os\n"
              "def command():\n"
              "    from soarbench.optimal.references import REFERENCES\n"
              "    if True:\n"
              "        import soarbench.baselines.td3.train as train\n"
              "from soarbench import optimality\n"
              "from . import optimal\n"
              "from .. import baselines\n"
              "from .optimal import names\n")
    assert plug_in_imports(source, package="soarbench.report") == [
        (3, "soarbench.optimal.references"), (5, "soarbench.baselines.td3.train"), (8, "soarbench.baselines")]
    # in the package soarbench itself, "from . import optimal" is the plug-in
    assert (7, "soarbench.optimal") in plug_in_imports(source, package="soarbench")


@pytest.mark.parametrize("path", sorted(CORE.rglob("*.py")), ids=lambda path: str(path.relative_to(CORE.parent)))
def test_the_core_imports_no_plug_in(path):
    parts = path.relative_to(CORE.parent).with_suffix("").parts
    package = ".".join(parts if parts[-1] == "__init__" else parts[:-1]).removesuffix(".__init__")
    found = plug_in_imports(path.read_text(encoding="utf-8"), str(path), package)
    assert not found, f"{path.relative_to(CORE.parent)} imports " + ", ".join(
        f"{name} (line {line})" for line, name in found) + ": the core may not depend on baselines/ or optimal/"


def test_the_core_has_python_files():
    # a wrong CORE would make the check above pass vacuously
    assert len(list(CORE.rglob("*.py"))) > 10 and (CORE / "cli.py").is_file()

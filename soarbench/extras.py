"""soarbench's optional dependencies: which extra installs each, and one clear line where one is missing.

The core (the model, the env, the harness, the suites and the CLI) needs casadi, numpy, scipy, gymnasium, typer and
rich only. The rest comes with an extra (``pip install 'soarbench[rl]'``; ``[all]`` installs every one):

* ``rl``: torch, stable-baselines3, safetensors, pyyaml (the learned baselines, ``sb3:ALGO:PATH`` controllers,
  ``soarbench train``);
* ``report``: matplotlib, jinja2, aerofiles, pandas, pyarrow (the report, IGC files, DataFrames, Parquet);
* ``ray``: ray (``--executor ray``).
"""

from __future__ import annotations

import importlib
from types import ModuleType

# top-level module -> the extra that installs it
EXTRA_OF = {"torch": "rl", "stable_baselines3": "rl", "safetensors": "rl", "yaml": "rl",
            "matplotlib": "report", "jinja2": "report", "aerofiles": "report", "pandas": "report", "pyarrow": "report",
            "ray": "ray"}
# top-level module -> its distribution's name, where the two differ
_DISTRIBUTION = {"stable_baselines3": "stable-baselines3", "yaml": "pyyaml"}


class MissingExtra(ImportError):
    """An optional dependency is not installed; the message is one line naming it and the extra to install."""


def missing_extra(module: str, needed_for: str) -> MissingExtra:
    """The error for ``module`` missing where ``needed_for`` (e.g. "soarbench report") needs it."""
    top = module.split(".")[0]
    return MissingExtra(f"{needed_for} needs {_DISTRIBUTION.get(top, top)}, which is not installed:"
                        f" pip install 'soarbench[{EXTRA_OF.get(top, 'all')}]'")


def require(module: str, needed_for: str) -> ModuleType:
    """``module`` imported, or :class:`MissingExtra` naming it and its extra where it is not installed."""
    try:
        return importlib.import_module(module)
    except ImportError as error:
        missing = getattr(error, "name", None) or module
        if missing.split(".")[0] not in EXTRA_OF:  # broken inside an installed package: not ours to explain
            raise
        raise missing_extra(missing, needed_for) from None


def optional_module_missing(error: BaseException) -> str | None:
    """The optional top-level module whose absence raised ``error`` (a ModuleNotFoundError), else None."""
    name = getattr(error, "name", None) if isinstance(error, ModuleNotFoundError) else None
    top = name.split(".")[0] if name else None
    return top if top in EXTRA_OF else None

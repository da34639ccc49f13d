"""soarbench: a benchmark suite for autonomous thermal soaring of an unpowered glider.

One CasADi glider model (6-DOF with a PID attitude autopilot, and its 3-DOF reduction) feeds a
gymnasium environment, a batched simulator and the optimal-control references. The harness is a
library too (:mod:`soarbench.api`): ``soarbench.run``, ``soarbench.load_results``, ``soarbench.evaluate``
and ``soarbench.optimal_references`` do what ``soarbench run`` / ``results`` / ``optimal`` do.
"""

import importlib
import sys
from typing import Any

from soarbench.controllers import Controller, Observation

# The env id's version is the env's (soarbench.env.ThermalSoaringEnv's "Version History"): v2 is model v3.
# v0 and v1 are not registered, so gymnasium refuses them in one line naming this id (DeprecatedEnv:
# "... Please use `soarbench/ThermalSoaring-v2`").
ENV_ID = "soarbench/ThermalSoaring-v2"

# Registered on import, except in a controller host (soarbench.harness.host run as the script, which marks
# its __main__): a host flies no env, and importing gymnasium would cost every host 85 ms of its start.
if not getattr(sys.modules.get("__main__"), "SOARBENCH_CONTROLLER_HOST", False):
    from gymnasium.envs.registration import register

    register(
        id=ENV_ID,
        entry_point="soarbench.env:ThermalSoaringEnv",
        vector_entry_point="soarbench.env:ThermalSoaringVectorEnv",
        # no TimeLimit: the horizon is the scenario's (100 s in the paper [P], 200 s in some general-suite
        # scenarios), and both envs truncate there with end_reason "horizon"; max_episode_steps=N still cuts shorter
        max_episode_steps=None,
        disable_env_checker=False,
    )

# imported on first use (PEP 562): the controller host (soarbench.harness.host) imports soarbench.controllers,
# hence this package, and must not load the simulator (CasADi, the plant, the air) it keeps away from [C]
_LAZY = {"Air": "soarbench.atmosphere", "Fidelity": "soarbench.model.plant", "make_plant": "soarbench.model.plant",
         "Scenario": "soarbench.scenarios", "StartState": "soarbench.scenarios",
         "run": "soarbench.api", "load_results": "soarbench.api", "evaluate": "soarbench.api",
         "optimal_references": "soarbench.api", "RunResult": "soarbench.api", "InputError": "soarbench.api"}
_SUBPACKAGES = ("atmosphere", "model", "scenarios", "flight", "env", "harness", "report", "ranges", "api")


def _package_version() -> str:
    """The installed distribution's version (pyproject.toml's, the one place it is written); outside an
    installation, the source checkout's pyproject.toml, else "0+unknown"."""
    import importlib.metadata

    try:
        return importlib.metadata.version("soarbench")
    except importlib.metadata.PackageNotFoundError:
        import tomllib
        from pathlib import Path

        try:
            with open(Path(__file__).resolve().parents[1] / "pyproject.toml", "rb") as file:
                return str(tomllib.load(file)["project"]["version"])
        except (OSError, KeyError, tomllib.TOMLDecodeError):
            return "0+unknown"


def __getattr__(name: str) -> Any:
    if name == "__version__":
        value: Any = _package_version()
    elif name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
    elif name in _SUBPACKAGES:
        value = importlib.import_module(f"soarbench.{name}")
    else:
        raise AttributeError(f"module 'soarbench' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY, "__version__"})


__all__ = ["ENV_ID", "Air", "Controller", "Fidelity", "InputError", "Observation", "RunResult", "Scenario",
           "StartState", "__version__", "evaluate", "load_results", "make_plant", "optimal_references", "run"]

"""soarbench: a benchmark suite for autonomous thermal soaring of an unpowered glider.

One CasADi glider model (6-DOF with a PID attitude autopilot, and its 3-DOF reduction) feeds a
gymnasium environment, a batched simulator and the optimal-control references.
"""

import importlib
from typing import Any

from gymnasium.envs.registration import register

from soarbench.controllers import Controller, Observation

__version__ = "0.1.0"

ENV_ID = "soarbench/ThermalSoaring-v0"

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
         "Scenario": "soarbench.scenarios", "StartState": "soarbench.scenarios"}
_SUBPACKAGES = ("atmosphere", "model", "scenarios", "flight", "env", "harness", "report", "ranges")


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
    elif name in _SUBPACKAGES:
        value = importlib.import_module(f"soarbench.{name}")
    else:
        raise AttributeError(f"module 'soarbench' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = ["ENV_ID", "Air", "Controller", "Fidelity", "Observation", "Scenario", "StartState", "make_plant",
           "__version__"]

"""soarbench: a benchmark suite for autonomous thermal soaring of an unpowered glider.

One CasADi glider model (6-DOF with a PID attitude autopilot, and its 3-DOF reduction) feeds a
gymnasium environment, a batched simulator and the optimal-control references.
"""

from gymnasium.envs.registration import register

from soarbench.atmosphere import Air
from soarbench.controllers import Controller, Observation
from soarbench.model.plant import Fidelity, make_plant
from soarbench.scenarios import Scenario, StartState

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

__all__ = ["ENV_ID", "Air", "Controller", "Fidelity", "Observation", "Scenario", "StartState", "make_plant",
           "__version__"]

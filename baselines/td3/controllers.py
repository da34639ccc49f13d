"""The ``td3`` controller: a trained TD3 actor (the paper's basic strategy, Sec. 3) read from file.

By default it flies ``baselines/policies/td3/chosen.json`` (+ ``.safetensors``), the best of the five
shipped seeds (see ``docs/reproduction.md``). Its ``version`` is the first 12 hex digits of the weights'
SHA-256, so results are keyed by the exact network that produced them.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from soarbench.baselines.td3.policy import ActorPolicy
from soarbench.controllers import Observation

if TYPE_CHECKING:  # not imported at run time: a controller host builds this without the simulator (casadi)
    from soarbench.scenarios import Scenario

POLICY_DIR = Path(__file__).resolve().parents[1] / "policies"
DEFAULT_ACTOR = POLICY_DIR / "td3" / "chosen.json"


def shipped_seeds(folder: Path = DEFAULT_ACTOR.parent) -> tuple[int, ...]:
    """The seeds of the shipped actors in ``folder`` (``seed_<N>.json`` beside ``chosen.json``; default
    TD3's), ascending."""
    found = (path.stem.removeprefix("seed_") for path in folder.glob("seed_*.json"))
    return tuple(sorted(int(stem) for stem in found if stem.isdigit()))


class TD3Controller:
    """Fly a TD3 actor: observation [tau, w] -> (theta_cmd, phi_cmd) in rad.

    Args:
        policy: the actor's manifest (or weights, or stem); default the shipped ``chosen`` actor.

    The actor reads tau = k (w_L - w_R) with the k stored in its manifest (100 [P]) and w, both as
    float32, exactly as the training environment gave them.
    """

    name = "td3"
    actor_kind = "td3-actor"  # the manifest kind it flies (soarbench.baselines.td3.policy.ACTOR_KINDS)
    policy_dir = DEFAULT_ACTOR.parent  # chosen.json and seed_<N>.json

    def __init__(self, policy: str | Path | None = None) -> None:
        self.actor = ActorPolicy.load(policy if policy is not None else self.policy_dir / "chosen.json",
                                      kind=self.actor_kind)
        self.version = self.actor.sha256[:12]
        # the plant its manifest says it was trained on; manifests without one are the paper's 6-DOF
        training = self.actor.manifest.get("training") or {}
        self.trained_fidelities = (str(training.get("fidelity", "sixdof")),)
        # the scenarios it learnt on, and those it was selected on (a chosen agent): its records there are in-sample
        chosen = self.actor.manifest.get("chosen") or {}
        digests = (training.get("scenario_digest"), *(training.get("training_scenario_digests") or ()),
                   *(chosen.get("selection_scenario_digests") or ()))
        self.training_scenario_digests = tuple(dict.fromkeys(d for d in digests if isinstance(d, str)))

    @classmethod
    def population(cls) -> tuple[int, ...]:
        """The training seeds shipped beside the chosen actor: each flies as ``<name>@<seed>``."""
        return shipped_seeds(cls.policy_dir)

    @classmethod
    def for_seed(cls, seed: int) -> TD3Controller:
        """The agent of training seed ``seed`` (``td3@3``: ``baselines/policies/td3/seed_3.json``)."""
        controller = cls(policy=cls.policy_dir / f"seed_{int(seed)}.json")
        controller.name = f"{cls.name}@{int(seed)}"
        return controller

    @property
    def torque_scale(self) -> float:
        return self.actor.torque_scale

    def reset(self, scenario: Scenario, seed: int) -> None:
        pass  # memoryless: the actor sees only the current [tau, w]

    def act(self, observation: Observation) -> tuple[float, float]:
        difference = np.float64(observation.updraft_left) - np.float64(observation.updraft_right)  # m/s
        theta, phi = self._commands(np.array([difference]), np.array([observation.updraft]))
        return float(theta[0]), float(phi[0])

    def policy_map(self, tau: Any, w: Any) -> tuple[np.ndarray, np.ndarray]:
        """(theta_cmd, phi_cmd) in rad for arrays of tau (k = 100, m/s) and w (m/s), broadcast together."""
        tau = np.asarray(tau, dtype=np.float64)
        return self._commands(tau / self.torque_scale, np.asarray(w, dtype=np.float64))

    def _commands(self, difference: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Commands from the wing-tip updraft difference w_L - w_R and w (m/s)."""
        return self.actor.policy_map(self.torque_scale * difference, w)

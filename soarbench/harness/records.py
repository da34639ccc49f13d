"""What one flown episode leaves behind: the record the results store keeps.

A record is keyed by (scenario digest, controller id, controller version, seed, fidelity, suite):
rerunning an interrupted run skips the keys already stored, so resume = rerun. The suite is part of
the key because one physical flight may appear in several suites (paper-t2's start (-50, -50) is also
a paper-t3 and a paper-t4 scenario) and each suite's tables must have it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


class Status:
    """Episode status values."""

    OK = "ok"  # flew to the horizon
    TERMINATED = "terminated"  # an episode limit ended it; ``end_reason`` says which
    CONTROLLER_ERROR = "controller_error"  # the controller raised (SystemExit included) or returned a bad action
    TIMEOUT = "timeout"  # a reset or a decision of the controller over its time budget; ``message`` says which
    CONTROLLER_CRASHED = "controller_crashed"  # the worker died inside the controller (exit code or signal)
    INFRASTRUCTURE_ERROR = "infrastructure_error"  # soarbench itself failed (a damaged cache, the simulator):
    #                                                never the controller's result; a rerun flies it again
    SOLVER_FAILURE = "solver_failure"  # an optimal-control reference that did not converge


# the statuses of an episode that failed: each counts as an error of the run
FAILED_STATUSES = (Status.CONTROLLER_ERROR, Status.TIMEOUT, Status.CONTROLLER_CRASHED, Status.INFRASTRUCTURE_ERROR)
# what a rerun flies again: always the infrastructure errors, with --retry-failed every failed status
ALWAYS_RETRIED = (Status.INFRASTRUCTURE_ERROR,)


@dataclass(frozen=True)
class EpisodeKey:
    scenario_digest: str
    controller: str
    controller_version: str
    seed: int
    fidelity: str
    suite: str


@dataclass(frozen=True)
class EpisodeRecord:
    """One episode's result, with how it was made.

    ``metrics`` maps metric names to floats (J/kg, m, m/s, s; see ``soarbench.harness.metrics``);
    ``trajectory`` maps column names (``t``, state names, ``pitch_cmd``, ``roll_cmd``, ``tau``, ``w``,
    ``energy``, ``reward``) to equal-length lists of floats at 1 s. ``metrics_version`` maps each
    metric computed from the trajectory to the version of its ``MetricSpec`` ({} for a record stored
    before metrics had versions, and for metrics not from a trajectory).
    """

    suite: str
    scenario_name: str
    scenario_digest: str
    scenario: dict[str, Any]  # Scenario.to_dict(): the full description, for provenance
    controller: str
    controller_version: str
    privileged: bool
    seed: int
    fidelity: str
    status: str
    end_reason: str | None
    message: str | None
    metrics: dict[str, float]
    trajectory: dict[str, list[float]] = field(repr=False)
    soarbench_version: str = ""
    git_commit: str = ""
    metrics_version: dict[str, int] = field(default_factory=dict, repr=False)

    @property
    def off_training_fidelity(self) -> bool:
        """True when the controller flew a fidelity it does not declare it was trained for.

        From the metric ``off_training_fidelity`` (``soarbench.harness.metrics``); False where the
        controller declares nothing, or for records made before the metric existed.
        """
        return self.metrics.get("off_training_fidelity") == 1.0

    @property
    def key(self) -> EpisodeKey:
        return EpisodeKey(self.scenario_digest, self.controller, self.controller_version, self.seed,
                          self.fidelity, self.suite)

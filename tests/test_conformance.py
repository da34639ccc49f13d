"""Conformance of every built-in scenario on both fidelities (as dm_control's suite test does).

For each scenario of each built-in suite (``list_suites``; a sub-suite's scenarios are its file's, so
each is flown once) and each fidelity: gymnasium's env checker passes on the env built for it, a
short rollout of fixed actions gives finite observations and rewards, the same seed replays it bit
for bit (in a second env and after a reset of the first), and the harness's episode metrics are
computable from a flown episode.

The checker's warnings fail a case, but for the one about an infinite observation bound where the
env documents it (air with a component of unknown updraft range: the Allen thermal).

Cost: the episode is flown by "wings-level" on a horizon cut to ``HORIZON_S`` (10 s,
``dataclasses.replace``) instead of the scenario's 100-200 s; the rollouts are ``ROLLOUT_STEPS``
(10) steps. The compiled plants come from the disk cache (one per air structure and fidelity).
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from soarbench.atmosphere import thermals_of
from soarbench.env import ThermalSoaringEnv
from soarbench.harness.records import Status
from soarbench.harness.runner import EpisodeTask, run_episode
from soarbench.scenarios import Scenario
from soarbench.suites import list_suites, load_suite

FIDELITIES = ("sixdof", "pointmass")
ROLLOUT_STEPS = 10
HORIZON_S = 10.0
# fixed actions in [-1, 1]^2 (pitch, roll): a gentle pull and alternating banks, the same every run
ACTIONS = np.array([[0.1, 0.5 * (-1) ** k] for k in range(ROLLOUT_STEPS)], dtype=np.float32)
# metrics finite in every flown episode; "captured" too when the air has a thermal; time_to_centre_s
# is NaN when the glider never nears a centre, and off_training_fidelity when no fidelity is declared
ALWAYS_FINITE = ("energy_gain_J_per_kg", "altitude_gain_m", "mean_climb_rate_m_s", "duration_s",
                 "control_effort_rad", "decision_time_ms", "decision_time_max_ms", "time_budget_s")


def _builtin_cases() -> list[tuple[str, Scenario, int]]:
    """(suite, scenario, first seed) for every distinct (file, scenario) of the built-in suites."""
    cases: dict[tuple[str, str], tuple[str, Scenario, int]] = {}
    for suite_name in list_suites():
        suite = load_suite(suite_name)
        for entry in suite.entries:
            # a sub-suite's scenarios are those of its file (suite.source): fly each once
            cases.setdefault((suite.source, entry.scenario.name), (suite_name, entry.scenario, entry.seeds[0]))
    return list(cases.values())


CASES = _builtin_cases()


def test_every_builtin_suite_is_covered():
    """Every scenario of every built-in suite (sub-suites included) is one of the cases below."""
    covered = {(s.name, s.digest()) for _, s, _ in CASES}
    for suite_name in list_suites():
        for scenario in load_suite(suite_name).scenarios:
            assert (scenario.name, scenario.digest()) in covered, (suite_name, scenario.name)
    assert len(CASES) >= 2 and {suite for suite, _, _ in CASES} >= {"paper", "general"}


def _rollout(env: ThermalSoaringEnv, seed: int) -> tuple[np.ndarray, np.ndarray]:
    obs, _ = env.reset(seed=seed)
    observations, rewards = [obs], []
    for action in ACTIONS:
        obs, reward, terminated, truncated, _ = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards)


@pytest.mark.parametrize("fidelity", FIDELITIES)
@pytest.mark.parametrize(("suite", "scenario", "seed"), CASES,
                         ids=[f"{suite}/{scenario.name}" for suite, scenario, _ in CASES])
def test_scenario_conforms(suite, scenario, seed, fidelity):
    env = ThermalSoaringEnv(scenario=scenario, fidelity=fidelity)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    # a checker warning (dtype, determinism, bounds) fails the case, but for the one the env documents:
    # air with a component of unknown updraft range (the Allen thermal) leaves that bound at +-inf
    unbounded = {"minimum": bool(np.any(np.isinf(env.observation_space.low))),
                 "maximum": bool(np.any(np.isinf(env.observation_space.high)))}
    unexpected = [str(w.message) for w in caught
                  if not any(unbounded[side] and f"space {side} value is" in str(w.message) and "infinity" in
                             str(w.message) for side in unbounded)]
    assert not unexpected, unexpected

    observations, rewards = _rollout(env, seed)
    assert len(rewards) == ROLLOUT_STEPS, "the glider must fly the whole short rollout"
    assert np.all(np.isfinite(observations)) and np.all(np.isfinite(rewards))
    assert all(env.observation_space.contains(obs) for obs in observations)

    again = _rollout(ThermalSoaringEnv(scenario=scenario, fidelity=fidelity), seed)
    replay = _rollout(env, seed)
    for other in (again, replay):
        assert np.array_equal(observations, other[0]) and np.array_equal(rewards, other[1])

    short = dataclasses.replace(scenario, horizon=HORIZON_S)
    record = run_episode(EpisodeTask(suite=suite, scenario=short, controller="wings-level", seed=seed,
                                     fidelity=fidelity))
    assert record.status == Status.OK, record.message
    assert record.end_reason == "horizon"
    metrics = record.metrics
    for name in ALWAYS_FINITE:
        assert math.isfinite(metrics[name]), name
    assert metrics["duration_s"] == pytest.approx(HORIZON_S, abs=1e-9)  # t sums 1 s steps
    if thermals_of(short.air):
        assert metrics["captured"] in (0.0, 1.0)
    else:
        assert math.isnan(metrics["captured"])
    assert math.isnan(metrics["time_to_centre_s"]) or 0.0 <= metrics["time_to_centre_s"] <= HORIZON_S

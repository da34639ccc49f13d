"""Episode runner: trajectories, metrics, and fault isolation of misbehaving controllers."""

import math

import numpy as np
import pytest

from soarbench.atmosphere import Air, BellThermal
from soarbench.env import training_scenario
from soarbench.harness.metrics import compute_metrics
from soarbench.harness.records import Status
from soarbench.harness.runner import (
    EpisodeTask,
    check_build_timeout,
    check_memory_limit,
    check_time_budget,
    run_episode,
)
from soarbench.scenarios import Scenario, StartState

HELPERS = "tests.harness.faulty_controllers"


def _task(controller, scenario=None, budget=1.0, fidelity="pointmass"):
    return EpisodeTask("test", scenario or training_scenario(), controller, seed=0, fidelity=fidelity,
                       time_budget_s=budget)


def test_episode_records_trajectory_and_metrics():
    record = run_episode(_task(f"{HELPERS}:Circling"))
    assert record.status == Status.OK and record.end_reason == "horizon"
    trajectory = record.trajectory
    assert len(trajectory["t"]) == 101  # the start and 100 one-second steps
    assert np.allclose(np.diff(trajectory["t"]), 1.0)
    gain = trajectory["energy"][-1] - trajectory["energy"][0]
    assert record.metrics["energy_gain_J_per_kg"] == pytest.approx(gain)
    assert record.metrics["energy_gain_J_per_kg"] == pytest.approx(sum(trajectory["reward"]))
    assert record.metrics["altitude_gain_m"] == pytest.approx(trajectory["h"][-1] - trajectory["h"][0])
    assert record.metrics["control_effort_rad"] == 0.0  # constant commands
    assert record.scenario_digest == training_scenario().digest()


@pytest.mark.parametrize("controller, message", [
    ("Raises", "RuntimeError: boom at step 3"),
    ("ReturnsNan", "non-finite"),
    ("ReturnsInf", "non-finite"),
    ("WrongShape", "2 numbers"),
    ("NotNumbers", "must return"),
])
def test_faulty_controller_ends_only_its_episode(controller, message):
    record = run_episode(_task(f"{HELPERS}:{controller}"))
    assert record.status == Status.CONTROLLER_ERROR
    assert message in record.message and "\n" not in record.message
    # the two good steps were flown and recorded, and metrics still computed
    assert len(record.trajectory["t"]) == 3
    assert math.isfinite(record.metrics["energy_gain_J_per_kg"])


def test_controller_over_time_budget_is_a_timeout_naming_the_decision_budget():
    """A slow decision is its own status, never controller_error, and says which budget."""
    record = run_episode(_task(f"{HELPERS}:TooSlow", budget=0.05))  # sleeps 3 s: far past 10 x 0.05 + 1 s
    assert record.status == Status.TIMEOUT
    assert "act at t = 2 s" in record.message and "decision budget of 0.05 s" in record.message


def test_waiting_is_not_charged_to_the_budget():
    """On a loaded machine a decision waits for a CPU; the budget counts what it computes."""
    record = run_episode(_task(f"{HELPERS}:WaitsALittle", budget=0.1, scenario=_short()))  # 0.3 s asleep each
    assert record.status == Status.OK, record.message


def test_native_code_is_never_interrupted_the_watchdog_ends_the_worker(tmp_path):
    """No signal reaches the worker inside native code (an alarm landing in CasADi raises "SystemError ...
    returned a result with an exception set"); the parent's watchdog ends it: a timeout."""
    from soarbench.harness.executors import run_tasks
    from soarbench.harness.store import ResultStore

    with ResultStore(tmp_path / "r.sqlite") as store:
        run_tasks([_task(f"{HELPERS}:CasadiForever", budget=0.05, scenario=_short())], store)
        [record] = store.records()
    assert record.status == Status.TIMEOUT and "did not return" in record.message, record.message


def _short():
    return Scenario("short", air=Air((BellThermal(),)), start=StartState(), horizon=4.0)


def test_metrics_time_to_centre_and_capture():
    scenario = Scenario("near", air=Air((BellThermal(radius=50.0),)), start=StartState(x=0.0, y=-15.0))
    record = run_episode(_task(f"{HELPERS}:Circling", scenario=scenario))
    assert record.metrics["time_to_centre_s"] == 0.0  # starts within R/2
    assert record.metrics["captured"] == 1.0
    far = Scenario("far", air=Air((BellThermal(radius=50.0),)), start=StartState(x=0.0, y=-800.0))
    record = run_episode(_task("wings-level", scenario=far))
    assert math.isnan(record.metrics["time_to_centre_s"]) and record.metrics["captured"] == 0.0


def test_metrics_without_thermal_are_nan():
    trajectory = {"t": [0.0, 1.0], "h": [100.0, 99.0], "x": [0.0, 8.0], "y": [0.0, 0.0],
                  "energy": [1013.0, 1003.0], "pitch_cmd": [math.nan, 0.0], "roll_cmd": [math.nan, 0.0]}
    metrics = compute_metrics(Air(), trajectory, [0.001])
    assert math.isnan(metrics["time_to_centre_s"]) and math.isnan(metrics["captured"])
    assert metrics["mean_climb_rate_m_s"] == pytest.approx(-1.0)


def test_flying_off_the_trained_fidelity_is_allowed_and_marked():
    """A policy flown on a plant it was not trained on is flown, and its record says so (NaN: no declaration)."""
    short = Scenario("short", air=Air((BellThermal(),)), start=StartState(), horizon=5.0)
    off = run_episode(_task(f"{HELPERS}:SixdofOnly", short, fidelity="pointmass"))
    on = run_episode(_task(f"{HELPERS}:SixdofOnly", short, fidelity="sixdof"))
    silent = run_episode(_task(f"{HELPERS}:Circling", short, fidelity="pointmass"))
    assert off.status in (Status.OK, Status.TERMINATED)  # allowed: it flies
    assert off.metrics["off_training_fidelity"] == 1.0 and off.off_training_fidelity
    assert on.metrics["off_training_fidelity"] == 0.0 and not on.off_training_fidelity
    assert math.isnan(silent.metrics["off_training_fidelity"]) and not silent.off_training_fidelity


def test_a_bad_trained_fidelities_claim_is_refused_in_one_line():
    from soarbench.controllers import ControllerLoadError, make_controller

    with pytest.raises(ControllerLoadError, match="trained_fidelities must name sixdof or pointmass, got 'hovercraft'"):
        make_controller(f"{HELPERS}:BadFidelityClaim")


@pytest.mark.slow
def test_a_controller_whose_constructor_hangs_or_dies_is_one_error_not_a_run_that_never_starts():
    """``soarbench run`` builds every controller once for its version before anything flies; that build
    is isolated like an episode's, so a hanging or dying constructor ends in a ControllerLoadError."""
    from soarbench.controllers import ControllerLoadError, controller_version, make_controller
    from soarbench.harness.executors import controller_versions

    hanging = "tests.harness.faulty_controllers:HangingConstructor"
    with pytest.raises(ControllerLoadError, match=f"controller '{hanging}' could not be built: building it did not"
                                                   " finish within 1 s"):
        controller_versions(["wings-level", hanging], build_limit_s=1.0)
    dying = "tests.harness.faulty_controllers:DyingConstructor"
    with pytest.raises(ControllerLoadError, match=f"controller '{dying}' could not be built: the worker exited with"
                                                   " code 3"):
        controller_versions([dying], build_limit_s=60.0)
    broken = "tests.harness.faulty_controllers:BrokenConstructor"
    with pytest.raises(ControllerLoadError, match="could not be built: RuntimeError: no weights at /nowhere"):
        controller_versions([broken], build_limit_s=60.0)
    isolated = controller_versions(["wings-level", "pilot-centring"], build_limit_s=60.0)
    assert isolated == {name: controller_version(make_controller(name)) for name in ("wings-level", "pilot-centring")}
    assert isolated == controller_versions(["pilot-centring", "wings-level"])  # built here: the same versions


@pytest.mark.parametrize("check, option", [(check_time_budget, "--time-budget"), (check_memory_limit, "--memory-limit"),
                                           (check_build_timeout, "--build-timeout")])
def test_limits_refuse_booleans_zero_and_non_numbers_naming_the_option(check, option):
    # True would pass float() as 1.0: a limit is a number, never a switch
    for bad in (True, False, 0, -1.0, math.nan, math.inf, "fast", None, 1e9):
        with pytest.raises(ValueError, match=f"^{option} must be a number of "):
            check(bad)
    assert check(0.5) > 0

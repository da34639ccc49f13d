"""The public flight loop: commands in rad clipped to the plant's box, the env wrapping it bit for bit,
and the runner recording exactly what the plant flew."""

import dataclasses
import math

import numpy as np
import pytest

from soarbench.atmosphere import Air, BellThermal, DrydenTurbulence
from soarbench.env import ThermalSoaringEnv, action_to_command, checked_action, training_scenario
from soarbench.flight import Flight, clip_command
from soarbench.harness.runner import EpisodeTask, run_episode
from soarbench.model.plant import PITCH_MAX, PITCH_MIN, ROLL_LIMIT, initial_state, make_plant
from soarbench.scenarios import Scenario, StartState

FIDELITIES = ["sixdof", "pointmass"]


def _turbulent_thermal() -> Scenario:
    return Scenario("thermal+dryden", air=Air((BellThermal(w_max=8.0, radius=50.0), DrydenTurbulence(seed=0))),
                    start=StartState())


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_env_is_the_flight_with_actions_mapped_to_rad(fidelity):
    scenario = _turbulent_thermal()
    actions = np.random.default_rng(2).uniform(-1.3, 1.3, (15, 2))
    env = ThermalSoaringEnv(scenario=scenario, fidelity=fidelity)
    obs, info = env.reset(seed=7)
    flight = Flight(scenario, fidelity, seed=7)
    reading = flight.reset()
    assert obs.tobytes() == reading.paper_observation.tobytes() and obs.dtype == np.float32
    assert info["state"] == reading.state and info["energy"] == reading.energy
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        reading = flight.step(action_to_command(checked_action(action, (2,))))
        assert obs.tobytes() == reading.paper_observation.tobytes()
        assert (reward, terminated, truncated) == (reading.reward, reading.terminated, reading.truncated)
        assert info["command"] == reading.command and info["end_reason"] == reading.end_reason
        assert info["state"] == reading.state and info["airspeed"] == reading.airspeed
        if reading.done:
            break
    assert env.state.tobytes() == flight.state.tobytes()


def test_commands_are_clipped_to_the_plant_box():
    assert clip_command((1.0, -2.0)).tolist() == [PITCH_MAX, -ROLL_LIMIT]
    assert clip_command((-1.0, 2.0)).tolist() == [PITCH_MIN, ROLL_LIMIT]
    inside = (0.01, -0.3)
    assert clip_command(inside).tolist() == list(inside)  # untouched, to the bit
    clipped, exact = Flight(training_scenario()), Flight(training_scenario())
    clipped.reset(), exact.reset()
    reading = clipped.step((1.0, -2.0))
    assert reading.command == (PITCH_MAX, -ROLL_LIMIT)
    assert reading.state == exact.step((PITCH_MAX, -ROLL_LIMIT)).state
    # the env's action box maps onto the plant's box exactly, so the flight's clip never moves an env command
    assert action_to_command(np.array([[-1.0, 1.0], [-1.0, 1.0]])).tolist() == [[PITCH_MIN, PITCH_MAX],
                                                                                 [-ROLL_LIMIT, ROLL_LIMIT]]


@pytest.mark.parametrize("command", [(0.0,), (0.0, 0.0, 0.0), (math.nan, 0.0), (0.0, math.inf)])
def test_a_bad_command_raises(command):
    flight = Flight(training_scenario())
    flight.reset()
    with pytest.raises(ValueError, match="command"):
        flight.step(command)


def test_step_needs_a_reset_and_reset_starts_over():
    flight = Flight(training_scenario(), "pointmass")
    with pytest.raises(RuntimeError, match="reset"):
        flight.step((0.0, 0.0))
    first = flight.reset()
    assert (first.time, first.reward, first.end_reason, first.done) == (0.0, 0.0, None, False)
    assert all(math.isnan(c) for c in first.command)
    for _ in range(3):
        flight.step((0.0, 0.3))
    assert flight.steps == 3
    again = flight.reset()
    assert flight.steps == 0
    # a frozen dataclass holding a NaN command: compare the fields NaN-aware
    assert dataclasses.replace(again, command=(0.0, 0.0)) == dataclasses.replace(first, command=(0.0, 0.0))


def test_the_horizon_truncates():
    scenario = dataclasses.replace(training_scenario(), horizon=3.0, start=StartState(h=300.0))
    flight = Flight(scenario, "pointmass")
    readings = [flight.reset()] + [flight.step((0.0, 0.0)) for _ in range(3)]
    assert [r.truncated for r in readings] == [False, False, False, True]
    assert readings[-1].end_reason == "horizon" and not readings[-1].terminated
    assert readings[-1].time == pytest.approx(3.0)  # t integrates with the state (RK4 sub-steps)


def test_seed_seeds_the_air():
    scenario = Scenario("dryden", air=Air((DrydenTurbulence(seed=0),)), start=StartState(x=0.0, y=0.0))
    one, same, other = Flight(scenario, seed=1), Flight(scenario, seed=1), Flight(scenario, seed=2)
    assert one.scenario == scenario.with_seed(1)
    assert one.reset() == same.reset() and one.reset().updraft != other.reset().updraft


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_runner_records_the_commands_the_plant_flew(fidelity):
    # pilot-centring computes its commands in rad; the runner once sent them through the env's
    # [-1, 1] action and back, flying a command a few ulps away from the one it recorded
    scenario = dataclasses.replace(training_scenario(), horizon=25.0)
    record = run_episode(EpisodeTask("test", scenario, "pilot-centring", 0, fidelity))
    assert record.status == "ok", record.message
    trajectory = record.trajectory
    plant = make_plant(fidelity, scenario.air, scenario.airframe)
    s = scenario.start
    state = initial_state(plant, scenario.air, s.x, s.y, s.h, s.airspeed, s.heading, s.roll, s.pitch)
    air = scenario.air.parameter_vector()
    for k in range(1, len(trajectory["t"])):
        command = np.array([trajectory["pitch_cmd"][k], trajectory["roll_cmd"][k]])
        state = np.asarray(plant.native_step(state, command, air), dtype=float).ravel()
        recorded = np.array([trajectory[name][k] for name in plant.state_names])
        assert state.tobytes() == recorded.tobytes(), f"step {k}"


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_one_gliders_end_reason_is_end_reasons(fidelity):
    # Flight.step decides its glider's end on Python floats; end_reasons decides on arrays: the same answer
    from soarbench.flight import _end_reason, end_reasons
    from soarbench.model import pointmass
    from soarbench.model.plant import READING_NAMES

    scenario = training_scenario()
    plant = Flight(scenario, fidelity).plant
    base = Flight(scenario, fidelity).start_state()
    readings = np.asarray(plant.native_readings(base, scenario.air.parameter_vector()), dtype=float).ravel()
    airspeed = READING_NAMES.index("airspeed")
    cases = [(base, readings)]
    for name, value in (("h", 19.999), ("h", 20.0), ("h", math.nan), ("x", math.inf)):
        state = base.copy()
        state[plant.index(name)] = value
        cases.append((state, readings))
    for value in (4.999, 5.0, 30.0, 30.001, math.nan):
        changed = readings.copy()
        changed[airspeed] = value
        cases.append((base, changed))
    if fidelity == "pointmass":
        for value in (pointmass.MAX_FLIGHT_PATH, -pointmass.MAX_FLIGHT_PATH - 1e-9):
            state = base.copy()
            state[plant.index("flight_path")] = value
            cases.append((state, readings))
    low = base.copy()
    low[plant.index("h")] = 10.0
    slow = readings.copy()
    slow[airspeed] = 1.0
    cases.append((low, slow))  # two limits at once: the first in end_reasons' order
    for state, values in cases:
        expected = end_reasons(scenario, plant, state[:, None], values[:, None])[0]
        assert _end_reason(scenario, plant, state.tolist(), values.tolist()) == expected
    assert {end_reasons(scenario, plant, s[:, None], v[:, None])[0] for s, v in cases} >= {
        None, "altitude_below_minimum", "non_finite_state", "airspeed_below_minimum", "airspeed_above_maximum"}


def test_a_copied_flight_flies_on_as_the_original():
    # the plant's call buffers point into the flight's own arrays: a copy makes its own and flies the same
    import copy
    import pickle

    flight = Flight(_turbulent_thermal(), "sixdof", seed=3)
    flight.reset()
    flight.step((0.02, 0.3))
    copies = [copy.deepcopy(flight), pickle.loads(pickle.dumps(flight))]
    expected = [flight.step((0.05, -0.2)) for _ in range(3)]
    for other in copies:
        assert [other.step((0.05, -0.2)) for _ in range(3)] == expected


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_the_limits_are_the_flights_on_a_flight_across_each(fidelity):
    # a dive past max_airspeed, then a climb below min_airspeed, then down through min_altitude, several
    # limits broken at once on the way: inside_limits and broken_limits' first say what Flight says
    from soarbench.flight import LIMIT_REASONS, _end_reason, broken_limits, end_reasons, inside_limits
    from soarbench.model import pointmass
    from soarbench.model.plant import READING_NAMES

    scenario = Scenario("limits", start=StartState(h=100.0, airspeed=8.0), min_altitude=77.0, min_airspeed=6.5,
                        max_airspeed=12.0, horizon=60)
    flight = Flight(scenario, fidelity)
    flight.reset()
    steps = [flight.step((PITCH_MIN, 0.0) if k < 12 else (PITCH_MAX, 0.0)) for k in range(30)]
    plant = flight.plant
    states = np.array([[s.state[name] for name in plant.state_names] for s in steps]).T
    air = scenario.air.parameter_vector()
    readings = np.array([np.asarray(plant.native_readings(states[:, k], air), dtype=float).ravel()
                         for k in range(states.shape[1])]).T
    # columns Flight cannot fly to: a NaN altitude, an infinite position, for the point mass a steep path
    edited = [("h", math.nan), ("x", math.inf)]
    if fidelity == "pointmass":
        edited += [("flight_path", pointmass.MAX_FLIGHT_PATH + 1e-9), ("flight_path", -pointmass.MAX_FLIGHT_PATH)]
    extra = np.repeat(states[:, :1], len(edited), axis=1)
    for k, (name, value) in enumerate(edited):
        extra[plant.index(name), k] = value
    states = np.hstack([states, extra])
    readings = np.hstack([readings, np.repeat(readings[:, :1], len(edited), axis=1)])

    flown = [s.end_reason for s in steps]
    flown += [_end_reason(scenario, plant, states[:, k].tolist(), readings[:, k].tolist())
              for k in range(len(steps), states.shape[1])]
    airspeed = readings[READING_NAMES.index("airspeed")]
    finite = np.all(np.isfinite(states), axis=0) & np.all(np.isfinite(readings), axis=0)
    flight_path = states[plant.index("flight_path")] if fidelity == "pointmass" else None
    inside = inside_limits(scenario, states[plant.index("h")], airspeed, finite, flight_path)
    broken = np.array(np.broadcast_arrays(*broken_limits(scenario, states[plant.index("h")], airspeed, finite,
                                                         flight_path)))
    first = [LIMIT_REASONS[k] if b.any() else None for k, b in zip(np.argmax(broken, axis=0), broken.T, strict=True)]
    assert inside.tolist() == [reason is None for reason in flown]
    assert first == flown == end_reasons(scenario, plant, states, readings)
    crossed = set(LIMIT_REASONS) - ({"flight_path_beyond_point_mass"} if fidelity == "sixdof" else set())
    assert set(flown) == {None, *crossed}
    assert (broken.sum(axis=0) > 1).any()  # a node over two limits: the first in LIMIT_REASONS names it
    # floats, one glider at a time, as Flight.step gives them
    assert inside_limits(scenario, 80.0, 8.0).tolist() is True
    assert [bool(b) for b in broken_limits(scenario, 70.0, 13.0)] == [False, True, False, True, False]

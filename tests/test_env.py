"""The gymnasium environments: conformance, agreement with the raw Function, determinism, bad input."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import soarbench
from soarbench.atmosphere import Air, BellThermal, DrydenTurbulence
from soarbench.env import (
    ThermalSoaringEnv,
    ThermalSoaringVectorEnv,
    action_to_command,
    command_to_action,
    training_scenario,
)
from soarbench.model.pointmass import MAX_FLIGHT_PATH
from soarbench.scenarios import Scenario, StartState, load_suite

FIDELITIES = ["sixdof", "pointmass"]


def _turbulent_scenario() -> Scenario:
    return Scenario("dryden", air=Air((DrydenTurbulence(seed=0),)), start=StartState(x=0.0, y=0.0))


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_gymnasium_and_sb3_env_checkers(fidelity):
    env = gym.make(soarbench.ENV_ID, fidelity=fidelity)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")  # the observation is unbounded on purpose
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_vector_env_checker_shapes(fidelity):
    envs = gym.make_vec(soarbench.ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", fidelity=fidelity)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3, 2) and obs.dtype == np.float32
    obs, rewards, terminated, truncated, _ = envs.step(envs.action_space.sample())
    assert obs.shape == (3, 2) and rewards.shape == (3,) and terminated.shape == (3,)


def _raw_rollout(scenario, fidelity, actions, seed):
    flown = scenario.with_seed(seed)
    plant = soarbench.make_plant(fidelity, flown.air)
    from soarbench.model.plant import initial_state

    s = flown.start
    state = initial_state(plant, flown.air, s.x, s.y, s.h, s.airspeed, s.heading, s.roll, s.pitch)
    p = flown.air.parameter_vector()
    energies = [plant.read(state, p)["energy"]]
    for action in actions:
        state = np.asarray(plant.step(state, action_to_command(action), p)).ravel()
        energies.append(plant.read(state, p)["energy"])
    return state, np.diff(energies)


@pytest.mark.parametrize("fidelity", FIDELITIES)
@pytest.mark.parametrize("make_scenario", [training_scenario, _turbulent_scenario])
def test_env_vector_env_and_raw_function_agree(fidelity, make_scenario):
    scenario = make_scenario()
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1, 1, (12, 2))
    env = ThermalSoaringEnv(scenario=scenario, fidelity=fidelity)
    env.reset(seed=7)
    env_rewards = [env.step(a)[1] for a in actions]
    env_state = np.array(list(env.unwrapped._state))

    venv = soarbench.env.ThermalSoaringVectorEnv(num_envs=2, scenario=scenario, fidelity=fidelity)
    venv.reset(seed=[7, 7])
    vec_rewards = [venv.step(np.stack([a, a]))[1] for a in actions]
    raw_state, raw_rewards = _raw_rollout(scenario, fidelity, actions, seed=7)

    np.testing.assert_allclose(env_state, raw_state, rtol=0, atol=1e-10)
    np.testing.assert_allclose(venv.states[:, 0], raw_state, rtol=0, atol=1e-10)
    np.testing.assert_allclose(venv.states[:, 1], raw_state, rtol=0, atol=1e-10)
    np.testing.assert_allclose(env_rewards, raw_rewards, atol=1e-10)
    np.testing.assert_allclose(np.array(vec_rewards)[:, 0], raw_rewards, atol=1e-10)


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_same_seed_bit_identical_episode(fidelity):
    def episode(seed):
        env = ThermalSoaringEnv(scenario=_turbulent_scenario(), fidelity=fidelity)
        obs, _ = env.reset(seed=seed)
        rows = [obs]
        for k in range(30):
            obs, reward, terminated, truncated, _ = env.step(np.array([0.5, math.sin(k / 5)]))
            rows.append(np.append(obs, reward))
            if terminated or truncated:
                break
        return np.concatenate(rows)

    first, again, other = episode(11), episode(11), episode(12)
    assert first.tobytes() == again.tobytes()
    assert not np.array_equal(first, other)


def test_reward_is_energy_change_and_episode_truncates_at_horizon():
    env = ThermalSoaringEnv(fidelity="pointmass")
    _, info = env.reset(seed=0)
    energy0 = info["energy"]
    assert energy0 == pytest.approx(9.81 * 100 + 0.5 * 8.0**2)  # E0/m ~ 1013 J/kg (SPEC 1)
    total, steps = 0.0, 0
    while True:
        _, reward, terminated, truncated, info = env.step(np.array([1.0, 0.6]))
        total += reward
        steps += 1
        if terminated or truncated:
            break
    assert truncated and not terminated and steps == 100 and info["end_reason"] == "horizon"
    assert total == pytest.approx(info["energy"] - energy0, abs=1e-9)
    assert total > 0  # circling through a strong thermal gains energy


def test_clockwise_circling_gives_negative_tau():
    # circling right (clockwise from above) around the thermal centre, the right wing points in [P]
    env = ThermalSoaringEnv(scenario=Scenario("centred", air=Air((BellThermal(),)),
                                              start=StartState(x=0.0, y=-12.0)), fidelity="sixdof")
    env.reset(seed=0)
    taus = [env.step(np.array([1.0, 1.0]))[0][0] for _ in range(20)]
    assert np.mean(taus[5:]) < 0


def test_stall_terminates_with_reason():
    scenario = Scenario("slow", start=StartState(airspeed=5.2, pitch=math.radians(20)))
    env = ThermalSoaringEnv(scenario=scenario, fidelity="sixdof")
    env.reset()
    reasons = []
    for _ in range(10):
        *_, terminated, truncated, info = env.step(np.array([1.0, 0.0]))
        if terminated:
            reasons.append(info["end_reason"])
            break
    assert reasons and reasons[0] in {"airspeed_below_minimum", "altitude_below_minimum"}


def test_point_mass_ends_where_it_stops_modelling_the_glider():
    # paper-t6 seed 0, wings level: a gust stalls the glider near t = 13 s. The point mass keeps its
    # pitch at 0 while the flight path falls through -90 deg (where its heading rate is singular);
    # the episode must end there, not fly on upside down, and the vector env must agree.
    scenario = load_suite("paper-t6").scenarios[0]
    level = command_to_action(np.zeros(2))
    env = ThermalSoaringEnv(scenario=scenario, fidelity="pointmass")
    env.reset(seed=0)
    flight_paths = []
    for _ in range(100):
        *_, terminated, truncated, info = env.step(level)
        if terminated or truncated:
            break
        flight_paths.append(info["state"]["flight_path"])
    assert info["end_reason"] == "flight_path_beyond_point_mass"
    assert abs(info["state"]["flight_path"]) > MAX_FLIGHT_PATH
    assert max(np.abs(flight_paths)) <= MAX_FLIGHT_PATH and info["state"]["h"] > scenario.min_altitude
    vector = ThermalSoaringVectorEnv(1, scenario=scenario, fidelity="pointmass")
    vector.reset(seed=0)
    for _ in range(len(flight_paths) + 1):
        *_, terminated, _, infos = vector.step(level[None, :])
    assert terminated[0] and infos["end_reason"][0] == "flight_path_beyond_point_mass"
    sixdof = ThermalSoaringEnv(scenario=scenario, fidelity="sixdof")  # the rule is the point mass's only
    sixdof.reset(seed=0)
    for _ in range(100):
        *_, terminated, truncated, info = sixdof.step(level)
        if terminated or truncated:
            break
    assert info["end_reason"] != "flight_path_beyond_point_mass"


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [0.0], [0.0, 0.0, 0.0]])
def test_bad_action_raises_clear_value_error(bad):
    env = ThermalSoaringEnv(fidelity="pointmass")
    env.reset()
    with pytest.raises(ValueError, match="action must"):
        env.step(np.array(bad))


def test_action_mapping_round_trip():
    actions = np.random.default_rng(0).uniform(-1, 1, (2, 50))
    np.testing.assert_allclose(command_to_action(action_to_command(actions)), actions, atol=1e-12)
    pitch, roll = action_to_command(np.array([1.0, -1.0]))
    assert pitch == pytest.approx(soarbench.env.PITCH_MAX) and roll == pytest.approx(-soarbench.env.ROLL_LIMIT)

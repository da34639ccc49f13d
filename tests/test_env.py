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
    end_reasons,
    training_scenario,
)
from soarbench.model.plant import PITCH_MAX, ROLL_LIMIT
from soarbench.model.pointmass import MAX_FLIGHT_PATH
from soarbench.scenarios import Scenario, StartState
from soarbench.suites import load_suite

FIDELITIES = ["sixdof", "pointmass"]

# gymnasium's checkers (its env checker, the PassiveEnvChecker gym.make wraps around the env, the vector env's
# checks) warn through gymnasium.logger ("WARN: ..."), SB3's check_env through warnings: here both are errors,
# so a conformance regression fails instead of scrolling past
pytestmark = [pytest.mark.filterwarnings("error:.*WARN: "),
              pytest.mark.filterwarnings("error::UserWarning:stable_baselines3.common.env_checker")]


def _turbulent_scenario() -> Scenario:
    return Scenario("dryden", air=Air((DrydenTurbulence(seed=0),)), start=StartState(x=0.0, y=0.0))


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_gymnasium_and_sb3_env_checkers(fidelity):
    env = gym.make(soarbench.ENV_ID, fidelity=fidelity)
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
    env_state = env.unwrapped.state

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
    assert energy0 == pytest.approx(9.81 * 100 + 0.5 * 8.0**2)  # E0/m ~ 1013 J/kg (docs/spec.md section 1)
    total, steps = 0.0, 0
    circling = command_to_action(np.array([math.radians(-2.0), math.radians(20.0)]))  # -2 deg, 20 deg bank
    while True:
        _, reward, terminated, truncated, info = env.step(circling)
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
    # a zoom at 40 deg from 5.2 m/s (model v2's stall is recoverable: from 20 deg it flies on)
    scenario = Scenario("slow", start=StartState(airspeed=5.2, pitch=math.radians(40)))
    env = ThermalSoaringEnv(scenario=scenario, fidelity="sixdof")
    env.reset()
    reasons = []
    for _ in range(10):
        *_, terminated, truncated, info = env.step(np.array([1.0, 0.0]))
        if terminated:
            reasons.append(info["end_reason"])
            break
    assert reasons and reasons[0] in {"airspeed_below_minimum", "altitude_below_minimum"}


def test_point_mass_guard_ends_a_flight_path_beyond_80_deg_and_a_gust_stall_stays_far_from_it():
    # paper-t6 seed 0 stalls the point mass in a gust at t ~ 13 s, holding pitch 0: alpha is bounded by
    # the elevator, so its flight path stays within 45 deg, far from the guard, in the single and the
    # vector env alike. The guard itself ends a state past it.
    scenario = load_suite("paper-t6").scenarios[0]
    level = command_to_action(np.zeros(2))
    env = ThermalSoaringEnv(scenario=scenario, fidelity="pointmass")
    env.reset(seed=0)
    flight_paths, reasons = [], []
    for _ in range(100):
        *_, terminated, truncated, info = env.step(level)
        flight_paths.append(info["state"]["flight_path"])
        if terminated or truncated:
            reasons.append(info["end_reason"])
            break
    assert max(np.abs(flight_paths)) < math.radians(45.0)
    assert reasons[0] != "flight_path_beyond_point_mass"
    vector = ThermalSoaringVectorEnv(1, scenario=scenario, fidelity="pointmass")
    vector.reset(seed=0)
    for _ in range(len(flight_paths)):
        *_, terminated, truncated, infos = vector.step(level[None, :])
    assert (terminated[0] or truncated[0]) and infos["end_reason"][0] == reasons[0]
    plant = env.plant
    state = np.array([0.0, 0.0, 100.0, 9.0, -MAX_FLIGHT_PATH - 0.01, 0.0, 0.0, 0.0, 13.0])
    readings = np.asarray(plant.readings(state, env.flight_scenario.air.parameter_vector())).reshape(-1, 1)
    assert end_reasons(scenario, plant, state[:, None], readings) == ["flight_path_beyond_point_mass"]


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
    assert pitch == PITCH_MAX and roll == -ROLL_LIMIT  # exactly: the box's corners, which Flight's clip keeps


# --- seeding per gymnasium's convention -------------------------------------------------------------


def _gusts(env, steps=5):
    """The w observations of a few level steps: the turbulence realisation the episode flies."""
    level = command_to_action(np.zeros(2))
    return np.array([env.step(level)[0][1] for _ in range(steps)])


def test_unseeded_reset_draws_new_turbulence_reproducibly_from_the_first_seed():
    scenario = load_suite("paper-t6").scenarios[0]  # pure Dryden turbulence
    env = ThermalSoaringEnv(scenario=scenario, fidelity="pointmass")
    env.reset(seed=1)
    first = _gusts(env)
    env.reset()
    second = _gusts(env)
    env.reset()
    third = _gusts(env)
    assert env.flight_scenario.seed not in (0, 1)
    fresh = ThermalSoaringEnv(scenario=scenario, fidelity="pointmass")
    fresh.reset(seed=0)
    seed0 = _gusts(fresh)
    # an unseeded reset neither repeats the seeded episode nor falls back to the scenario's seed 0
    assert not np.array_equal(second, first) and not np.array_equal(second, seed0)
    assert not np.array_equal(third, second)
    # the sequence is reproducible from the first seed
    again = ThermalSoaringEnv(scenario=scenario, fidelity="pointmass")
    again.reset(seed=1)
    np.testing.assert_array_equal(_gusts(again), first)
    again.reset()
    np.testing.assert_array_equal(_gusts(again), second)
    again.reset()
    np.testing.assert_array_equal(_gusts(again), third)


def test_explicit_seed_flies_the_scenario_with_that_seed():
    # what the harness relies on: reset(seed=s) flies scenario.with_seed(s), whatever came before
    scenario = load_suite("paper-t6").scenarios[0]
    env = ThermalSoaringEnv(scenario=scenario, fidelity="pointmass")
    env.reset()
    env.reset(seed=3)
    assert env.flight_scenario == scenario.with_seed(3)


def test_vector_env_autoreset_draws_new_turbulence():
    scenario = load_suite("paper-t6").scenarios[0]
    short = Scenario("short", air=scenario.air, start=scenario.start, horizon=3.0)
    level = command_to_action(np.zeros(2))[None, :]

    def run():
        envs = ThermalSoaringVectorEnv(1, scenario=short, fidelity="pointmass")
        envs.reset(seed=5)
        seeds = [envs.flight_scenarios[0].seed]
        for _ in range(2):
            for _ in range(4):  # 3 steps, then the autoreset step
                envs.step(level)
            seeds.append(envs.flight_scenarios[0].seed)
        return seeds

    seeds = run()
    assert seeds[0] == 5 and len(set(seeds)) == 3 and 0 not in seeds[1:]
    assert run() == seeds


def test_options_scenario_flies_that_scenario_for_one_episode():
    env = ThermalSoaringEnv(fidelity="pointmass")  # the training thermal, w_max = 8 m/s
    weaker = Scenario("weak", air=Air((BellThermal(w_max=3.0),)), start=StartState(x=0.0, y=0.0))
    obs, _ = env.reset(seed=2, options={"scenario": weaker})
    assert env.flight_scenario == weaker.with_seed(2) and obs[1] == pytest.approx(3.0, abs=1e-5)
    env.reset()
    assert env.flight_scenario.name == "paper-training"
    stronger = Scenario("strong", air=Air((BellThermal(w_max=12.0),)))
    with pytest.raises(ValueError, match="outside this env's observation space"):
        env.reset(options={"scenario": stronger})
    with pytest.raises(ValueError, match="unknown key"):
        env.reset(options={"scenrio": weaker})


def test_suite_env_samples_every_scenario_reproducibly():
    suite = load_suite("paper-t2")
    env = gym.make(soarbench.ENV_ID, suite="paper-t2", fidelity="pointmass")

    def names(seed):
        env.reset(seed=seed)
        flown = [env.unwrapped.flight_scenario]
        for _ in range(30):
            env.reset()
            flown.append(env.unwrapped.flight_scenario)
        return [s.name for s in flown], [s.seed for s in flown]

    first = names(4)
    assert set(first[0]) == set(suite.names) and first[1][0] == 4
    assert names(4) == first
    envs = ThermalSoaringVectorEnv(4, suite="paper-t2", fidelity="pointmass")
    envs.reset(seed=0)
    assert [s.seed for s in envs.flight_scenarios] == [0, 1, 2, 3]
    with pytest.raises(ValueError, match="air structure"):
        ThermalSoaringVectorEnv(2, suite="paper", fidelity="pointmass")  # bell, Gedeon and Dryden mixed


@pytest.mark.parametrize("suite", ["paper-t2", "paper-t5", "paper-t6"])
def test_observations_stay_inside_finite_bounds(suite):
    envs = ThermalSoaringVectorEnv(8, suite=suite, fidelity="pointmass")
    space = envs.single_observation_space
    if suite != "paper-t6":  # thermals have closed-form ranges; turbulence only if it declares one
        assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))
    obs, _ = envs.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(150):
        assert np.all(obs >= space.low) and np.all(obs <= space.high)
        obs, *_ = envs.step(rng.uniform(-1, 1, (8, 2)))


def test_registered_id_passes_both_checkers_with_finite_bounds_and_no_time_limit():
    env = gym.make(soarbench.ENV_ID, fidelity="pointmass", render_mode="rgb_array")
    assert env.spec.max_episode_steps is None  # the scenario's horizon ends an episode
    assert np.all(np.isfinite(env.observation_space.low)) and np.all(np.isfinite(env.observation_space.high))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning either: bounded spaces, seeding, render
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)
    suite_env = gym.make(soarbench.ENV_ID, suite="paper-t6", fidelity="pointmass")
    check_env(suite_env.unwrapped, skip_render_check=True)


def test_rgb_array_render_shows_the_flight_and_human_needs_a_display(monkeypatch):
    env = ThermalSoaringEnv(fidelity="pointmass", render_mode="rgb_array")
    env.reset(seed=0)
    start = env.render()
    for _ in range(10):
        env.step(np.array([1.0, 0.8]))
    later = env.render()
    assert start.shape == later.shape == (320, 640, 3) and later.dtype == np.uint8
    assert not np.array_equal(start, later)  # the track and the altitude curve grew
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    with pytest.raises(ValueError, match="needs a display"):
        ThermalSoaringEnv(render_mode="human")
    with pytest.raises(ValueError, match="render_mode must be"):
        ThermalSoaringEnv(render_mode="ansi")


def _two_hundred_seconds() -> Scenario:
    scenario = load_suite("general")["two-thermals-weak-then-strong"].scenario
    assert scenario.steps == 200
    return scenario


def _episode_length(env, action) -> tuple[int, bool, bool, object]:
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, info = env.step(action)
        steps += 1
        if terminated or truncated:
            return steps, terminated, truncated, info["end_reason"]


def test_registered_env_and_vector_env_fly_the_scenarios_horizon_not_100_steps():
    """A 200 s scenario flies 200 steps and truncates with end_reason "horizon", through gym.make too."""
    scenario = _two_hundred_seconds()
    level = command_to_action(np.zeros(2))  # pitch 0, wings level: reaches the second thermal, lasts 200 s
    env = gym.make(soarbench.ENV_ID, scenario=scenario, fidelity="pointmass")
    assert _episode_length(env, level) == (200, False, True, "horizon")
    check_env(env.unwrapped, skip_render_check=True)
    # an explicit max_episode_steps still cuts shorter (gymnasium's TimeLimit)
    short = gym.make(soarbench.ENV_ID, scenario=scenario, fidelity="pointmass", max_episode_steps=50)
    assert _episode_length(short, level)[:3] == (50, False, True)

    for cut, length in ((None, 200), (50, 50)):
        extra = {} if cut is None else {"max_episode_steps": cut}
        envs = gym.make_vec(soarbench.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                            scenario=scenario, fidelity="pointmass", **extra)
        envs.reset(seed=0)
        for step in range(1, length + 1):
            _, _, terminated, truncated, infos = envs.step(np.stack([level, level]))
            assert not terminated.any() and truncated.all() == (step == length)
        assert list(infos["end_reason"]) == ["horizon", "horizon"]


def _vector_info_at(infos: dict, i: int) -> dict:
    """Glider i's info out of a vector info (every mask True), as the single env gives it."""
    single = {}
    for key, value in infos.items():
        if key.startswith("_"):
            assert value.dtype == bool and value.all(), key
            continue
        assert f"_{key}" in infos, key
        single[key] = _vector_info_at(value, i) if isinstance(value, dict) else value[i]
    return single


def _assert_same_info(vector: dict, single: dict) -> None:
    assert set(vector) == set(single)
    for key, expected in single.items():
        if isinstance(expected, dict):
            _assert_same_info(vector[key], expected)
        elif key == "end_reason":
            assert vector[key] == expected
        else:
            np.testing.assert_allclose(np.asarray(vector[key], dtype=float), np.asarray(expected, dtype=float),
                                       rtol=0, atol=1e-10, err_msg=key)


def _key_tree(infos: dict) -> dict:
    return {key: _key_tree(value) if isinstance(value, dict) else None for key, value in infos.items()}


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_vector_env_infos_carry_the_single_envs_keys_and_values(fidelity):
    """The vector env's reset and step infos hold every key and value of the single envs', per env."""
    training = training_scenario()  # no seeded air: an autoreset's new seed flies the same episode
    scenario = Scenario("short", air=training.air, start=training.start, horizon=4.0)
    actions = np.random.default_rng(3).uniform(-1, 1, (6, 2))  # 4 steps to the horizon, the autoreset, 1 more
    seeds = [7, 8]
    expected = []
    for seed in seeds:
        env = ThermalSoaringEnv(scenario=scenario, fidelity=fidelity)
        log = [env.reset(seed=seed)[1]]
        for k, action in enumerate(actions):
            log.append(env.reset()[1] if k == 4 else env.step(action)[-1])
        expected.append(log)

    def infos_of(mode):
        envs = gym.make_vec(soarbench.ENV_ID, num_envs=2, vectorization_mode=mode, scenario=scenario,
                            fidelity=fidelity)
        return [envs.reset(seed=seeds)[1]] + [envs.step(np.stack([a, a]))[-1] for a in actions]

    got = infos_of("vector_entry_point")
    assert got[4]["end_reason"].tolist() == ["horizon", "horizon"] and got[5]["end_reason"].tolist() == [None, None]
    for step, infos in enumerate(got):
        for i in range(2):
            _assert_same_info(_vector_info_at(infos, i), expected[i][step])
    # the keys and masks SyncVectorEnv builds from the single envs' infos (gymnasium's convention)
    assert [_key_tree(infos) for infos in got] == [_key_tree(infos) for infos in infos_of("sync")]

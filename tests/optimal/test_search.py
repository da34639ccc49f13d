"""The global searches (soarbench.optimal.search) and the attack on shipped references (soarbench.optimal.attack), on
short flights.

A 20 s bell-thermal flight keeps every search to a few hundred 20-step flights (about a second of CPU).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from soarbench.flight import Flight
from soarbench.model.airframe import MODEL_VERSION
from soarbench.model.plant import make_plant
from soarbench.optimal.interface import fly_commands
from soarbench.optimal.references import INTERFACE, ReplayCommands, reference_version
from soarbench.optimal.search import ramp_commands, search
from soarbench.optimal.shipped import write_entries
from soarbench.suites import load_suite

ROOT = Path(__file__).resolve().parents[2]

SUITE = """
[suite]
name = "attack-test"
description = "a short flight beside a round thermal, for the search tests"

[[scenario]]
name = "bell-short"
x = -30.0
y = -30.0
horizon = 20.0

[[scenario.air]]
kind = "bell_thermal"
w_max = 5.0
radius = 50.0
"""


@pytest.fixture(scope="module")
def suite_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("attack") / "suite.toml"
    path.write_text(SUITE)
    return path


@pytest.fixture(scope="module")
def scenario(suite_file):
    return load_suite(suite_file).entries[0].scenario


def replayed_energy(scenario, commands: np.ndarray) -> float:
    """The energy gain of ``commands`` replayed as the harness replays a reference (ReplayCommands on a Flight)."""
    flight, controller = Flight(scenario), ReplayCommands([tuple(c) for c in commands.T])
    controller.reset(scenario, 0)
    observation = first = flight.reset()
    while not observation.done:
        observation = flight.step(controller.act(observation))
    assert observation.end_reason == "horizon"
    return observation.energy - first.energy


@pytest.mark.parametrize("family", ["segments", "orbit", "ramps"])
def test_searched_best_flies_again_to_its_energy(scenario, family):
    result = search(scenario, family, 240, seed=0, segments=4, population=20)
    assert result.commands.shape == (2, scenario.steps)
    assert result.survived
    assert 0 < result.flights <= 241  # the budget, and the confirming flight of the polished commands
    gain, inside, _ = fly_commands(make_plant("sixdof", scenario.air, scenario.airframe), scenario, result.commands)
    assert inside
    assert abs(gain - result.energy_gain_J_per_kg) <= 1e-9
    assert abs(replayed_energy(scenario, result.commands) - result.energy_gain_J_per_kg) <= 1e-9
    # the search found more than the trivial flight: the wings-level glide
    still, _, _ = fly_commands(make_plant("sixdof", scenario.air, scenario.airframe), scenario,
                               np.zeros((2, scenario.steps)))
    assert result.energy_gain_J_per_kg > still


def test_ramps_interpolate_between_their_knots():
    # 3 knots over 5 steps: pitch 0, 0.1, -0.1 at steps 0, 2, 4; roll 0.2, 0.2, 0.4
    commands = ramp_commands(np.array([[0.0], [0.1], [-0.1], [0.2], [0.2], [0.4]]), 3, 5)
    assert commands.shape == (1, 2, 5)
    assert np.allclose(commands[0, 0], [0.0, 0.05, 0.1, 0.0, -0.1])
    assert np.allclose(commands[0, 1], [0.2, 0.2, 0.2, 0.3, 0.4])


def test_unpolished_search_spends_its_budget_on_differential_evolution(scenario):
    result = search(scenario, "segments", 200, seed=0, segments=4, population=20, polish=False)
    assert [stage for stage, _, _ in result.stages] == ["differential-evolution"]
    assert result.settings["polish"] == "none" and result.settings["de_flights"] == 200
    gain, inside, _ = fly_commands(make_plant("sixdof", scenario.air, scenario.airframe), scenario, result.commands)
    assert inside and abs(gain - result.energy_gain_J_per_kg) <= 1e-9


def test_same_seed_same_search(scenario):
    first, again, other = (search(scenario, "segments", 200, seed=s, segments=4, population=20) for s in (3, 3, 4))
    assert first.energy_gain_J_per_kg == again.energy_gain_J_per_kg
    assert np.array_equal(first.commands, again.commands)
    assert first.flights == again.flights and first.stages == again.stages
    assert not np.array_equal(first.commands, other.commands)  # the seed is used


def planted_file(path: Path, scenario) -> float:
    """A shipped-format file whose interface reference of ``scenario`` is the wings-level glide (a weak one)."""
    commands = np.zeros((2, scenario.steps))
    gain, inside, _ = fly_commands(make_plant("sixdof", scenario.air, scenario.airframe), scenario, commands)
    assert inside
    entry = {"reference": INTERFACE, "scenario_digest": scenario.digest(), "scenario_name": scenario.name,
             "seed": None, "fidelity": "sixdof", "reference_version": reference_version(INTERFACE),
             "model_version": MODEL_VERSION, "optimal_version": "test", "status": "ok", "how": "planted: wings level",
             "ipopt_iterations": 0, "starts_tried": 0, "starts_converged": 0, "energy_gain_J_per_kg": gain,
             "nlp_energy_gain_J_per_kg": None, "commands": commands.T.tolist()}
    write_entries(path, [entry])
    return gain


def attack_command(*options: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "soarbench.optimal.attack", *options], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


def test_attack_beats_a_planted_weak_reference(tmp_path, suite_file, scenario):
    shipped = planted_file(tmp_path / "references.json", scenario)
    out = tmp_path / "attack.json"
    done = attack_command("--suite", str(suite_file), "--shipped", str(tmp_path / "references.json"),
                          "--budget", "200", "--segments", "4", "--population", "20", "--seed", "0",
                          "--out", str(out))
    assert done.returncode == 0, done.stderr
    table = done.stdout.splitlines()
    assert len(table) == 3  # header, one line for the one reference, the summary
    assert "bell-short" in table[1] and "BEATEN" in table[1]
    assert table[2].startswith("1 of 1 references beaten")
    data = json.loads(out.read_text())
    assert {o["family"] for o in data["outcomes"]} == {"segments", "orbit", "ramps"}
    for outcome in data["outcomes"]:
        assert outcome["shipped"] == shipped and outcome["beats"] and outcome["found"] > shipped
        commands = np.array(outcome["search"]["commands"]).T
        gain, inside, _ = fly_commands(make_plant("sixdof", scenario.air, scenario.airframe), scenario, commands)
        assert inside and abs(gain - outcome["found"]) <= 1e-9


def test_attack_refuses_a_tampered_reference(tmp_path, suite_file, scenario):
    planted_file(tmp_path / "references.json", scenario)
    data = json.loads((tmp_path / "references.json").read_text())
    data["entries"][0]["energy_gain_J_per_kg"] += 1.0  # no longer what its commands fly to
    (tmp_path / "references.json").write_text(json.dumps(data))
    done = attack_command("--suite", str(suite_file), "--shipped", str(tmp_path / "references.json"),
                          "--budget", "200")
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and "refused" in done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.parametrize(("options", "names"), [
    (["--suite", "paper-t4", "--budget", "0"], "--budget"),
    (["--suite", "paper-t4", "--budget", "many"], "--budget"),
    (["--suite", "paper-t4", "--max-seeds", "0"], "--max-seeds"),
    (["--suite", "paper-t4", "--seed", "-1"], "--seed"),
    (["--suite", "paper-t4", "--families", "spiral"], "--families"),
    (["--suite", "paper-t4", "--seeds", "0,x"], "--seeds"),
    (["--suite", "no-such-suite"], "no-such-suite"),
    (["--suite", "paper-t4", "--scenario", "t4-wmax-99"], "t4-wmax-99"),
    (["--budget", "10"], "--suite"),
])
def test_bad_option_is_one_line_and_exit_2(options, names):
    done = attack_command(*options)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert names in lines[0] and "Traceback" not in done.stderr
    assert done.stdout == ""


def test_too_small_a_budget_is_one_line_and_exit_2(tmp_path, suite_file, scenario):
    planted_file(tmp_path / "references.json", scenario)
    done = attack_command("--suite", str(suite_file), "--shipped", str(tmp_path / "references.json"), "--budget", "10")
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "budget must be at least" in lines[0] and "Traceback" not in done.stderr
    assert done.stdout == ""


def test_no_matching_reference_says_why(tmp_path, suite_file, scenario):
    planted_file(tmp_path / "references.json", scenario)
    data = json.loads((tmp_path / "references.json").read_text())
    data["entries"][0]["reference_version"] = "000000000000"  # solved by another version of the reference
    (tmp_path / "references.json").write_text(json.dumps(data))
    done = attack_command("--suite", str(suite_file), "--shipped", str(tmp_path / "references.json"))
    assert done.returncode == 0, done.stderr
    assert "no shipped interface reference" in done.stdout and "1 entry of these scenarios" in done.stdout


def test_a_search_flies_fast_lanes_without_turbulence_and_exact_ones_through_it(scenario):
    # fast lanes (libmvec) are within a few ulp a sub-step: in smooth air a flight's energy stays within the
    # fast tolerance of its replay; turbulence is chaotic, so there the batch must be native_step's bits
    import dataclasses

    from soarbench.atmosphere import Air, DrydenTurbulence
    from soarbench.optimal.search import CONFIRM_TOLERANCE, FAST_CONFIRM_TOLERANCE, BatchFlyer

    turbulent = dataclasses.replace(scenario, air=Air((*scenario.air.components, DrydenTurbulence(seed=3))))
    smooth, rough = BatchFlyer(scenario), BatchFlyer(turbulent)
    assert (smooth.fast, smooth.confirm_tolerance) == (True, FAST_CONFIRM_TOLERANCE)
    assert (rough.fast, rough.confirm_tolerance) == (False, CONFIRM_TOLERANCE)
    commands = np.random.default_rng(0).uniform([[-0.15], [-0.7]], [[0.15], [0.7]], (2, scenario.steps))
    for flyer in (smooth, rough):
        batch = flyer.fly(lambda k, states, readings, flyer=flyer: np.tile(commands[:, k:k + 1], (1, 3)), 3)
        gain, inside, _ = fly_commands(flyer.plant, flyer.scenario, commands)
        assert inside and batch.survived.all()
        difference = np.abs(batch.raw - gain)
        assert difference.max() <= flyer.confirm_tolerance
        if not flyer.fast:
            assert difference.max() == 0.0  # bit for bit

"""The tracking guess: the 6-DOF glider flying a point-mass path through the (theta, phi) interface.

It is the start from which ``soarbench optimal --improve`` re-solves an interface reference that lies
below its own airframe reference (through turbulence the interface reference is only the best flight
IPOPT visited). These tests fly paper-t2's shipped airframe optimum, a 100 s climb in one thermal.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from soarbench.atmosphere import Air, BellThermal
from soarbench.model.airframe import GRAVITY
from soarbench.model.plant import Fidelity, make_plant
from soarbench.optimal.airframe import flown_path, resimulate_controls, tracked_by_sixdof
from soarbench.optimal.guesses import TRACKING_GAINS, point_mass_path, tracking_guess
from soarbench.optimal.references import AIRFRAME, INTERFACE, plan, shipped_key
from soarbench.optimal.shipped import load_entries
from soarbench.scenarios import Scenario, StartState
from soarbench.suites import load_suite


@pytest.fixture(scope="module")
def paper_path():
    """paper-t2's first start, its shipped airframe controls (alpha, bank per 0.5 s) and their path."""
    scenario = load_suite("paper-t2").scenarios[0]
    (task,) = plan([("paper-t2", scenario, [0])], [AIRFRAME])
    entry = load_entries().get(shipped_key(task))
    assert entry is not None, "no shipped airframe reference of this model and reference version: run make paper"
    controls = np.asarray(entry["controls"], dtype=float).T
    interval = float(entry["control_interval_s"])
    return scenario, controls, interval, flown_path(scenario, controls, interval), entry["energy_gain_J_per_kg"]


def test_the_path_is_the_shipped_flight(paper_path):
    scenario, controls, interval, path, shipped = paper_path
    assert path.shape == (6, controls.shape[1] + 1) and controls.shape[1] * interval == scenario.horizon
    energy = GRAVITY * path[2] + path[3] ** 2 / 2  # g h + V^2 / 2 (J/kg)
    assert energy[-1] - energy[0] == pytest.approx(shipped, abs=1e-6)


def test_the_6dof_follows_the_airframe_optimum_and_climbs_with_it(paper_path):
    scenario, controls, interval, path, shipped = paper_path
    plant = make_plant(Fidelity.SIXDOF, scenario.air, scenario.airframe)
    guess = tracking_guess(plant, scenario, path, controls, interval)
    assert guess is not None and guess.feasible
    assert guess.label.startswith("tracking-") and guess.commands.shape == (2, scenario.steps)
    # measured: 5464.7 of the path's 6431.7 J/kg; the autopilot's lags cost a tighter circle
    assert 0.75 * shipped <= guess.energy_gain < shipped
    per_second = int(round(1.0 / interval))
    distance = np.hypot(guess.states[plant.index("x")] - path[0, ::per_second],
                        guess.states[plant.index("y")] - path[1, ::per_second])
    assert distance.mean() <= 25.0 and distance.max() <= 50.0  # measured: 18.6 and 39.1 m (the orbit's r: 9.6 m)
    # the best of the pursuits: no gain pair flown alone gains more
    alone = [tracking_guess(plant, scenario, path, controls, interval, (gains,)) for gains in TRACKING_GAINS]
    assert len(alone) > 1 and guess.energy_gain == max(g.energy_gain for g in alone if g is not None)


def test_the_interface_optimum_seen_as_the_point_mass_keeps_its_energy_and_flies_near_it():
    scenario = load_suite("paper-t2").scenarios[0]
    (task,) = plan([("paper-t2", scenario, [0])], [INTERFACE])
    entry = load_entries().get(shipped_key(task))
    assert entry is not None, "no shipped interface reference of this model and reference version: run make paper"
    plant = make_plant(Fidelity.SIXDOF, scenario.air, scenario.airframe)
    path, controls = point_mass_path(plant, scenario, np.asarray(entry["commands"], dtype=float).T, 0.5)
    assert path.shape == (6, 201) and controls.shape == (2, 200)
    energy = GRAVITY * path[2] + path[3] ** 2 / 2  # the 6-DOF's own energy at its nodes
    assert energy[-1] - energy[0] == pytest.approx(entry["energy_gain_J_per_kg"], abs=1e-6)
    # gamma is air-relative: the climb is dh/dt = V sin(gamma) + the updraft, to the interpolation's error
    climb = np.gradient(path[2], 0.5)
    updraft = np.array([scenario.air.wind_at((x, y, h), t)[2]
                        for x, y, h, t in zip(path[0], path[1], path[2], np.arange(201) * 0.5, strict=True)])
    assert np.median(np.abs(climb - path[3] * np.sin(path[4]) - updraft)) < 0.1  # m/s (measured: 0.045)
    # flown open loop by the point mass, those controls stay within the limits and gain within 2 %
    # (measured: 6377.1 of 6429.7 J/kg)
    gain, inside, _ = resimulate_controls(scenario, controls, 0.5)
    assert inside and gain == pytest.approx(entry["energy_gain_J_per_kg"], rel=0.02)


def test_no_guess_when_no_pursuit_stays_within_the_limits():
    # 0.2 m above the floor, far from a negligible thermal: every 8 s flight ends below 20 m
    low = Scenario("low", air=Air((BellThermal(w_max=0.01, radius=30.0, x=2000.0),)),
                   start=StartState(x=0.0, y=0.0, h=20.2), horizon=8.0)
    controls = np.tile([[math.radians(4.0)], [0.0]], (1, 16))  # a wings-level glide, 0.5 s controls
    path = flown_path(low, controls, 0.5)
    plant = make_plant(Fidelity.SIXDOF, low.air, low.airframe)
    assert tracking_guess(plant, low, path, controls, 0.5) is None


@pytest.mark.slow
def test_a_turbulent_interface_entry_below_its_own_airframe_path_flown_is_named_when_exported():
    """`soarbench optimal export` checks every turbulent interface entry against the 6-DOF flying its
    airframe
    entry's path (the rival --improve tries; ~5 s each, so here one pair). The pair: paper-t6 seed 0's shipped
    interface entry, and as its airframe entry that flight seen as the point mass (the path a converged
    airframe solve from it would start on) with a gain above it. As shipped the tracked path gains no more than
    the entry; with the entry lowered below that flight, the check names it."""
    from soarbench.optimal.interface import fly_commands
    from soarbench.optimal.shipped import below_tracked_airframe

    scenario = load_suite("paper-t6").scenarios[0]
    scenarios = {scenario.digest(): scenario}
    (task,) = plan([("paper-t6", scenario, [0])], [INTERFACE])
    rival = load_entries().get(shipped_key(task))
    assert rival is not None and rival["status"] == "ok", "no shipped paper-t6 seed 0 interface entry: run make paper"
    flight = scenario.with_seed(0)
    plant = make_plant(Fidelity.SIXDOF, flight.air, flight.airframe)
    _, controls = point_mass_path(plant, flight, np.asarray(rival["commands"], dtype=float).T, 0.5)
    airframe = {**rival, "reference": AIRFRAME, "controls": controls.T.tolist(), "control_interval_s": 0.5,
                "energy_gain_J_per_kg": rival["energy_gain_J_per_kg"] + 100.0}
    guess = tracked_by_sixdof(flight, controls, 0.5)
    assert guess is not None, "no pursuit of the path stays within the limits"
    flown, inside, _ = fly_commands(plant, flight, guess.commands)
    assert inside and flown == pytest.approx(guess.energy_gain, abs=1e-9)
    # as shipped: the pursuit of its own flight's path gains no more than the entry (it lags the path)
    assert flown <= rival["energy_gain_J_per_kg"] + 1e-3
    assert below_tracked_airframe([airframe, rival], scenarios) == []
    low = flown - 1.0
    (line,) = below_tracked_airframe([airframe, {**rival, "energy_gain_J_per_kg": low}], scenarios)
    assert line.startswith(f"{INTERFACE} of {rival['scenario_name']} seed {rival['seed']}")
    assert f"gains {flown:.1f} J/kg, above the entry's {low:.1f}" in line

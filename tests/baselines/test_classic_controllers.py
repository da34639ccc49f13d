"""The classic baselines (pilot-centring, ardusoar) flown through the harness as registered plug-ins.

On the paper's training flight (round thermal w_max = 8 m/s, R = 50 m; start (-50, -50) m, heading
north; 100 s) both must finish the horizon and gain energy. Measured on model v2 (J/kg, 6-DOF /
3-DOF): pilot-centring 5072 / 4928, ardusoar 4784 / 5218 (4977 / 5245 with the true updraft);
wings level loses 381 / 347; the constant pair tuned on this flight gains 2411 (6-DOF); TD3 ~6400.
The asserted floor, 3000 J/kg, is about half the gain of a centred glider: a climb of ~3 m/s on
average, which no controller reaches without centring the thermal (the best constant attitude
stays below it).

Both controllers are left/right symmetric (the turn direction comes from tau's sign), so on a
scenario and its mirror image they must gain the same energy and fly mirrored tracks; the plant and
the scenario mirror exactly, so the tolerance is round-off (measured difference <= 1e-11 J/kg).
"""

import math

import numpy as np
import pytest

from soarbench.atmosphere import Air
from soarbench.baselines.ardusoar import ArduSoarEKF
from soarbench.baselines.centring_rule import PilotCentring, level_polar
from soarbench.controllers import available_controllers, make_controller
from soarbench.env import training_scenario
from soarbench.harness.records import Status
from soarbench.harness.runner import EpisodeTask, run_episode
from soarbench.scenarios import Scenario, StartState

CONTROLLERS = ("pilot-centring", "ardusoar")
MIN_GAIN = 3000.0  # J/kg, see the module docstring


def fly(name, scenario, fidelity, seed=0):
    return run_episode(EpisodeTask("test", scenario, name, seed=seed, fidelity=fidelity))


def test_registered_as_plugins():
    registered = available_controllers()
    assert registered["pilot-centring"] == "soarbench.baselines.centring_rule:PilotCentring"
    assert registered["ardusoar"] == "soarbench.baselines.ardusoar:ArduSoarEKF"
    for name, cls in (("pilot-centring", PilotCentring), ("ardusoar", ArduSoarEKF)):
        controller = make_controller(name)
        assert isinstance(controller, cls) and controller.name == name and controller.version == "1"
        assert not getattr(controller, "privileged", False)  # the vario, GPS and attitude only


@pytest.mark.parametrize("fidelity", ["sixdof", "pointmass"])
@pytest.mark.parametrize("name", CONTROLLERS)
def test_training_flight_gains_energy_and_mirrors(name, fidelity):
    scenario = training_scenario()
    record = fly(name, scenario, fidelity)
    assert record.status == Status.OK and record.end_reason == "horizon", record.message
    assert record.metrics["energy_gain_J_per_kg"] > MIN_GAIN
    assert record.metrics["captured"] == 1.0  # ends circling inside the thermal, climbing

    mirrored = fly(name, scenario.mirrored(), fidelity)
    assert mirrored.status == Status.OK
    assert mirrored.metrics["energy_gain_J_per_kg"] == pytest.approx(record.metrics["energy_gain_J_per_kg"],
                                                                     abs=1e-3)
    np.testing.assert_allclose(mirrored.trajectory["y"], -np.asarray(record.trajectory["y"]), atol=1e-6)
    roll, roll_mirrored = (np.asarray(r.trajectory["roll_cmd"][1:]) for r in (record, mirrored))
    np.testing.assert_allclose(roll_mirrored, -roll, atol=1e-9)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_same_seed_same_trajectory(name):
    first, second = (fly(name, training_scenario(), "pointmass", seed=3) for _ in range(2))
    assert first.trajectory.keys() == second.trajectory.keys()
    for column, values in first.trajectory.items():
        other = np.asarray(second.trajectory[column])
        assert np.array_equal(np.asarray(values), other, equal_nan=True), column


def test_pilot_finds_the_thermal_behind_it():
    # from (50, 50) heading north the glider flies away from the core; it turns back as the lift fades
    # (model v2: 2926 J/kg; it turns at the first falling reading, which already reads -0.04 m/s)
    scenario = Scenario("behind", air=training_scenario().air, start=StartState(x=50.0, y=50.0))
    record = fly("pilot-centring", scenario, "pointmass")
    assert record.status == Status.OK and record.metrics["energy_gain_J_per_kg"] > 1000.0


def test_ardusoar_estimate_ends_on_the_core():
    controller = ArduSoarEKF()
    record = run_episode(EpisodeTask("test", training_scenario(), "ardusoar", 0, fidelity="pointmass"),
                         controller=controller)
    assert record.status == Status.OK
    final = controller.history[-1]
    assert final["thermal"] == 1.0
    assert math.hypot(final["xc"], final["yc"]) < 5.0  # the true centre is the origin
    assert math.hypot(final["wind_x"], final["wind_y"]) < 0.2  # still air


def test_ardusoar_updraft_option_flies():
    controller = ArduSoarEKF(measurement="updraft")
    record = run_episode(EpisodeTask("test", training_scenario(), "ardusoar", 0, fidelity="pointmass"),
                         controller=controller)
    assert record.status == Status.OK and record.metrics["energy_gain_J_per_kg"] > MIN_GAIN


class _HoldAndRecord:
    name, version = "hold", "1"

    def __init__(self, pitch, roll):
        self.command, self.seen = (pitch, roll), []

    def reset(self, scenario, seed):
        self.seen.clear()

    def act(self, observation):
        self.seen.append(observation)
        return self.command


@pytest.mark.parametrize("fidelity, tolerance", [("pointmass", 0.005), ("sixdof", 0.04)])
@pytest.mark.parametrize("roll_deg", [0.0, 30.0, 40.0])
def test_vario_netto_reads_zero_in_still_air(fidelity, tolerance, roll_deg):
    """The TE vario corrected by the same-C_L turn sink of soarbench's polar reads the still air as
    0 (model v2, measured: <= 0.002 m/s 3-DOF, <= 0.021 m/s 6-DOF at 40 deg).

    Each bank is held at the pitch of the controllers' own steady turn, at their target speed
    (``AirspeedHold.target_speed``: 8.07, 8.68, 9.22 m/s). A fixed -2 deg in every bank would fly
    slower than the stall margin at 40 deg, and the point mass, rolled in at the 8 m/s start
    (below the 8.39 m/s stall speed of that bank), would stay in the full-up-elevator stall, where no
    steady-glide polar gives the sink."""
    from soarbench.baselines.centring_rule import AirspeedHold

    bank = math.radians(roll_deg)
    airspeed_hold = AirspeedHold(level_polar())
    pitch = airspeed_hold.polar.turn_pitch(airspeed_hold.target_speed(bank), bank)
    hold = _HoldAndRecord(pitch, bank)
    scenario = Scenario("still", air=Air(), start=StartState(x=0.0, y=0.0, h=300.0))
    record = run_episode(EpisodeTask("test", scenario, "hold", 0, fidelity=fidelity), controller=hold)
    assert record.status == Status.OK
    controller = ArduSoarEKF()
    controller.reset(scenario, 0)
    nettos = []
    for observation in hold.seen:
        reading = controller.netto(observation)
        if reading is not None and observation.time >= 20.0:  # past the entry transient
            nettos.append(reading[0])
        controller.previous = observation
    assert np.max(np.abs(nettos)) < tolerance


def test_safe_bank_keeps_the_stall_margin():
    from soarbench.baselines.centring_rule import AirspeedHold

    hold = AirspeedHold(level_polar())
    stall = level_polar().stall_speed
    assert hold.safe_bank(math.radians(45.0), 1.05 * stall) == 0.0  # below the margin: wings level
    # speeds between the level margin (1.1 V_s) and that of 45 deg (1.31 V_s), and beyond it
    for airspeed in stall * np.array([1.12, 1.2, 1.3, 1.4]):
        bank = hold.safe_bank(math.radians(45.0), airspeed)
        assert 0.0 < bank <= math.radians(45.0)
        assert airspeed >= 1.1 * stall / math.sqrt(math.cos(bank)) - 1e-9
        assert hold.safe_bank(-math.radians(45.0), airspeed) == -bank  # symmetric
    # 10 m/s carries the full 45 deg (model v2: 1.1 V_s / sqrt(cos 45 deg) = 9.60 m/s)
    assert hold.safe_bank(math.radians(45.0), 10.0) == pytest.approx(math.radians(45.0))


@pytest.mark.parametrize("bank_deg", [0.0, 20.0, 30.0, 45.0])
def test_target_speed_is_minimum_sink_within_the_stall_margin(bank_deg):
    from soarbench.baselines.centring_rule import AirspeedHold

    polar = level_polar()
    hold = AirspeedHold(polar)
    bank = math.radians(bank_deg)
    target = hold.target_speed(bank)
    # never slower than the bank's minimum-sink speed, nor closer to its stall than the margin
    assert target >= polar.turn_speed(bank) - 1e-12
    assert target >= hold.stall_margin * polar.stall_speed / math.sqrt(math.cos(bank)) - 1e-12
    # and no faster than the larger of the two: at the target the safe bank is the bank itself
    assert target == pytest.approx(max(polar.turn_speed(bank),
                                       hold.stall_margin * polar.stall_speed / math.sqrt(math.cos(bank))))
    assert hold.safe_bank(bank, target * (1 + 1e-9)) == pytest.approx(bank)
    # the level target lies inside the swept polar, so the controllers read real sinks there
    assert polar.airspeed[0] <= target * math.sqrt(math.cos(bank)) <= polar.airspeed[-1]

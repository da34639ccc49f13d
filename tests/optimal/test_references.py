"""The optimal-control references: honest numbers (re-simulation, mesh refinement, multi-start), ordering
of the ceilings, the steady-circling climb, failure records, and their place in the results store.

The NLPs are compiled once per air structure and horizon (cached on disk), so the first run of this
module pays their compilation: SHORT's 30 s interface NLP and the 8 s one that the MPC and the infeasible
flight share (~80 s of CPU each), and SHORT's airframe NLPs on the 0.5 and 0.25 s grids (~70 s together).
Every other flight here reuses one of them.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from soarbench.atmosphere import Air, BellThermal, DrydenTurbulence
from soarbench.harness.records import Status
from soarbench.harness.runner import EpisodeTask, run_episode
from soarbench.harness.store import ResultStore
from soarbench.model.plant import READING_NAMES, Fidelity, make_plant
from soarbench.optimal.airframe import airframe_optimal
from soarbench.optimal.circling import steady_circling
from soarbench.optimal.interface import fly_commands, interface_optimal, resimulate
from soarbench.optimal.references import (
    AIRFRAME,
    CIRCLING,
    INTERFACE,
    ReplayCommands,
    plan,
    run_references,
    shipped_key,
)
from soarbench.scenarios import Scenario, StartState
from soarbench.suites import load_suite

# A short round-thermal flight: 30 s from 40 m off the centre of a 4 m/s, R = 50 m bell thermal.
SHORT = Scenario("short-round", air=Air((BellThermal(w_max=4.0, radius=50.0),)),
                 start=StartState(x=-40.0, y=-10.0, h=100.0), horizon=30.0)
# The same air structure, but no way to stay above 20 m for 8 s: 0.2 m above the floor in a negligible
# thermal far away. Even at the minimum sink (0.34 m/s) the glide loses 27 J/kg in 8 s, while the 0.2 m
# and slowing from 8 to 5 m/s give 21.5 J/kg. 8 s is the MPC's window, so both solve one compiled NLP
# (IPOPT detects the infeasibility in 79 iterations, ~12 s).
INFEASIBLE = Scenario("infeasible", air=Air((BellThermal(w_max=0.01, radius=30.0, x=2000.0),)),
                      start=StartState(x=0.0, y=0.0, h=20.2), horizon=8.0)


@pytest.fixture(scope="module")
def short_interface():
    return interface_optimal(SHORT, starts=2)


@pytest.fixture(scope="module")
def short_airframe():
    return airframe_optimal(SHORT, starts=2)


@pytest.fixture(scope="module")
def paper_airframe():
    """The point-mass optimum of paper-t2's first start, as shipped (this solver's, model and reference
    versions in its key), flown again from its controls: solving it here took ~85 s of a cold cache."""
    from soarbench.optimal.shipped import load_entries, result_of

    scenario = load_suite("paper-t2").scenarios[0]
    (task,) = plan([("paper-t2", scenario, [0])], [AIRFRAME])
    entry = load_entries().get(shipped_key(task))
    assert entry is not None, "no shipped airframe reference of this model and reference version: run make paper"
    return scenario, result_of(entry, scenario)


@pytest.mark.xdist_group("short-references")
def test_an_ipopt_start_stopped_at_its_cap_gives_its_best_flown_iterate():
    """Three iterations from one simple flight: IPOPT stops short of a KKT point, and the start's result is
    the best flight among its iterates, at least the start's own flight, labelled as an iterate and flown
    again to its energy by the harness. 8 s of SHORT: the 8-node NLP of this air structure is compiled for
    the MPC's window already (an 8 s flight converges in ~17 iterations, so 3 stop short)."""
    short = dataclasses.replace(SHORT, horizon=8.0)
    result = interface_optimal(short, starts=1, max_iter=3)
    assert result.ok and result.ipopt_status == "Maximum_Iterations_Exceeded", result.starts
    [start] = result.starts
    assert result.energy_gain_J_per_kg >= start.guess_energy_gain - 1e-6
    assert any(n.startswith("best flown iterate") and "not a KKT point" in n for n in result.notes)
    record = run_episode(EpisodeTask("t", short, INTERFACE, 0, "sixdof", 60.0),
                         controller=ReplayCommands(result.commands))
    assert record.metrics["energy_gain_J_per_kg"] == pytest.approx(result.energy_gain_J_per_kg, rel=1e-7)


@pytest.mark.xdist_group("short-references")
def test_interface_reference_resimulates_to_the_nlp_value(short_interface):
    result = short_interface
    assert result.ok, result.starts
    assert result.relative_discrepancy <= 0.005
    # both turn directions were tried
    assert {next(part for part in s.label.split("-") if part in ("R", "L")) for s in result.starts} == {"R", "L"}
    # the reported energy is the plant's own: replaying the commands gives it again
    plant = make_plant(Fidelity.SIXDOF, SHORT.air, SHORT.airframe)
    _, readings = resimulate(plant, SHORT, np.array(result.commands).T)
    energy = readings[READING_NAMES.index("energy")]
    assert energy[-1] - energy[0] == pytest.approx(result.energy_gain_J_per_kg, abs=1e-9)
    record = run_episode(EpisodeTask("t", SHORT, INTERFACE, 0, "sixdof", 60.0),
                         controller=ReplayCommands(result.commands))
    assert record.status == Status.OK
    # the same commands through the environment: equal up to floating-point evaluation order (~1e-8 relative)
    assert record.metrics["energy_gain_J_per_kg"] == pytest.approx(result.energy_gain_J_per_kg, rel=1e-7)


@pytest.mark.xdist_group("short-references")
@pytest.mark.parametrize("controller", ["wings-level", "fixed-attitude", "fixed-attitude-tuned", "pilot-centring",
                                        "ardusoar", "td3", "optimised-td3"])
def test_interface_reference_is_above_the_controllers(short_interface, controller):
    record = run_episode(EpisodeTask("t", SHORT, controller, 0, "sixdof", 5.0))
    assert record.status in (Status.OK, Status.TERMINATED), record.message
    assert record.metrics["energy_gain_J_per_kg"] <= short_interface.energy_gain_J_per_kg


@pytest.mark.xdist_group("short-references")
def test_airframe_reference_is_within_1_percent_of_the_interface_ceiling(short_interface, short_airframe):
    # The 3-DOF point mass is a reduction of the 6-DOF, not a strict relaxation: on model v2, whose
    # best glide sits at the edge of the stall, the 6-DOF's pitch dynamics (CL_q, alpha overshooting
    # its trim) gain slightly more in this 30 s climb: airframe 879.7 against interface 884.6 J/kg
    # (-0.56 %; the same with 6 starts and both grids). On v1 the airframe reference was above. The
    # airframe ceiling is therefore reported as a near-ceiling of the point mass, not as a bound on
    # the 6-DOF (docs/reproduction.md).
    assert short_airframe.ok, short_airframe.notes
    assert short_airframe.energy_gain_J_per_kg >= 0.99 * short_interface.energy_gain_J_per_kg


@pytest.mark.xdist_group("short-references")
def test_airframe_mesh_refinement_and_resimulation(short_airframe):
    result = short_airframe
    assert result.ok, result.notes
    assert result.relative_discrepancy <= 0.005  # re-simulated with 8x finer RK4 sub-steps
    values = [float(v.split("->")[1].split()[0]) for v in result.notes[-1].split(": ", 1)[1].split(", ")]
    assert len(values) >= 2 and abs(values[-1] - values[-2]) <= 0.005 * abs(values[-1])
    assert result.energy_gain_J_per_kg == pytest.approx(values[-1], rel=0.005)
    assert result.control_interval_s == 0.25  # the refined grid's controls


def test_long_horizon_climb_of_the_point_mass_optimum_meets_the_steady_circling_limit(paper_airframe):
    scenario, result = paper_airframe
    circling = steady_circling(scenario.air.components[0], altitude=scenario.start.h)
    t, h = result.trajectory.array("t"), result.trajectory.array("h")
    # centred from 50 s on; the last 20 s trade height for speed (the horizon's end game), so measure 50-80 s
    i, j = np.searchsorted(t, 50.0), np.searchsorted(t, 80.0)
    climb = (h[j] - h[i]) / (t[j] - t[i])
    assert climb >= 0.97 * circling.climb_rate
    assert climb <= circling.climb_rate * 1.01  # and a steady circle is the best sustained climb


def test_steady_circling_trade_off():
    weak, strong = (steady_circling(BellThermal(w_max=w, radius=50.0)) for w in (2.0, 8.0))
    # the classic result: in a stronger core it pays to circle tighter, at a steeper bank
    assert strong.bank >= weak.bank and strong.radius <= weak.radius
    for result in (weak, strong):
        assert result.climb_rate == pytest.approx(result.updraft - result.sink_rate, abs=1e-9)
        assert result.sink_rate > 0.337  # min sink of the straight glide: a turn always sinks faster


@pytest.mark.xdist_group("window-nlp")  # with the MPC's test: one compiled NLP of 8 nodes
def test_infeasible_scenario_stores_a_failure_not_a_number(tmp_path):
    with ResultStore(tmp_path / "r.sqlite") as store:
        summary = run_references([("bad", INFEASIBLE, [0])], store, [INTERFACE], starts=1)
        # the airframe reference over 30 s: the grid of SHORT's airframe NLP, compiled once for both
        longer = dataclasses.replace(INFEASIBLE, name="infeasible-30s", horizon=30.0)
        airframe = run_references([("bad", longer, [0])], store, [AIRFRAME], starts=1)
        records = store.records()
    assert summary.failures == airframe.failures == 1 and len(records) == 2
    for record in records:
        assert record.status == Status.SOLVER_FAILURE
        assert "IPOPT" in record.message
        assert "energy_gain_J_per_kg" not in record.metrics


def test_plan_solves_a_deterministic_flight_once_and_turbulence_per_seed():
    turbulent = Scenario("gusts", air=Air((DrydenTurbulence(intensity="moderate"),)))
    tasks = plan([("a", SHORT, [0, 1, 2]), ("b", SHORT, [0]), ("c", turbulent, [0, 1])], [INTERFACE])
    calm = [t for t in tasks if t.scenario == SHORT]
    assert len(calm) == 1
    assert {t[:2] for t in calm[0].targets} == {("a", 0), ("a", 1), ("a", 2), ("b", 0)}
    assert not plan([("c", turbulent, [0])], [CIRCLING])  # no thermal: no steady-circling climb
    gusty = sorted((t for t in tasks if t.scenario == turbulent), key=lambda t: t.air_seed)
    assert [t.air_seed for t in gusty] == [0, 1]
    assert [t.targets for t in gusty] == [(("c", 0, "gusts"),), (("c", 1, "gusts"),)]


def test_references_are_stored_cached_and_copied_across_suites(tmp_path):
    with ResultStore(tmp_path / "r.sqlite") as store:
        first = run_references([("a", SHORT, [0])], store, [CIRCLING])
        renamed = dataclasses.replace(SHORT, name="same-flight-other-name")
        again = run_references([("a", SHORT, [0]), ("b", renamed, [0])], store, [CIRCLING])
        records = store.records()
    # steady circling is computed, not counted as a solved (interface or airframe) NLP
    assert (first.computed, first.solved, again.computed, again.skipped, again.copied) == (1, 0, 0, 0, 1)
    assert sorted((r.suite, r.scenario_name) for r in records) == [("a", SHORT.name), ("b", renamed.name)]
    assert all(r.privileged and r.controller == CIRCLING for r in records)
    assert records[0].metrics == records[1].metrics


def test_two_runs_on_one_store_never_solve_the_same_reference(tmp_path):
    """Each solve is leased before it starts: one that another live run holds is left to it, one whose run died
    is taken over."""
    import subprocess
    import sys

    other = dataclasses.replace(SHORT, name="short-round-other", air=Air((BellThermal(w_max=3.0, radius=50.0),)))
    entries = [("a", SHORT, [0]), ("a", other, [0])]
    path = tmp_path / "r.sqlite"
    ResultStore(path).close()
    # another run, alive, holding the lease on SHORT's solve
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time\n"
        "from soarbench.harness.store import ResultStore\n"
        "from soarbench.optimal.references import CIRCLING, plan\n"
        "from tests.optimal.test_references import SHORT\n"
        f"store = ResultStore({str(path)!r})\n"
        "(task,) = plan([('a', SHORT, [0])], [CIRCLING])\n"
        "print(len(store.claim(task.keys())), flush=True)\n"
        "time.sleep(120)\n")], stdout=subprocess.PIPE, text=True, cwd=Path(__file__).resolve().parents[2])
    try:
        assert holder.stdout.readline().strip() == "1"
        with ResultStore(path) as store:
            first = run_references(entries, store, [CIRCLING])
            assert [r.scenario_name for r in store.records()] == [other.name]
            assert [key.scenario_digest for key in store.leases()] == [SHORT.digest()]  # its own given back
    finally:
        holder.kill()
        holder.wait()
    with ResultStore(path) as store:  # the holder died: its lease is stale, taken over
        again = run_references(entries, store, [CIRCLING])
        names = sorted(r.scenario_name for r in store.records())
        assert not store.leases()
    assert (first.computed, first.held) == (1, 1)
    assert (again.computed, again.held, again.skipped) == (1, 0, 1)
    assert names == sorted([SHORT.name, other.name])


# SHORT's first 8 s: the MPC's window. Its NLP and the reference's over this horizon are one compiled library
# (as INFEASIBLE's), so the MPC test compiles nothing the rest of the file does not.
SHORT_WINDOW = dataclasses.replace(SHORT, name="short-round-8s", horizon=8.0)


@pytest.mark.xdist_group("window-nlp")  # with INFEASIBLE's solve, of the same compiled NLP
def test_mpc_is_privileged_expensive_and_stays_below_the_interface_ceiling():
    from soarbench.controllers import everyday_controllers, is_privileged
    from soarbench.optimal.mpc import DEFAULT_HORIZON, ClairvoyantMPC

    assert "optimal-mpc" not in everyday_controllers() and "td3" in everyday_controllers()
    controller = ClairvoyantMPC()
    assert is_privileged(controller) and controller.horizon == DEFAULT_HORIZON == SHORT_WINDOW.steps
    ceiling = interface_optimal(SHORT_WINDOW, starts=2)
    assert ceiling.ok, ceiling.starts
    record = run_episode(EpisodeTask("t", SHORT_WINDOW, "optimal-mpc", 0, "sixdof"), controller=controller)
    assert record.status == Status.OK, record.message
    assert record.privileged
    # a strong local controller: it gains energy, and no more than the interface reference
    assert record.metrics["energy_gain_J_per_kg"] > 0
    assert record.metrics["energy_gain_J_per_kg"] <= ceiling.energy_gain_J_per_kg + 1e-6


def test_a_beaten_reference_is_re_solved_from_the_better_flight_and_replaced(tmp_path):
    from soarbench.optimal.references import improve_interface_references, reference_version

    # an (artificially) weak stored reference: the wings-level glide, and a better controller flight
    weak = run_episode(EpisodeTask("t", SHORT, INTERFACE, 0, "sixdof", 60.0),
                       controller=ReplayCommands([(0.0, 0.0)] * int(SHORT.horizon)))
    weak = dataclasses.replace(weak, controller_version=reference_version(INTERFACE))
    better = run_episode(EpisodeTask("t", SHORT, "pilot-centring", 0, "sixdof"))
    assert better.metrics["energy_gain_J_per_kg"] > weak.metrics["energy_gain_J_per_kg"]
    with ResultStore(tmp_path / "r.sqlite") as store:
        store.write([weak, better])
        tried = improve_interface_references(store)
        stored = [r for r in store.records() if r.controller == INTERFACE]
    assert len(tried) == 1 and tried[0].beaten_by == "pilot-centring"
    assert len(stored) == 1 and stored[0].key == weak.key  # replaced, not added
    assert stored[0].metrics["energy_gain_J_per_kg"] >= better.metrics["energy_gain_J_per_kg"]
    assert "re-solved from the flight of pilot-centring" in stored[0].message


def test_a_stored_solver_failure_is_re_solved_from_the_best_flight_and_replaced(tmp_path):
    from soarbench.optimal.references import improve_interface_references, reference_version

    # a reference that failed to converge, stored as a failure, and a controller flight of the scenario
    flown = run_episode(EpisodeTask("t", SHORT, INTERFACE, 0, "sixdof", 60.0),
                        controller=ReplayCommands([(0.0, 0.0)] * int(SHORT.horizon)))
    failed = dataclasses.replace(flown, controller_version=reference_version(INTERFACE),
                                 status=Status.SOLVER_FAILURE, end_reason=None, trajectory={},
                                 metrics={}, message="solver_failure (IPOPT: Maximum_Iterations_Exceeded)")
    better = run_episode(EpisodeTask("t", SHORT, "pilot-centring", 0, "sixdof"))
    with ResultStore(tmp_path / "r.sqlite") as store:
        store.write([failed, better])
        tried = improve_interface_references(store)
        stored = [r for r in store.records() if r.controller == INTERFACE]
    assert len(tried) == 1 and tried[0].before == -math.inf and tried[0].beaten_by == "pilot-centring"
    assert len(stored) == 1 and stored[0].key == failed.key and stored[0].status == Status.OK
    assert stored[0].metrics["energy_gain_J_per_kg"] >= better.metrics["energy_gain_J_per_kg"]


def test_a_stored_failure_is_re_solved_from_another_flight_s_optimum_flown_there(tmp_path):
    """No controller flew the failed flight, but another flight's stored optimum can: flown there, it
    is the start (wind-allen-drift is allen-moderate's flight in the air's frame)."""
    from soarbench.optimal.references import improve_interface_references, reference_version

    shifted = dataclasses.replace(SHORT, name="short-shifted", start=dataclasses.replace(SHORT.start, y=-5.0))
    # another flight's stored optimum (here pilot-centring's commands on SHORT, stored as its reference)
    centring = run_episode(EpisodeTask("t", SHORT, "pilot-centring", 0, "sixdof"))
    commands = list(zip(centring.trajectory["pitch_cmd"][1:], centring.trajectory["roll_cmd"][1:], strict=True))
    other = run_episode(EpisodeTask("t", SHORT, INTERFACE, 0, "sixdof", 60.0), controller=ReplayCommands(commands))
    other = dataclasses.replace(other, controller_version=reference_version(INTERFACE))
    flown = run_episode(EpisodeTask("t", shifted, INTERFACE, 0, "sixdof", 60.0),
                        controller=ReplayCommands([(0.0, 0.0)] * int(SHORT.horizon)))
    failed = dataclasses.replace(flown, controller_version=reference_version(INTERFACE),
                                 status=Status.SOLVER_FAILURE, end_reason=None, trajectory={},
                                 metrics={}, message="solver_failure (IPOPT: Maximum_Iterations_Exceeded)")
    with ResultStore(tmp_path / "r.sqlite") as store:
        store.write([other, failed])
        tried = improve_interface_references(store)
        stored = {r.scenario_name: r for r in store.records() if r.controller == INTERFACE}
    assert len(tried) == 1 and tried[0].beaten_by == f"the optimum of {SHORT.name}, flown here"
    assert tried[0].before == -math.inf and tried[0].after is not None
    assert stored["short-shifted"].status == Status.OK and stored["short-shifted"].key == failed.key
    assert stored["short-shifted"].metrics["energy_gain_J_per_kg"] >= tried[0].flight - 1e-6
    assert "the multi-start having stopped at IPOPT's cap" in stored["short-shifted"].message
    # SHORT's reference is left as it is: the shifted flight was a failure when the pass began, so it held
    # no optimum to fly there (a solved reference takes other flights' optima too: the next test)
    assert stored[SHORT.name].metrics["energy_gain_J_per_kg"] == other.metrics["energy_gain_J_per_kg"]


def test_a_solved_reference_is_re_solved_from_a_neighbour_s_better_optimum_flown_there(tmp_path):
    """A multi-start optimum is a local one: where a flight of the same air structure holds an optimum that
    flies higher here (paper-t4: w_max = 4's at w_max = 3, 1989.7 against 1973.6 J/kg), it is the start."""
    from soarbench.optimal.references import improve_interface_references, reference_version

    def stored(scenario: Scenario, commands) -> object:
        flown = run_episode(EpisodeTask("t", scenario, INTERFACE, 0, "sixdof", 60.0),
                            controller=ReplayCommands(commands))
        return dataclasses.replace(flown, controller_version=reference_version(INTERFACE))

    # the weak "optimum" of SHORT (the wings-level glide), and the neighbour's (pilot-centring's flight there)
    centring = run_episode(EpisodeTask("t", STRONGER, "pilot-centring", 0, "sixdof"))
    weak = stored(SHORT, [(0.0, 0.0)] * SHORT.steps)
    neighbour = stored(STRONGER, list(zip(centring.trajectory["pitch_cmd"][1:], centring.trajectory["roll_cmd"][1:],
                                          strict=True)))
    with ResultStore(tmp_path / "r.sqlite") as store:
        store.write([weak, neighbour])
        tried = improve_interface_references(store, flights={(SHORT.digest(), 0)})
        (raised,) = [r for r in store.records() if r.scenario_name == SHORT.name]
    (outcome,) = tried
    assert outcome.beaten_by == f"the optimum of {STRONGER.name}, flown here"
    assert weak.metrics["energy_gain_J_per_kg"] < outcome.flight <= raised.metrics["energy_gain_J_per_kg"] + 1e-6
    assert raised.key == weak.key and f"re-solved from the flight of the optimum of {STRONGER.name}" in raised.message


@pytest.mark.xdist_group("short-references")  # with the airframe solve it tracks
def test_a_reference_below_its_airframe_reference_is_re_solved_from_that_path_tracked(tmp_path, short_airframe):
    """No controller flew SHORT, but its airframe reference gains more than its (weak) interface reference:
    the 6-DOF flying the airframe's path is the start."""
    from soarbench.optimal.records import airframe_records
    from soarbench.optimal.references import improve_interface_references, reference_version

    weak = run_episode(EpisodeTask("t", SHORT, INTERFACE, 0, "sixdof", 60.0),
                       controller=ReplayCommands([(0.0, 0.0)] * int(SHORT.horizon)))
    weak = dataclasses.replace(weak, controller_version=reference_version(INTERFACE))
    (task,) = plan([("t", SHORT, [0])], [AIRFRAME])
    path = airframe_records(task, SHORT, short_airframe)
    with ResultStore(tmp_path / "r.sqlite") as store:
        store.write([weak, *path])
        tried = improve_interface_references(store)
        (stored,) = [r for r in store.records() if r.controller == INTERFACE]
    assert len(tried) == 1 and tried[0].beaten_by.startswith(f"{AIRFRAME} tracked by the 6-DOF (tracking-")
    assert weak.metrics["energy_gain_J_per_kg"] < tried[0].flight < short_airframe.energy_gain_J_per_kg
    assert stored.key == weak.key and stored.metrics["energy_gain_J_per_kg"] >= tried[0].flight
    assert f"re-solved from the flight of {AIRFRAME} tracked by the 6-DOF" in stored.message


@pytest.mark.xdist_group("short-references")  # with the interface and airframe solves of SHORT
def test_an_airframe_failure_is_re_solved_from_its_interface_reference_s_flight(tmp_path, short_interface,
                                                                                short_airframe):
    """A stored airframe failure is re-solved from its interface reference's flight seen as the point mass.
    On model 3 that re-solve of SHORT stops at IPOPT's 500-iteration cap (measured; paper-t6 seed 0's too),
    so the failure stays stored as it was, never replaced by an unconverged number, and the attempt is
    reported (after None). Where such a re-solve converges above the stored estimate it replaces it: the
    paper suite's --improve re-solved 12 airframe estimates that way (docs/references.md)."""
    from soarbench.optimal.records import _interface_records, airframe_records
    from soarbench.optimal.references import improve_airframe_references

    (interface_task,) = plan([("t", SHORT, [0])], [INTERFACE])
    (airframe_task,) = plan([("t", SHORT, [0])], [AIRFRAME])
    interface = _interface_records(interface_task, SHORT, short_interface)
    (solved,) = airframe_records(airframe_task, SHORT, short_airframe)
    failed = dataclasses.replace(solved, status=Status.SOLVER_FAILURE, end_reason=None, trajectory={},
                                 metrics={}, message="solver_failure (IPOPT: Maximum_Iterations_Exceeded)")
    with ResultStore(tmp_path / "r.sqlite") as store:
        store.write([*interface, failed])
        tried = improve_airframe_references(store)
        (stored,) = [r for r in store.records() if r.controller == AIRFRAME]
    assert len(tried) == 1 and tried[0].beaten_by == INTERFACE and tried[0].before == -math.inf
    assert tried[0].flight == short_interface.energy_gain_J_per_kg
    assert tried[0].after is None  # IPOPT's cap, from this start
    assert stored.key == failed.key and stored.status == Status.SOLVER_FAILURE and stored.message == failed.message


# A near neighbour, as a sweep's next thermal strength is. Measured (2026-12-21, starts=1): at w_max = 4.2
# SHORT's optimum, continued, wins in 5 iterations over the cold start; at 4.4 and 4.6 the cold start
# (pilot-centring-R) wins, and at 4.4 the two starts cost ~37 s against ~10 s here. Since 2026-12-24 (the
# selected TD3 agent, whose flight is a guess, is seed 3): SHORT 869.1 J/kg in 44 iterations, w_max = 4.2
# 926.6 from the warm start in 46.
STRONGER = dataclasses.replace(SHORT, name="short-round-4.2", air=Air((BellThermal(w_max=4.2, radius=50.0),)))


@pytest.fixture(scope="module")
def solved_family(tmp_path_factory):
    """SHORT, its mirror image and the same start in a stronger thermal, solved in one run (one cold
    start each; a warm start is one more)."""
    with ResultStore(tmp_path_factory.mktemp("family") / "r.sqlite") as store:
        summary = run_references([("m", SHORT, [0]), ("m", SHORT.mirrored(), [0]), ("w", STRONGER, [0])],
                                 store, [INTERFACE], starts=1, search_budget=200)
        records = {r.scenario_name: r for r in store.records(with_trajectories=True)}
    return summary, records


@pytest.mark.xdist_group("short-references")
def test_a_mirror_image_is_solved_from_its_partner_s_optimum_to_the_same_energy(solved_family):
    summary, records = solved_family
    assert summary.solved == 3 and summary.failures == 0
    first, second = records[SHORT.name], records[SHORT.mirrored().name]
    assert "mirror image" not in first.message and "the mirror image's optimum, mirrored" in second.message
    assert second.metrics["energy_gain_J_per_kg"] == pytest.approx(first.metrics["energy_gain_J_per_kg"], rel=1e-6)
    assert second.metrics["ipopt_iterations"] == 0 < first.metrics["ipopt_iterations"]  # flown, not solved again
    flown = np.array([second.trajectory["y"], first.trajectory["y"]])
    assert np.allclose(flown[0], -flown[1], atol=1e-6)  # the mirror image's flight, y -> -y


def test_an_interrupted_solve_stores_nothing_instead_of_a_solver_failure(tmp_path, monkeypatch):
    """A SIGTERM or Ctrl-C lands inside an NLP function evaluation, and IPOPT returns
    NonIpopt_Exception_Thrown: that says nothing about the problem, so it must not become a stored failure."""
    import soarbench.optimal.interface as interface

    class InterruptedSolver:  # what IPOPT returns when a signal lands in a function evaluation
        def __call__(self, **kwargs):
            return {"x": kwargs["x0"], "f": 0.0}

        def stats(self):
            return {"return_status": "NonIpopt_Exception_Thrown", "iter_count": 13}

    class InterruptedNLP:
        def __init__(self, nlp):
            self.nlp, self.solver = nlp, InterruptedSolver()

        def __getattr__(self, name):
            return getattr(self.nlp, name)

    real = interface.interface_nlp

    def interrupted(*args, **kwargs):
        return InterruptedNLP(real(*args, **kwargs))

    monkeypatch.setattr(interface, "interface_nlp", interrupted)
    with ResultStore(tmp_path / "r.sqlite") as store:
        with pytest.raises(Exception, match="NonIpopt_Exception_Thrown"):
            run_references([("t", SHORT, [0])], store, [INTERFACE], starts=1)
        assert not store.records()


def _guess(label: str, gain: float, feasible: bool = True, direction: int = 1):
    from soarbench.optimal.guesses import Guess

    return Guess(label, direction, np.zeros((2, 3)), np.zeros((14, 4)), np.array([0.0, 0.0, 0.0, gain]), feasible)


def test_cold_starts_alternate_turn_directions_in_the_order_given():
    from soarbench.optimal.guesses import pick_starts

    pool = [_guess("circling-R", 500.0), _guess("circling-L", 400.0, direction=-1), _guess("steep-R", 450.0),
            _guess("steep-L", 300.0, direction=-1)]
    assert [g.label for g in pick_starts(pool, 1)] == ["circling-R"]
    # the second start turns the other way even where a same-direction flight gains more
    assert [g.label for g in pick_starts(pool, 2)] == ["circling-R", "circling-L"]
    assert [g.label for g in pick_starts(pool, 4)] == ["circling-R", "circling-L", "steep-R", "steep-L"]


def test_each_interface_solve_starts_from_the_nearest_earlier_flight_of_the_same_structure():
    from soarbench.optimal.plan import solve_waves
    from soarbench.optimal.references import neighbour_distance, neighbours

    def bell(name: str, w_max: float, x: float = -40.0) -> Scenario:
        return dataclasses.replace(SHORT, name=name, air=Air((BellThermal(w_max=w_max, radius=50.0),)),
                                   start=dataclasses.replace(SHORT.start, x=x))

    two = Scenario("two", air=Air((BellThermal(w_max=4.0, radius=50.0), BellThermal(w_max=2.0, radius=50.0, x=300.0))),
                   start=SHORT.start, horizon=30.0)
    flights = [bell("w4", 4.0), bell("w8", 8.0), two, bell("w4.5", 4.5), bell("w4-far", 4.0, x=-300.0)]
    tasks = plan([("s", f, [0]) for f in flights], [INTERFACE, CIRCLING])
    nearest = {t.scenario.name: n.scenario.name for t in tasks for k, n in neighbours(tasks).items() if k == id(t)}
    assert nearest == {"w8": "w4", "w4.5": "w4", "w4-far": "w4"}  # "two": another air structure, no neighbour
    assert neighbour_distance(flights[0], flights[2]) is None
    assert neighbour_distance(flights[0], flights[3]) == pytest.approx(0.5 / 4.5)  # w_max 4 vs 4.5, relative
    waves = [[t.scenario.name for t in wave if t.reference == INTERFACE]
             for wave in solve_waves(tasks, neighbours(tasks))]
    assert waves == [["w4", "two"], ["w8", "w4.5", "w4-far"]]
    # a flight already stored is no wave's dependency: its neighbours start at once
    later = [t for t in tasks if t.scenario.name != "w4"]
    assert [len(wave) for wave in solve_waves(later, neighbours(tasks))] == [len(later)]
    # through turbulence each seed is its own problem (it starts from its mean air's optimum): no
    # neighbour, so all seeds are solved in one wave
    gusty = dataclasses.replace(flights[0], name="gusty", air=Air((*flights[0].air.components,
                                                                  DrydenTurbulence(intensity="light"))))
    seeds = plan([("s", gusty, [0, 1, 2])], [INTERFACE])
    assert neighbours(seeds) == {} and neighbour_distance(gusty.with_seed(1), gusty.with_seed(0)) is None
    assert [len(wave) for wave in solve_waves(seeds, neighbours(seeds))] == [3]


@pytest.mark.xdist_group("short-references")
def test_a_neighbour_s_optimum_warm_starts_the_next_solve_and_the_record_says_so(solved_family):
    summary, records = solved_family
    first, second = records[SHORT.name], records[STRONGER.name]
    assert "warm start" not in first.message
    assert f"warm start: the optimum of {SHORT.name}" in second.message
    assert "beside 1 simple flight, the best from " in second.message
    # the global search's best, the warm start, and the one cold start of a run of one start
    assert second.metrics["starts_tried"] == 3
    assert second.status == "ok" and second.metrics["ipopt_iterations"] > 0
    # the same start position in a stronger thermal: the continued optimum gains more
    assert second.metrics["energy_gain_J_per_kg"] > first.metrics["energy_gain_J_per_kg"]


def test_mean_air_takes_out_the_turbulence_and_nothing_else():
    """Through gusts, a reference starts from the optimum of the same flight in its mean air."""
    from soarbench.atmosphere import MeanWind
    from soarbench.optimal.guesses import mean_air
    from soarbench.optimal.interface import is_clairvoyant

    gusty = dataclasses.replace(SHORT, air=Air((*SHORT.air.components, MeanWind(north=2.0),
                                                DrydenTurbulence(intensity="light", seed=4))))
    calm = mean_air(gusty)
    assert calm.air.components == (*SHORT.air.components, MeanWind(north=2.0))
    assert (calm.start, calm.horizon, calm.airframe, calm.min_altitude) == (
        gusty.start, gusty.horizon, gusty.airframe, gusty.min_altitude)
    assert not is_clairvoyant(calm) and is_clairvoyant(gusty)
    assert mean_air(SHORT).air == SHORT.air
    # every seed's mean air is one flight, so its optimum is solved once for all the seeds
    assert mean_air(gusty.with_seed(3)).digest() == mean_air(gusty.with_seed(0)).digest()


def test_improving_is_limited_to_the_flights_asked_for(tmp_path):
    from soarbench.optimal.references import improve_interface_references, reference_version

    # a beaten reference, but the command asked for another scenario's (soarbench optimal --suite ...)
    weak = run_episode(EpisodeTask("t", SHORT, INTERFACE, 0, "sixdof", 60.0),
                       controller=ReplayCommands([(0.0, 0.0)] * int(SHORT.horizon)))
    weak = dataclasses.replace(weak, controller_version=reference_version(INTERFACE))
    better = run_episode(EpisodeTask("t", SHORT, "pilot-centring", 0, "sixdof"))
    with ResultStore(tmp_path / "r.sqlite") as store:
        store.write([weak, better])
        assert improve_interface_references(store, flights={("0123456789abcdef", 0), (SHORT.digest(), 1)}) == []
        stored = [r for r in store.records() if r.controller == INTERFACE]
    assert len(stored) == 1 and stored[0].message == weak.message  # untouched
    assert stored[0].metrics["energy_gain_J_per_kg"] == weak.metrics["energy_gain_J_per_kg"]


@pytest.mark.xdist_group("short-references")  # SHORT's compiled interface NLP
def test_global_search_is_the_first_start_and_the_reference_is_at_least_its_flight():
    from soarbench.optimal.references import solve_interface

    result, _ = solve_interface(SHORT, 0, search_budget=400)
    assert result.ok
    assert [s.label for s in result.starts] == ["search-orbit"]  # the best search's flight, polished by IPOPT
    found = next(n for n in result.notes if n.startswith("global search"))
    assert "orbit (thermal 0)" in found and "segments" in found  # each run's best is stored as evidence
    assert result.energy_gain_J_per_kg >= result.starts[0].guess_energy_gain
    gain, inside, _ = fly_commands(make_plant("sixdof", SHORT.air, SHORT.airframe), SHORT,
                                   np.array(result.commands).T)
    assert inside and gain == result.energy_gain_J_per_kg


def test_where_ipopt_ends_below_the_search_the_search_flight_is_the_reference(monkeypatch):
    import soarbench.optimal.solve as solve

    def failed(flight, starts, openmp=False):  # every start ends without a flight
        return _failure(flight)

    monkeypatch.setattr(solve, "interface_optimal", failed)
    flight = dataclasses.replace(SHORT, horizon=10.0)
    result, _ = solve.solve_interface(flight, 0, search_budget=200)
    assert result.ok and result.ipopt_status.startswith("search flight")
    assert any(n.startswith("global search") for n in result.notes)
    gain, inside, _ = fly_commands(make_plant("sixdof", flight.air, flight.airframe), flight,
                                   np.array(result.commands).T)
    assert inside and gain == result.energy_gain_J_per_kg > 0  # the search climbs in the thermal


def test_through_turbulence_starts_0_polishes_the_search_flight_alone(monkeypatch):
    """--starts 0 means the search's flight alone, through turbulence too: no mean-air optimum beside it
    (solved once per scenario, minutes); with starts 1 it comes first among the rest."""
    import soarbench.optimal.solve as solve

    gusty = dataclasses.replace(SHORT, horizon=10.0, air=Air((*SHORT.air.components, DrydenTurbulence(seed=1))))
    asked, calm = [], []

    def starts_of(flight, starts, openmp=False):
        asked.append([g.label for g in starts])
        return _failure(flight)

    def mean_air(flight, starts=2, openmp=False):
        calm.append(flight.name)
        return np.zeros((2, int(flight.horizon)))

    monkeypatch.setattr(solve, "interface_optimal", starts_of)
    monkeypatch.setattr(solve, "mean_air_optimum", mean_air)
    solve.solve_interface(gusty, 0, search_budget=100)
    [searched] = asked[-1]
    assert searched.startswith("search-") and calm == []
    solve.solve_interface(gusty, 1, search_budget=100)
    assert asked[-1] == [searched, "mean-air-optimum"] and calm == [gusty.name]


def _failure(flight):
    from soarbench.optimal.result import ReferenceResult

    return ReferenceResult(kind="interface", scenario_name=flight.name, scenario_digest=flight.digest(),
                           status="solver_failure", ipopt_status="Maximum_Iterations_Exceeded",
                           energy_gain_J_per_kg=None, nlp_energy_gain=None, discrepancy=None, commands=(),
                           command_names=("pitch_cmd", "roll_cmd"), control_interval_s=1.0, trajectory=None,
                           solve_time_s=0.0, iterations=0, starts=(), clairvoyant=False, model_version="test")


def test_starts_0_gives_the_airframe_reference_one_start(monkeypatch):
    import soarbench.optimal.airframe as airframe
    from soarbench.optimal.plan import ReferenceTask
    from soarbench.optimal.records import airframe_records

    asked = []

    def solver(flight, starts, openmp=False):
        asked.append(starts)
        raise KeyboardInterrupt  # stop before any NLP is built

    monkeypatch.setattr(airframe, "airframe_optimal", solver)
    task = ReferenceTask(SHORT, AIRFRAME, 0, (("s", 0, SHORT.name),), starts=0)
    with pytest.raises(KeyboardInterrupt):
        airframe_records(task, SHORT)
    assert asked == [1]  # the airframe NLP has no global search to polish: one simple flight


def test_a_controller_that_flies_nothing_is_no_start(monkeypatch):
    import soarbench.harness.runner as runner
    from soarbench.optimal.guesses import controller_guess

    def crashed(task, **_):
        record = run_episode(EpisodeTask("guess", dataclasses.replace(SHORT, horizon=2.0), "wings-level", 0,
                                         "sixdof", 60.0))
        return dataclasses.replace(record, status=Status.CONTROLLER_ERROR, trajectory={}, message="it broke")

    monkeypatch.setattr(runner, "run_episode", crashed)
    assert controller_guess(make_plant("sixdof", SHORT.air, SHORT.airframe), SHORT, "pilot-centring") is None

"""Optimal-reference speed: solve time and IPOPT iterations per reference on paper-t2, in one run.

Run: ``.venv/bin/python benchmarks/optimal_speed.py [--scenarios N] [--quick] [--out FILE.json]``.
Every figure printed goes, with the machine (``_machine.py``), to ``benchmarks/results/optimal_speed.json``.
The full run takes several minutes (more with a cold compile cache); ``--quick`` solves only the interface
reference as ``soarbench optimal`` does, the steady-circling limit and the shipped reference's re-flight.

For each of the first N paper-t2 scenarios (default 1) it solves, in this order:

* interface-optimal as ``soarbench optimal`` does (two starts from simulated flights, both turn
  directions), against a single start from the wings-level glide (no informed guess), and the same
  two starts with the shooting nodes evaluated in parallel (OpenMP threads in the compiled NLP);
* airframe-optimal as ``soarbench optimal`` does (two starts on the 0.5 s grid, then the 0.25 s grid
  warm-started from the coarse solution's primal and dual values), against a single cold start on the
  0.25 s grid, and the same with the nodes evaluated in parallel (OpenMP);
* the steady-circling limit;
* what ``soarbench optimal`` does instead of solving where it can (issue 11): the mirror image of a
  solved scenario, whose optimum is the partner's mirrored and flown
  (:func:`soarbench.optimal.references.mirror_result`),
  against solving the mirror image from scratch; and a shipped reference taken from the package's file after
  its commands re-fly to its energy (:func:`soarbench.optimal.shipped.result_of`), against solving it;
* with ``--airframe``: only the airframe reference, serial against OpenMP nodes, three rounds;
* with ``--warm``: paper-t4 w_max = 7 solved from two cold starts, against the warm start from
  w_max = 8's shipped optimum (:mod:`soarbench.optimal.references`, "Warm starts");
* with ``--dryden``: paper-t6 seed 0's interface NLP, built with its winds called
  (:func:`soarbench.model.plant.realisation_step`, as ``soarbench optimal`` builds it) against the
  step written out (the former build), each timed over the same few IPOPT iterations from the same
  start: build time and seconds per iteration. The written-out build compiles at -O0 and needs ~11 GB.

The NLP functions are compiled to C once per air structure and horizon and cached on disk; the first
ever run therefore also pays the compilation, reported separately ("compile + first solve").
Targets on the 2-core machine (issue 4): interface <= 60 s, airframe <= 10 s per scenario.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import Recording  # noqa: E402

from soarbench.model.plant import Fidelity, make_plant
from soarbench.optimal.airframe import airframe_optimal
from soarbench.optimal.circling import steady_circling
from soarbench.optimal.guesses import circling_guess
from soarbench.optimal.interface import interface_optimal
from soarbench.optimal.references import INTERFACE, mirror_result, plan, shipped_key
from soarbench.optimal.shipped import load_entries, result_of
from soarbench.suites import load_suite


def timed(function, *args, **kwargs):
    started = time.perf_counter()
    result = function(*args, **kwargs)
    return result, time.perf_counter() - started


FIGURES: dict = {}  # scope (scenario or part) -> label -> figures; what the JSON holds
_SCOPE = ["run"]


def record(label: str, value) -> None:
    """Keep one figure (a number, or a dict of them) under the current scope for the JSON."""
    FIGURES.setdefault(_SCOPE[0], {})[label] = value


def describe(label: str, result, wall: float) -> str:
    solve = sum(s.solve_time_s for s in result.starts)
    iterations = "+".join(str(s.iterations) for s in result.starts)
    record(label, {"status": result.status, "energy_gain_J_per_kg": result.energy_gain_J_per_kg,
                   "ipopt_s": solve, "iterations": iterations, "wall_s": wall})
    energy = "-" if result.energy_gain_J_per_kg is None else f"{result.energy_gain_J_per_kg:8.1f}"
    return (f"  {label:<34} {result.status:<16} dE {energy:>8} J/kg  IPOPT {solve:6.1f} s"
            f" (iterations {iterations}), wall {wall:6.1f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scenarios", type=int, default=1)
    parser.add_argument("--warm", action="store_true",
                        help="also time the warm start from the nearest solved scenario (paper-t4 w_max 7 from 8)")
    parser.add_argument("--dryden", action="store_true",
                        help="only time paper-t6's interface NLP per iteration, winds called against written out")
    parser.add_argument("--airframe", action="store_true",
                        help="only time the airframe reference, serial against OpenMP nodes, three rounds")
    parser.add_argument("--quick", action="store_true",
                        help="only the interface reference, the steady-circling limit and the shipped re-flight")
    parser.add_argument("--out", default=None, help="JSON file (default benchmarks/results/optimal_speed.json)")
    args = parser.parse_args()
    with Recording("optimal_speed", quick=args.quick, out=args.out) as recording:
        _measure(args)
        recording.figures = FIGURES
    recording.save()


def _measure(args: argparse.Namespace) -> None:
    if args.airframe:
        for scenario in load_suite("paper-t2").scenarios[: args.scenarios]:
            print(f"{scenario.name} (horizon {scenario.horizon:g} s)")
            airframe_parallel(scenario, rounds=3)
        return
    if args.dryden:
        _SCOPE[0] = "dryden"
        dryden_iterations()
        return
    for scenario in load_suite("paper-t2").scenarios[: args.scenarios]:
        print(f"{scenario.name} (horizon {scenario.horizon:g} s)")
        _SCOPE[0] = scenario.name
        # compile (cached) with a first call of each NLP, so the comparisons below time solving only
        _, compile_interface = timed(interface_optimal, scenario, 1, max_iter=1)
        _, compile_airframe = (None, float("nan")) if args.quick else \
            timed(airframe_optimal, scenario, 1, max_iter=1)
        print(f"  compile + first solve: interface {compile_interface:.1f} s, airframe {compile_airframe:.1f} s")
        record("compile and first solve, interface s", compile_interface)
        if not args.quick:
            record("compile and first solve, airframe s", compile_airframe)

        reference, wall_solve = timed(interface_optimal, scenario, 2)
        print(describe("interface, 2 informed starts", reference, wall_solve))
        circle, wall = timed(steady_circling, scenario.air.components[0], altitude=scenario.start.h)
        print(f"  steady circling: climb {circle.climb_rate:.3f} m/s, wall {wall:.2f} s")
        record("steady circling", {"climb_rate_m_per_s": circle.climb_rate, "wall_s": wall})
        (task,) = plan([("paper-t2", scenario, [0])], [INTERFACE])
        entry = load_entries().get(shipped_key(task))
        if entry is None:
            print("  no shipped reference of this scenario (optimal/data/references.json): make paper")
        else:
            shipped, wall_shipped = timed(result_of, entry, scenario)
            print(f"  shipped reference re-flown and checked: {shipped.energy_gain_J_per_kg:.1f} J/kg in"
                  f" {wall_shipped:.3f} s; solved: {wall_solve:.1f} s; ratio {wall_shipped / wall_solve:.5f}")
            record("shipped reference re-flown", {"energy_gain_J_per_kg": shipped.energy_gain_J_per_kg,
                                                  "wall_s": wall_shipped, "over_solve": wall_shipped / wall_solve})
        if args.quick:
            continue
        result, wall = reference, wall_solve
        plant = make_plant(Fidelity.SIXDOF, scenario.air, scenario.airframe)
        result_one, wall_one = timed(interface_optimal, scenario, [circling_guess(plant, scenario, 0.0)])
        print(describe("interface, 1 start (wings level)", result_one, wall_one))
        print(f"  ratio interface wall time, default / single start: {wall / wall_one:.2f}")
        record("interface default over single start", wall / wall_one)
        interface_optimal(scenario, 1, max_iter=1, openmp=True)  # compile the OpenMP build (cached)
        result_omp, wall_omp = timed(interface_optimal, scenario, 2, openmp=True)
        print(describe("interface, 2 starts, OpenMP nodes", result_omp, wall_omp))
        print(f"  ratio interface wall time, OpenMP / default: {wall_omp / wall:.2f}")
        record("interface OpenMP over default", wall_omp / wall)

        result, wall = timed(airframe_optimal, scenario, 2)
        print(describe("airframe, 2 starts + warm refinement", result, wall))
        result_cold, wall_cold = timed(airframe_optimal, scenario, 1, grids=(0.25,))
        print(describe("airframe, 1 cold start at 0.25 s", result_cold, wall_cold))
        print(f"  ratio airframe wall time, default / cold single start: {wall / wall_cold:.2f}")
        record("airframe default over cold single start", wall / wall_cold)
        airframe_parallel(scenario)

        mirror = scenario.mirrored()
        flown, wall_mirror = timed(mirror_result, mirror, np.array(reference.commands).T,
                                   reference.energy_gain_J_per_kg)
        mirror_solved, wall_mirror_solve = timed(interface_optimal, mirror, 2)
        print(f"  mirror image flown from the partner's optimum: {flown.energy_gain_J_per_kg:.1f} J/kg in"
              f" {wall_mirror:.3f} s; solved from scratch: {mirror_solved.energy_gain_J_per_kg:.1f} J/kg in"
              f" {wall_mirror_solve:.1f} s; ratio {wall_mirror / wall_mirror_solve:.4f}")
        record("mirror image", {"flown_J_per_kg": flown.energy_gain_J_per_kg, "flown_wall_s": wall_mirror,
                                "solved_J_per_kg": mirror_solved.energy_gain_J_per_kg,
                                "solved_wall_s": wall_mirror_solve})
    if args.warm:
        _SCOPE[0] = "warm start"
        warm_start()


def airframe_parallel(scenario, rounds: int = 1) -> None:
    """The airframe reference as ``soarbench optimal`` solves it, serial against OpenMP nodes, alternating."""
    for openmp in (False, True):  # compile both builds of both grids (cached)
        airframe_optimal(scenario, 2, openmp=openmp)
    for _ in range(rounds):
        serial, wall_serial = timed(airframe_optimal, scenario, 2)
        parallel, wall_parallel = timed(airframe_optimal, scenario, 2, openmp=True)
        print(describe("airframe, 2 starts + refinement", serial, wall_serial))
        print(describe("airframe, the same, OpenMP nodes", parallel, wall_parallel))
        same = "the same energy to the bit" if serial.energy_gain_J_per_kg == parallel.energy_gain_J_per_kg else \
            f"energies differ by {parallel.energy_gain_J_per_kg - serial.energy_gain_J_per_kg:+.3g} J/kg"
        print(f"  ratio airframe wall time, OpenMP / serial: {wall_parallel / wall_serial:.2f} ({same})")
        record("airframe OpenMP over serial", wall_parallel / wall_serial)


def warm_start() -> None:
    """paper-t4 w_max = 7: two cold starts against the warm start from w_max = 8's shipped optimum.

    ``soarbench optimal`` flies both (a warm start is one start more:
    :func:`soarbench.optimal.references.solve_interface`),
    so its solve costs their sum and gains the better of the two; the warm start alone is timed here to
    show what it would save where it is enough."""
    from soarbench.optimal.solve import flown_guess

    suite = {s.name: s for s in load_suite("paper-t4").scenarios}
    source, target = suite["t4-wmax-8"], suite["t4-wmax-7"]
    (task,) = plan([("paper-t4", source, [0])], [INTERFACE])
    entry = load_entries().get(shipped_key(task))
    if entry is None:
        print("no shipped reference of t4-wmax-8 (optimal/data/references.json): make paper")
        return
    optimum = result_of(entry, source)
    print(f"{target.name}, warm start from {source.name}'s shipped optimum ({optimum.energy_gain_J_per_kg:.1f} J/kg)")
    cold, wall_cold = timed(interface_optimal, target, 2)
    print(describe("interface, 2 cold starts", cold, wall_cold))
    guess = flown_guess(target, np.array(optimum.commands, dtype=float).T, f"warm-{source.name}")
    warm, wall_warm = timed(interface_optimal, target, [guess])
    print(describe("interface, the warm start alone", warm, wall_warm))
    print(f"  ratio interface wall time, warm alone / cold: {wall_warm / wall_cold:.2f}; soarbench optimal flies"
          f" both ({wall_warm + wall_cold:.1f} s) and keeps the better")


def dryden_iterations(iterations: int = 5) -> None:
    """paper-t6 seed 0: build time and s per IPOPT iteration, the winds called against written out."""
    from soarbench.optimal import interface
    from soarbench.optimal.guesses import candidate_guesses, start_state

    scenario = load_suite("paper-t6").scenarios[0].with_seed(0)
    plant = make_plant(Fidelity.SIXDOF, scenario.air, scenario.airframe)
    guess = candidate_guesses(plant, scenario)[0]
    parameters = np.concatenate([start_state(plant, scenario), scenario.air.parameter_vector()])
    print(f"{scenario.name} seed 0: {iterations} IPOPT iterations from {guess.label}")
    per_iteration = {}
    for label, realisation in (("winds called", scenario.air), ("written out", None)):
        nlp, build = timed(interface.interface_nlp, plant, scenario.steps, "exact", False, iterations, (), realisation)
        _, wall = timed(nlp.solver, x0=nlp.pack(guess.states, guess.commands), p=parameters, **nlp.bounds(scenario))
        count = max(1, int(nlp.solver.stats().get("iter_count", 0)))
        per_iteration[label] = wall / count
        print(f"  {label:<13} build (generate + compile, cached) {build:7.1f} s;"
              f" {count} iterations in {wall:6.1f} s: {wall / count:6.2f} s per iteration")
    record("s per iteration", per_iteration)
    print(f"  ratio s per iteration, winds called / written out: "
          f"{per_iteration['winds called'] / per_iteration['written out']:.3f}")


if __name__ == "__main__":
    main()

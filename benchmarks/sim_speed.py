"""Simulator speed: single-env step time, batched simulated seconds per wall second, and ratios.

Baseline, measured in the same run: a plain per-glider Python loop calling the same ``Plant.step``
Function one glider at a time through CasADi's virtual machine (no compilation, no batching) — the
speed a user gets from the physics without soarbench's compiled, mapped Functions.

Run: ``.venv/bin/python benchmarks/sim_speed.py [--quick] [--out FILE.json] [--numba-site DIR]``. Targets
(issue 2, 2-core machine): batched point mass >= 500,000 sim s/s, batched 6-DOF >= 20,000 sim s/s, single
6-DOF env step <= 1 ms; issue 32: in the bell thermal at N >= 512, point mass >= 200,000 and 6-DOF
>= 60,000 sim s per CPU s. ``--quick`` (a few minutes) flies batches of 1, 64 and 512 for 5 holds; the full
run 1, 16, 64, 256, 512, 1024, 4096 for 20 holds.

Batched steps, timed in turns within each size (so that a busy machine slows them alike): the scalar
batch (``Plant.native_step`` mapped over the gliders, threaded: what ``Plant.batch_step`` was before
issue 32), the vectorised step (:mod:`soarbench.model.vectorised`: one SIMD lane per glider) in its two
kinds, exact (the scalar libm lane by lane: ``native_step``'s bits, ``Plant.batch_step``'s default) and
fast (libmvec: within 1e-12 per sub-step, ``Plant.batch_step(n, fast=True)``), and, for the point mass in
the bell thermal, a numba reference of the same equations (``benchmarks/numba_plant.py``, checked
against the plant before it is timed). ``Plant.batch_step``'s own figure is whichever it uses. Issue 32's
targets are the fast kind's. numba is no dependency of soarbench: ``--numba-site``
appends the site-packages of a throwaway environment that has it (the same Python) to ``sys.path``.

Also measured: the vector environment's step per glider at N = 64 against the single env's step (N = 1):
what the single step's Python costs. Every figure and the machine (``_machine.py``) go to
``benchmarks/results/sim_speed.json``, with the vector step's largest relative difference per RK4 sub-step
from the scalar sub-step (to max(|value|, 1e-2), over scattered states). Ratios to the numba reference
are printed and stored where numba could be imported (the JSON says why not where it could not); there is
no libm-priced bound yet, and the JSON says so.

The cost of a call itself (``call_overhead``): CPU microseconds per call of the fast lanes at N = 40 (a
search's batch), 64 and 512 in the bell thermal, four ways, taken in turns: the Function on numpy arrays
(each converted to a CasADi ``DM`` and the result back, as ``Plant.batch_step(n, fast=True)`` is called),
``Plant.batch_step(n, fast=True, buffered=True)`` on the same arrays (``vectorised.Buffered``: copied into
a function buffer's arrays and out), the compiled work alone (the same Function through a buffer whose
arrays hold the inputs already: CasADi's map and the externals, nothing copied) and the buffered call's
copies alone (in and out, no compiled call). The overhead is a way's time less the compiled work's.
``--call-overhead`` measures only this and writes it into the existing JSON (its own machine record beside
it), leaving the other figures as they are.

Two airs, flown in the same run so that their ratio holds on a busy machine: the paper's round thermal
(the targets' case) and paper-t6's moderate Dryden turbulence, whose model v2 field varies in space
(centre and wing tips evaluate different Fourier modes: the cost of the rolling gust).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import Recording  # noqa: E402

from soarbench.atmosphere import Air, BellThermal, DrydenTurbulence
from soarbench.env import ThermalSoaringEnv, ThermalSoaringVectorEnv
from soarbench.model import vectorised
from soarbench.model.compiled import compile_function
from soarbench.model.plant import _batched, initial_state, make_plant
from soarbench.scenarios import Scenario, StartState

AIRS = {"bell thermal": Air((BellThermal(),)), "Dryden moderate": Air((DrydenTurbulence(intensity="moderate"),))}


def _clocks() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def _best_rate(run, repeats: int = 3) -> tuple[float, float]:
    """Best of ``repeats`` of ``run() -> (simulated s, wall s, CPU s)``: simulated s per wall s and per CPU s
    (the CPU time of every thread of this process: a threaded batch counts both cores)."""
    results = [run() for _ in range(repeats)]
    return max(sim / wall for sim, wall, _ in results), max(sim / cpu for sim, _, cpu in results)


def _timed_steps(step, steps: int) -> tuple[float, float]:
    """Wall and CPU milliseconds per call of ``step()``, best of 3 rounds of ``steps`` calls."""
    rounds = []
    for _ in range(3):
        wall, cpu = _clocks()
        for _ in range(steps):
            step()
        rounds.append(((time.perf_counter() - wall) / steps * 1e3, (time.process_time() - cpu) / steps * 1e3))
    return min(r[0] for r in rounds), min(r[1] for r in rounds)


def env_step_ms(fidelity: str, air: Air, steps: int = 300) -> tuple[float, float]:
    """Wall and CPU ms of one single-env step (resets at an episode's end included)."""
    env = ThermalSoaringEnv(scenario=Scenario("speed", air=air, start=StartState()), fidelity=fidelity)
    env.reset(seed=0)
    action = np.array([0.8, 0.6])

    def step() -> None:
        *_, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset(seed=0)

    return _timed_steps(step, steps)


def vector_env_step_ms(fidelity: str, air: Air, n: int, steps: int = 50) -> tuple[float, float]:
    """Wall and CPU ms per glider of one vector-env step of ``n`` gliders (autoresets included)."""
    env = ThermalSoaringVectorEnv(num_envs=n, scenario=Scenario("speed", air=air, start=StartState()),
                                  fidelity=fidelity)
    env.reset(seed=0)
    actions = np.tile([0.8, 0.6], (n, 1))
    wall, cpu = _timed_steps(lambda: env.step(actions), steps)
    return wall / n, cpu / n


def batch_inputs(plant, air: Air, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    states = np.tile(initial_state(plant, air, -50.0, -50.0, 100.0, 8.0)[:, None], (1, n))
    commands = np.tile([[-0.02], [0.5]], (1, n))
    params = np.tile(air.parameter_vector()[:, None], (1, n))
    return states, commands, params


def batched_runs(fidelity: str, n: int, holds: int, air: Air) -> dict:
    """``run() -> (simulated s, wall s, CPU s)`` of each batched step there is here, by name: "scalar" (the
    native step mapped over threads), "exact" and "vectorised" (the vector lanes, exact and fast, where they
    build) and "numba" (the point mass in the bell thermal, where numba imports)."""
    plant = make_plant(fidelity, air)
    states0, commands, params = batch_inputs(plant, air, n)
    steps = {"scalar": _batched(plant.native_step, n)}
    for name, exact in (("exact", True), ("vectorised", False)):
        vector = vectorised.batch_step(plant, n, exact=exact)
        if vector is not None:
            steps[name] = vector
    reference = checked_numba_plant_for(plant)
    if reference is not None:
        steps["numba"] = reference
        reference(states0, commands, params)  # compiled before it is timed

    return {name: held_flight(step, states0, commands, params, holds) for name, step in steps.items()}


def held_flight(step, states0, commands, params, holds: int):
    """``run() -> (simulated s, wall s, CPU s)`` of ``holds`` 1 s holds of ``step`` from ``states0``."""
    def run():
        states = states0
        wall, cpu = _clocks()
        for _ in range(holds):
            states = step(states, commands, params)
        return states0.shape[1] * holds, time.perf_counter() - wall, time.process_time() - cpu
    return run


def best_rates(runs: dict, repeats: int = 3) -> dict[str, tuple[float, float]]:
    """:func:`_best_rate` of each run, the runs taken in turns (one repeat of each, then the next)."""
    results: dict[str, list] = {name: [] for name in runs}
    for _ in range(repeats):
        for name, run in runs.items():
            results[name].append(run())
    return {name: (max(sim / wall for sim, wall, _ in got), max(sim / cpu for sim, _, cpu in got))
            for name, got in results.items()}


def batched_rate(fidelity: str, n: int, holds: int, air: Air) -> tuple[float, float]:
    """``Plant.batch_step``'s rate: (sim s per wall s, per CPU s)."""
    plant = make_plant(fidelity, air)
    states0, commands, params = batch_inputs(plant, air, n)
    return _best_rate(held_flight(plant.batch_step(n), states0, commands, params, holds))


def batch_step_kind(fidelity: str, air: Air, n: int) -> str:
    """Which batched step ``Plant.batch_step`` is: "exact", "vectorised" (fast) or "scalar"."""
    name = make_plant(fidelity, air).batch_step(n).name()
    return "scalar" if not name.startswith("vector_") else "exact" if "_exact_" in name else "vectorised"


def loop_rate(fidelity: str, n: int, holds: int, air: Air) -> tuple[float, float]:
    plant = make_plant(fidelity, air)
    state0 = initial_state(plant, air, -50.0, -50.0, 100.0, 8.0)
    command, params = np.array([-0.02, 0.5]), air.parameter_vector()

    def run():
        wall, cpu = _clocks()
        for _ in range(n):
            state = state0
            for _ in range(holds):
                state = np.asarray(plant.step(state, command, params)).ravel()
        return n * holds, time.perf_counter() - wall, time.process_time() - cpu

    return _best_rate(run, repeats=1)


_NUMBA: dict = {}


def numba_plant_for(plant):
    """The checked numba reference for ``plant`` (point mass, bell thermal), or None (none, or no numba)."""
    if plant.fidelity.value != "pointmass" or plant.air_structure != (("bell_thermal", 6),):
        return None
    import numba_plant

    if not numba_plant.available():
        return None
    if "plant" not in _NUMBA:
        _NUMBA["plant"] = numba_plant.NumbaPlant(plant)
    return _NUMBA["plant"]


def checked_numba_plant_for(plant):
    """:func:`numba_plant_for`, only once :func:`numba_reference` found it flies the plant's numbers."""
    return numba_plant_for(plant) if _NUMBA.get("checked") else None


def numba_reference(air: Air) -> dict:
    """Whether the numba reference runs here; where it does, its check against ``Plant.native_step``."""
    import numba_plant

    installed = numba_plant.available()
    if not installed:
        return {"available": False, "numba_installed": False,
                "why": "numba is not installed (no dependency of soarbench; see --numba-site)"}
    plant = make_plant("pointmass", air)
    check = numba_plant.check(numba_plant_for(plant), plant, air)
    if check["one_hold_max_relative"] > 1e-11:
        return {"available": False, "numba_installed": True, "check": check,
                "why": "benchmarks/numba_plant.py does not fly the plant's numbers (see check)"}
    _NUMBA["checked"] = True
    return {"available": True, "numba_installed": True, "check": check,
            "what": "benchmarks/numba_plant.py: the point mass in the bell thermal, njit (no fastmath), one"
                    " glider after another, one thread; ratio = Plant.batch_step's sim s per CPU s over numba's"
                    " at the largest N of the bell-thermal point mass (the exact lanes: the table's figure),"
                    " fast_ratio = the fast (libmvec) lanes' over numba's there"}


def vector_check(air: Air, fidelity: str, n: int = 512) -> dict:
    """The fast vector sub-step against the scalar one from ``n`` scattered states: the largest relative
    difference per element (to max(|value|, 1e-2); and with no floor) and the share of equal bits; and
    the exact one's share of equal bits (1: all)."""
    plant = make_plant(fidelity, air)
    vector, exact = vectorised.compile_vector(plant.substep, 1), vectorised.compile_vector(plant.substep, 1, exact=True)
    if vector is None or exact is None:
        return {"available": False}
    rng = np.random.default_rng(1)
    states, commands, params = batch_inputs(plant, air, n)
    states[0:2] += rng.uniform(-100.0, 100.0, (2, n))
    states[2] = rng.uniform(30.0, 300.0, n)
    states[3:] += 0.1 * rng.standard_normal((plant.n_state - 3, n))
    commands = np.vstack([rng.uniform(-0.17, 0.17, n), rng.uniform(-0.78, 0.78, n)])
    got = np.asarray(vector.mapped(n)(states, commands, params))
    expected = np.asarray(compile_function(plant.substep).map(n)(states, commands, params))
    exact_got = np.asarray(exact.mapped(n)(states, commands, params))
    difference = np.abs(got - expected)
    return {"available": True,
            "max_relative_floor_1e-2": float(np.max(difference / np.maximum(np.abs(expected), 1e-2))),
            "max_relative_no_floor": float(np.max(difference / np.maximum(np.abs(expected), 1e-300))),
            "equal_bits_share": float(np.mean(got == expected)),
            "exact_equal_bits_share": float(np.mean(exact_got == expected)), "states": n}


def record_vector_checks(figures: dict) -> None:
    target = vectorised.detect_target() if vectorised.enabled() else None
    figures["vectorised"] = {
        "target": target.name if target else None, "lanes": target.lanes if target else None,
        "flags": [*vectorised.BASE_FLAGS, *target.flags] if target else None,
        "max_relative_error_per_substep": {label: {fidelity: vector_check(air, fidelity)
                                                   for fidelity in ("sixdof", "pointmass")}
                                           for label, air in AIRS.items()},
    }
    bell = AIRS["bell thermal"]
    figures["batch_step_uses"] = {fidelity: batch_step_kind(fidelity, bell, 64) for fidelity in ("sixdof", "pointmass")}
    print(f"vector step: {figures['vectorised']['target']} ({figures['vectorised']['lanes']} lanes);"
          f" Plant.batch_step uses {figures['batch_step_uses']}; per sub-step, the fast kind's largest relative"
          " difference from the scalar sub-step (floor 1e-2):")
    for label, by_fidelity in figures["vectorised"]["max_relative_error_per_substep"].items():
        for fidelity, check in by_fidelity.items():
            if check["available"]:
                print(f"  {fidelity:10s} {label:16s} fast {check['max_relative_floor_1e-2']:.2e}"
                      f" ({check['equal_bits_share']:.0%} of the elements bit-equal);"
                      f" exact: {check['exact_equal_bits_share']:.0%} bit-equal")
    figures["numba_reference"] = numba_reference(bell)
    print("numba reference:", figures["numba_reference"].get("check") or figures["numba_reference"]["why"])


def record_env_steps(figures: dict) -> None:
    print("\nsingle env step (ms, CPU), and the vector env's step per glider at N = 64:")
    for fidelity in ("sixdof", "pointmass"):
        for label, air in AIRS.items():
            one, many = env_step_ms(fidelity, air), vector_env_step_ms(fidelity, air, 64)
            for i, clock in enumerate(("wall", "cpu")):
                figures[f"env_step_ms_{clock}"].setdefault(fidelity, {})[label] = one[i]
                figures[f"vector_env_step_ms_per_glider_n64_{clock}"].setdefault(fidelity, {})[label] = many[i]
                figures[f"n1_over_n64_per_glider_{clock}"].setdefault(fidelity, {})[label] = one[i] / many[i]
            print(f"  {fidelity:10s} {label:16s} N = 1 {one[1]:7.3f} ms, N = 64 {many[1]:7.3f} ms per glider"
                  f" (N=1 / N=64: {one[1] / many[1]:.2f}x; wall {one[0]:.3f} / {many[0]:.3f} ms)")


CALL_OVERHEAD_SIZES = (40, 64, 512)


def call_overhead(fidelity: str, air: Air, n: int, repeats: int = 15, seconds: float = 0.02) -> dict:
    """CPU microseconds per call of the fast lanes over ``n`` gliders, best of ``repeats`` rounds of about
    ``seconds`` each, the four ways taken in turns (module docstring); and each way's overhead."""
    plant = make_plant(fidelity, air)
    states, commands, params = batch_inputs(plant, air, n)
    function = plant.batch_step(n, fast=True)
    buffered = plant.batch_step(n, fast=True, buffered=True)
    arrays = [np.ascontiguousarray(x.T) for x in (states, commands, params)]  # CasADi's column-major
    result = np.zeros((n, plant.n_state))
    buffer, compiled = function.buffer()
    for i, array in enumerate(arrays):
        buffer.set_arg(i, array.data)
    buffer.set_res(0, result.data)
    copied = [np.zeros_like(array) for array in arrays]

    def copies() -> np.ndarray:  # what the buffered call adds to the compiled call: its copies in and out
        for array, value in zip(copied, (states, commands, params), strict=True):
            np.copyto(array.T, np.asarray(value, dtype=float))
        return result.T.copy()

    ways = {"function_numpy": lambda: np.asarray(function(states, commands, params)),
            "buffered": lambda: buffered(states, commands, params),
            "compiled": compiled, "copies": copies}
    expected = np.asarray(function(states, commands, params))
    compiled()
    if not (buffered(states, commands, params).tobytes() == expected.tobytes() == result.T.copy().tobytes()):
        raise AssertionError(f"{fidelity}, N = {n}: the buffered call is not the Function's bits")
    start = time.process_time()
    ways["function_numpy"]()
    calls = max(2, int(seconds / max(time.process_time() - start, 1e-6)))
    best = dict.fromkeys(ways, float("inf"))
    for _ in range(repeats):
        for name, way in ways.items():
            cpu = time.process_time()
            for _ in range(calls):
                way()
            best[name] = min(best[name], (time.process_time() - cpu) / calls * 1e6)
    out = {f"{name}_us": value for name, value in best.items()}
    for name in ("function_numpy", "buffered"):
        out[f"{name}_overhead_us"] = best[name] - best["compiled"]
        out[f"{name}_overhead_share"] = (best[name] - best["compiled"]) / best[name]
    out["function_numpy_over_buffered"] = best["function_numpy"] / best["buffered"]
    out["calls_per_round"] = calls
    return out


def record_call_overhead(figures: dict, repeats: int = 15) -> None:
    label = "bell thermal"
    measured = {fidelity: {str(n): call_overhead(fidelity, AIRS[label], n, repeats) for n in CALL_OVERHEAD_SIZES}
                for fidelity in ("pointmass", "sixdof")}
    figures["call_overhead"] = {
        "air": label, "lanes": "fast", "repeats": repeats,
        "what": "CPU us per call of Plant.batch_step(n, fast=True), best of the repeats, taken in turns:"
                " function_numpy = the Function on numpy arrays (DM in and out), buffered = batch_step(n, fast=True,"
                " buffered=True) on the same arrays, compiled = the same Function through a buffer already"
                " holding the inputs (the compiled work and CasADi's map alone), copies = the buffered call's"
                " copies in and out alone (no compiled call); overhead = a way less compiled",
        "cpu_us": measured}
    print("\ncall overhead, fast lanes, bell thermal (CPU us per call; overhead = less the compiled work):")
    for fidelity, by_n in measured.items():
        for n, row in by_n.items():
            print(f"  {fidelity:10s} N = {int(n):4d}: compiled {row['compiled_us']:8.1f}, Function on numpy"
                  f" {row['function_numpy_us']:8.1f} (+{row['function_numpy_overhead_us']:6.1f},"
                  f" {row['function_numpy_overhead_share']:.0%}), buffered {row['buffered_us']:8.1f}"
                  f" (+{row['buffered_overhead_us']:6.1f}, {row['buffered_overhead_share']:.0%}; its copies"
                  f" {row['copies_us']:.1f});"
                  f" {row['function_numpy_over_buffered']:.2f}x")


def update_call_overhead(path: Path) -> None:
    """``--call-overhead``: measure the call overhead alone and write it into the JSON at ``path``, with
    the machine and load of this run beside it; the file's other figures are left as they are."""
    from _machine import _now, describe, git_commit, load_average

    data = json.loads(path.read_text())
    run = {"command": " ".join([Path(sys.argv[0]).as_posix(), *sys.argv[1:]]), "started": _now(),
           "git_commit": git_commit(), "machine": {**describe(), "load_average_start": load_average()}}
    figures: dict = {}
    wall = time.perf_counter()
    record_call_overhead(figures)
    run.update(finished=_now(), wall_s=round(time.perf_counter() - wall, 3))
    run["machine"]["load_average_end"] = load_average()
    data["figures"]["call_overhead"] = {**figures["call_overhead"], "run": run}
    path.write_text(json.dumps(data, indent=2) + "\n")
    print(f"-> {path}")


_FIGURE_NAMES = {"scalar": "scalar_batched_sim_s_per_s", "exact": "vectorised_exact_sim_s_per_s",
                 "vectorised": "vectorised_sim_s_per_s", "numba": "numba_sim_s_per_s"}


def _put(figures: dict, key: str, label: str, fidelity: str, n: int, value: float) -> None:
    figures[key].setdefault(label, {}).setdefault(fidelity, {})[str(n)] = value


def record_batches(figures: dict, sizes: tuple[int, ...], holds: int) -> None:
    for label, air in AIRS.items():
        for fidelity in ("sixdof", "pointmass"):
            baseline = loop_rate(fidelity, n=8, holds=holds, air=air)
            for i, clock in enumerate(("wall", "cpu")):
                figures[f"loop_baseline_sim_s_per_s_{clock}"].setdefault(label, {})[fidelity] = baseline[i]
            print(f"\n{fidelity}, {label}: per-glider Python loop on CasADi's VM (baseline):"
                  f" {baseline[1]:,.0f} sim s per CPU s; batched, sim s per CPU s (x: ratios; wall in brackets):")
            print(f"  {'batch':>6s} {'scalar':>10s} {'x loop':>7s} {'exact':>10s} {'x scalar':>9s} {'fast':>10s}"
                  f" {'x scalar':>9s} {'numba':>10s} {'fast/numba':>10s}   wall: scalar, exact, fast")
            kind = batch_step_kind(fidelity, air, 64)
            for n in sizes:
                rates = best_rates(batched_runs(fidelity, n, holds, air))
                for name, rate in rates.items():
                    for i, clock in enumerate(("wall", "cpu")):
                        _put(figures, f"{_FIGURE_NAMES[name]}_{clock}", label, fidelity, n, rate[i])
                own = rates.get(kind, rates["scalar"])  # Plant.batch_step's own figure
                for i, clock in enumerate(("wall", "cpu")):
                    _put(figures, f"batched_sim_s_per_s_{clock}", label, fidelity, n, own[i])
                scalar, vector, numba = rates["scalar"], rates.get("vectorised"), rates.get("numba")
                exact = rates.get("exact")
                line = f"  {n:6d} {scalar[1]:10,.0f} {scalar[1] / baseline[1]:7.1f}"
                if exact is not None:
                    _put(figures, "vectorised_exact_over_scalar_cpu", label, fidelity, n, exact[1] / scalar[1])
                    line += f" {exact[1]:10,.0f} {exact[1] / scalar[1]:9.2f}"
                else:
                    line += f" {'-':>10s} {'-':>9s}"
                if vector is not None:
                    _put(figures, "vectorised_over_scalar_cpu", label, fidelity, n, vector[1] / scalar[1])
                    line += f" {vector[1]:10,.0f} {vector[1] / scalar[1]:9.2f}"
                else:
                    line += f" {'-':>10s} {'-':>9s}"
                if numba is not None and vector is not None:
                    _put(figures, "vectorised_over_numba_cpu", label, fidelity, n, vector[1] / numba[1])
                    line += f" {numba[1]:10,.0f} {vector[1] / numba[1]:10.2f}"
                else:
                    line += f" {'-':>10s} {'-':>10s}"
                walls = [rate[0] for rate in (scalar, exact, vector) if rate is not None]
                print(line + "   " + ", ".join(f"{wall:,.0f}" for wall in walls))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="batches 1, 64, 512 for 5 holds (a few minutes)")
    parser.add_argument("--out", default=None, help="JSON file (default benchmarks/results/sim_speed.json)")
    parser.add_argument("--numba-site", default=None,
                        help="a site-packages folder with numba for this Python, appended to sys.path")
    parser.add_argument("--call-overhead", action="store_true",
                        help="measure only the per-call overhead, into the existing JSON (its other figures kept)")
    args = parser.parse_args()
    if args.call_overhead:
        update_call_overhead(Path(args.out) if args.out else Path(__file__).resolve().parent / "results"
                             / "sim_speed.json")
        return
    if args.numba_site:
        sys.path.append(str(Path(args.numba_site).resolve()))
    sizes = (1, 64, 512) if args.quick else (1, 16, 64, 256, 512, 1024, 4096)
    holds = 5 if args.quick else 20
    with Recording("sim_speed", quick=args.quick, out=args.out) as recording:
        figures = recording.figures
        figures["holds_per_batch_run"] = holds
        figures["clocks"] = ("wall: perf_counter; cpu: process_time, every thread of this process (a threaded"
                             " batch counts both cores); on a shared machine the CPU figures are the steadier")
        for clock in ("wall", "cpu"):
            for key in ("env_step_ms", "vector_env_step_ms_per_glider_n64", "n1_over_n64_per_glider",
                        "loop_baseline_sim_s_per_s", "batched_sim_s_per_s", *_FIGURE_NAMES.values()):
                figures[f"{key}_{clock}"] = {}
        for key in ("vectorised_exact_over_scalar_cpu", "vectorised_over_scalar_cpu", "vectorised_over_numba_cpu"):
            figures[key] = {}
        record_vector_checks(figures)
        record_call_overhead(figures, repeats=5 if args.quick else 15)
        record_env_steps(figures)
        record_batches(figures, sizes, holds)
        reference = figures["numba_reference"]
        numba = figures["numba_sim_s_per_s_cpu"].get("bell thermal", {}).get("pointmass", {})
        if reference["available"] and numba:
            largest = max(numba, key=int)
            own = figures["batched_sim_s_per_s_cpu"]["bell thermal"]["pointmass"][largest]
            fast = figures["vectorised_sim_s_per_s_cpu"].get("bell thermal", {}).get("pointmass", {}).get(largest)
            reference.update(ratio=own / numba[largest], ratio_at_n=int(largest),
                             fast_ratio=None if fast is None else fast / numba[largest])
        figures["issue_32_targets_sim_s_per_cpu_s"] = issue_32_targets(figures, sizes)
        figures["libm_priced_bound"] = {"available": False,
                                        "why": "the benchmark does not count the plant's operations yet"}
        for name in ("numba_reference", "libm_priced_bound"):
            if not figures[name]["available"]:
                print(f"no ratio to the {name.replace('_', ' ')}: {figures[name]['why']}")
        for fidelity, check in figures["issue_32_targets_sim_s_per_cpu_s"].items():
            print(f"issue 32, {fidelity} in the bell thermal at N >= 512: {check}")
    recording.save()


ISSUE_32_TARGETS = {"pointmass": 200_000.0, "sixdof": 60_000.0}  # sim s per CPU s, bell thermal, N >= 512


def issue_32_targets(figures: dict, sizes: tuple[int, ...]) -> dict:
    """The fast vectorised step's slowest bell-thermal rate at N >= 512 against issue 32's target, per fidelity."""
    out = {}
    rates = figures["vectorised_sim_s_per_s_cpu"].get("bell thermal", {})
    for fidelity, target in ISSUE_32_TARGETS.items():
        measured = [rates.get(fidelity, {}).get(str(n)) for n in sizes if n >= 512]
        measured = [rate for rate in measured if rate is not None]
        worst = min(measured) if measured else None
        out[fidelity] = {"target": target, "slowest_at_n_ge_512": worst,
                         "met": worst is not None and worst >= target}
    return out


if __name__ == "__main__":
    main()

"""Simulator speed: single-env step time, batched simulated seconds per wall second, and ratios.

Baseline, measured in the same run: a plain per-glider Python loop calling the same ``Plant.step``
Function one glider at a time through CasADi's virtual machine (no compilation, no batching) — the
speed a user gets from the physics without soarbench's compiled, mapped Functions.

Run: ``.venv/bin/python benchmarks/sim_speed.py [--quick] [--out FILE.json]``. Targets (issue 2, 2-core
machine): batched point mass >= 500,000 sim s/s, batched 6-DOF >= 20,000 sim s/s, single 6-DOF env step
<= 1 ms. ``--quick`` (about a minute) flies batches of 1, 64 and 512 for 5 holds; the full run (several
minutes) 1 ... 4096 for 20 holds.

Also measured: the vector environment's step per glider at N = 64 against the single env's step (N = 1):
what the single step's Python costs. Every figure and the machine (``_machine.py``) go to
``benchmarks/results/sim_speed.json``. Ratios to a numba reference of the same equations and to a
libm-priced bound are printed and stored where the benchmark has them; it has neither yet, and the JSON
says so (and whether numba is installed: it is no dependency of soarbench).

Two airs, flown in the same run so that their ratio holds on a busy machine: the paper's round thermal
(the targets' case) and paper-t6's moderate Dryden turbulence, whose model v2 field varies in space
(centre and wing tips evaluate different Fourier modes: the cost of the rolling gust).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import Recording  # noqa: E402

from soarbench.atmosphere import Air, BellThermal, DrydenTurbulence
from soarbench.env import ThermalSoaringEnv, ThermalSoaringVectorEnv
from soarbench.model.plant import initial_state, make_plant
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


def batched_rate(fidelity: str, n: int, holds: int, air: Air) -> tuple[float, float]:
    plant = make_plant(fidelity, air)
    step = plant.batch_step(n)
    states0 = np.tile(initial_state(plant, air, -50.0, -50.0, 100.0, 8.0)[:, None], (1, n))
    commands = np.tile([[-0.02], [0.5]], (1, n))
    params = np.tile(air.parameter_vector()[:, None], (1, n))

    def run():
        states = states0
        wall, cpu = _clocks()
        for _ in range(holds):
            states = step(states, commands, params)
        return n * holds, time.perf_counter() - wall, time.process_time() - cpu

    return _best_rate(run)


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


def numba_reference() -> dict:
    """Whether a numba reference of the plant's equations exists here (it does not yet) and numba is installed."""
    installed = importlib.util.find_spec("numba") is not None
    return {"available": False, "numba_installed": installed,
            "why": "benchmarks/ has no numba reference of the plant's equations yet"
                   + ("" if installed else "; numba is not installed (no dependency of soarbench)")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="batches 1, 64, 512 for 5 holds (about a minute)")
    parser.add_argument("--out", default=None, help="JSON file (default benchmarks/results/sim_speed.json)")
    args = parser.parse_args()
    sizes = (1, 64, 512) if args.quick else (1, 16, 64, 256, 1024, 4096)
    holds = 5 if args.quick else 20
    with Recording("sim_speed", quick=args.quick, out=args.out) as recording:
        figures = recording.figures
        figures["holds_per_batch_run"] = holds
        figures["clocks"] = ("wall: perf_counter; cpu: process_time, every thread of this process (a threaded"
                             " batch counts both cores); on a shared machine the CPU figures are the steadier")
        for clock in ("wall", "cpu"):
            for key in ("env_step_ms", "vector_env_step_ms_per_glider_n64", "n1_over_n64_per_glider",
                        "loop_baseline_sim_s_per_s", "batched_sim_s_per_s"):
                figures[f"{key}_{clock}"] = {}
        print("single env step (ms, CPU), and the vector env's step per glider at N = 64:")
        for fidelity in ("sixdof", "pointmass"):
            for label, air in AIRS.items():
                one, many = env_step_ms(fidelity, air), vector_env_step_ms(fidelity, air, 64)
                for i, clock in enumerate(("wall", "cpu")):
                    figures[f"env_step_ms_{clock}"].setdefault(fidelity, {})[label] = one[i]
                    figures[f"vector_env_step_ms_per_glider_n64_{clock}"].setdefault(fidelity, {})[label] = many[i]
                    figures[f"n1_over_n64_per_glider_{clock}"].setdefault(fidelity, {})[label] = one[i] / many[i]
                print(f"  {fidelity:10s} {label:16s} N = 1 {one[1]:7.3f} ms, N = 64 {many[1]:7.3f} ms per glider"
                      f" (N=1 / N=64: {one[1] / many[1]:.2f}x; wall {one[0]:.3f} / {many[0]:.3f} ms)")
        for label, air in AIRS.items():
            for fidelity in ("sixdof", "pointmass"):
                baseline = loop_rate(fidelity, n=8, holds=holds, air=air)
                for i, clock in enumerate(("wall", "cpu")):
                    figures[f"loop_baseline_sim_s_per_s_{clock}"].setdefault(label, {})[fidelity] = baseline[i]
                print(f"\n{fidelity}, {label}: per-glider Python loop on CasADi's VM (baseline):"
                      f" {baseline[1]:,.0f} sim s per CPU s")
                print(f"  {'batch':>6s} {'sim s / CPU s':>15s} {'x baseline':>11s} {'sim s / wall s':>15s}")
                for n in sizes:
                    rate = batched_rate(fidelity, n, holds, air)
                    for i, clock in enumerate(("wall", "cpu")):
                        figures[f"batched_sim_s_per_s_{clock}"].setdefault(label, {}).setdefault(
                            fidelity, {})[str(n)] = rate[i]
                    print(f"  {n:6d} {rate[1]:15,.0f} {rate[1] / baseline[1]:11.1f} {rate[0]:15,.0f}")
        figures["numba_reference"] = numba_reference()
        figures["libm_priced_bound"] = {"available": False,
                                        "why": "the benchmark does not count the plant's operations yet"}
        for name in ("numba_reference", "libm_priced_bound"):
            if not figures[name]["available"]:
                print(f"no ratio to the {name.replace('_', ' ')}: {figures[name]['why']}")
    recording.save()


if __name__ == "__main__":
    main()

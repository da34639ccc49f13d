"""What one batch of the searches (soarbench.optimal.search) costs against flying the same gliders one by one.

Run: ``.venv/bin/python benchmarks/search_speed.py [--gliders 40]``. Flies the same random command
sequences (100 s, seeded) on paper-t4 t4-wmax-3 (round thermal) and paper-t6 seed 0 (Dryden turbulence)
through ``BatchFlyer.fly_sequences`` (one ``Plant.batch_step`` over all gliders, end reasons checked
each step) and through ``soarbench.optimal.interface.fly_commands`` one glider at a time; prints wall and CPU
seconds per flight, the ratio, and checks that both give the same energies (bit for bit). Well under a
minute (no ``--quick``); figures and machine to ``benchmarks/results/search_speed.json``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import Recording  # noqa: E402

from soarbench.flight import COMMAND_HIGH, COMMAND_LOW
from soarbench.optimal.interface import fly_commands
from soarbench.optimal.search import BatchFlyer
from soarbench.suites import load_suite


def timed(work) -> tuple[float, float, object]:
    wall, cpu = time.perf_counter(), time.process_time()
    value = work()
    return time.perf_counter() - wall, time.process_time() - cpu, value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gliders", type=int, default=40)
    parser.add_argument("--out", default=None, help="JSON file (default benchmarks/results/search_speed.json)")
    args = parser.parse_args()
    with Recording("search_speed", out=args.out) as recording:
        recording.figures.update(_measure(args))
    recording.save()


def _measure(args: argparse.Namespace) -> dict:
    figures: dict = {"gliders": args.gliders}
    t4 = load_suite("paper-t4")["t4-wmax-3"].scenario
    t6 = load_suite("paper-t6").entries[0].scenario.with_seed(0)
    print(f"{'scenario':<22} {'batch ms/flight':>16} {'serial ms/flight':>17} {'ratio':>6}  same energies")
    for label, scenario in (("t4-wmax-3", t4), ("t6-dryden-moderate s0", t6)):
        rng = np.random.default_rng(0)
        commands = rng.uniform(COMMAND_LOW[None, :, None], COMMAND_HIGH[None, :, None],
                               (args.gliders, 2, scenario.steps)) * 0.3  # gentle: most gliders survive
        flyer = BatchFlyer(scenario)
        flyer.fly_sequences(commands[:1])  # the plant's compiled code loaded once, outside the timing
        batch_wall, batch_cpu, batch = timed(lambda f=flyer, c=commands: f.fly_sequences(c))
        serial_wall, serial_cpu, serial = timed(
            lambda f=flyer, cs=commands: [fly_commands(f.plant, f.scenario, c)[0] for c in cs])
        alive = batch.survived
        same = bool(np.array_equal(batch.raw[alive], np.array(serial)[alive]))
        n = args.gliders
        print(f"{label:<22} {1e3 * batch_wall / n:9.2f} wall {1e3 * batch_cpu / n:5.2f} cpu"
              f" {1e3 * serial_wall / n:8.2f} wall {1e3 * serial_cpu / n:5.2f} cpu"
              f" {serial_wall / batch_wall:5.2f}x  {same} ({int(alive.sum())}/{n} survived)")
        figures[label] = {"batch_ms_per_flight_wall": 1e3 * batch_wall / n,
                          "batch_ms_per_flight_cpu": 1e3 * batch_cpu / n,
                          "serial_ms_per_flight_wall": 1e3 * serial_wall / n,
                          "serial_ms_per_flight_cpu": 1e3 * serial_cpu / n,
                          "serial_over_batch_wall": serial_wall / batch_wall,
                          "same_energies": same, "survived": int(alive.sum())}
    return figures


if __name__ == "__main__":
    main()

"""Turbulence against calm air: CPU time per simulated second of both plants, and the energy budget's error.

What a simulated second costs (process CPU time per glider and simulated second, ``Plant.native_step`` at
N = 1 and ``Plant.batch_step`` at N = 256), in calm air, in the bell thermal and in Dryden turbulence
evaluated four ways, so that each lever shows on its own:

* ``cosines, 32 random modes per field``: the field this module's reference copy draws as soarbench drew
  it before its direction groups (32 modes per field, random directions, one cosine per mode and point:
  the centre and both wing tips, and the point mass's gradient by differentiating the cosines);
* ``cosines, v3's 20 modes``: v3's realisation (20 wave vectors) written out as cosines the same way: the
  lever of fewer, better-placed modes alone;
* ``v3, recurrence only``: v3's field through its harmonic recurrence (one sine and cosine per direction
  group), each point evaluated on its own and the gradient by differentiation;
* ``v3``: as the plants fly it: the centre and the span difference by angle addition in one called
  Function, the point mass's gradient in closed form.

And the 100 s energy error: |energy change - (aero + updraft + gust work)| summed over 100 one-second
holds (``Plant.budget_step``, random commands as in ``tests/model/test_energy.py``), the worst of five
seeds, for the previous field and v3's.

Run: ``nice -n 5 .venv/bin/python benchmarks/turbulence_speed.py [--quick]`` (compiles each plant once:
minutes from a cold cache; then about two minutes). Writes ``benchmarks/results/turbulence_speed.json``.
"""

from __future__ import annotations

import argparse
import functools
import math
import time
from dataclasses import dataclass
from typing import Any, ClassVar

import casadi as ca
import numpy as np
from _machine import Recording

from soarbench.atmosphere import Air, AirComponent, BellThermal, DrydenTurbulence
from soarbench.atmosphere.dryden import MAX_WAVENUMBER, FieldModes, clipped_altitude_factor, spectrum_energy_fraction
from soarbench.model.plant import initial_state, make_plant

FIDELITIES = ("sixdof", "pointmass")
BATCH = 256


def previous_modes(turbulence: DrydenTurbulence, n_modes: int = 32) -> tuple[FieldModes, FieldModes]:
    """The two fields as soarbench drew them before direction groups (a reference copy for this benchmark):
    n random modes per field, |k| drawn from E inside log-spaced bins of L k from 0.3 to L pi (the first
    extended to 0), directions uniform on the sphere, 45-degree polarisation, the variance normalised."""
    rng = np.random.default_rng(int(turbulence.seed))
    scales = turbulence.scales
    fields = []
    for sigma, length, used in ((scales.sigma_u, scales.length_u, slice(0, 2)),
                                (scales.sigma_w, scales.length_w, slice(2, 3))):
        x_max = MAX_WAVENUMBER * length
        edges = np.geomspace(min(0.3, x_max / 100), x_max, n_modes + 1)
        edges[0] = 0.0
        power = spectrum_energy_fraction(edges)
        target, low, high = power[:-1] + rng.random(n_modes) * np.diff(power), edges[:-1].copy(), edges[1:].copy()
        for _ in range(80):  # bisection for x with F(x) = target
            middle = 0.5 * (low + high)
            below = spectrum_energy_fraction(middle) < target
            low, high = np.where(below, middle, low), np.where(below, high, middle)
        x = 0.5 * (low + high)
        cos_polar, azimuth = rng.uniform(-1.0, 1.0, n_modes), rng.uniform(0.0, 2 * math.pi, n_modes)
        sin_polar = np.sqrt(1.0 - cos_polar**2)
        direction = np.stack((sin_polar * np.cos(azimuth), sin_polar * np.sin(azimuth), cos_polar), axis=1)
        e_h = np.stack((-np.sin(azimuth), np.cos(azimuth), np.zeros(n_modes)), axis=1)
        e_v = np.stack((-cos_polar * np.cos(azimuth), -cos_polar * np.sin(azimuth), sin_polar), axis=1)
        sign = np.where(rng.random(n_modes) < 0.5, -1.0, 1.0)
        phases = rng.uniform(0.0, 2 * math.pi, n_modes)
        amplitudes = sigma * np.sqrt(6.0 * np.diff(power))[:, None] * (e_h + sign[:, None] * e_v) / math.sqrt(2.0)
        kept = amplitudes[:, used]
        amplitudes *= math.sqrt(kept.shape[1] * sigma**2 * power[-1] / (0.5 * np.sum(kept**2)))
        fields.append(FieldModes(x[:, None] / length * direction, phases, amplitudes))
    return fields[0], fields[1]


@dataclass(frozen=True)
class CosineModes(AirComponent):
    """A Dryden realisation written out as one cosine per mode and point, as soarbench evaluated it before
    direction groups: ``previous`` draws the previous field (32 modes per field), else ``source``'s own modes."""

    kind: ClassVar[str] = "dryden_cosines"

    source: DrydenTurbulence = DrydenTurbulence()
    previous: bool = True

    @functools.cached_property
    def _table(self) -> tuple[float, ...]:
        h, v = previous_modes(self.source) if self.previous else (self.source.modes.horizontal,
                                                                   self.source.modes.vertical)
        return tuple(np.concatenate([*h.wavevectors.T, h.phases, h.amplitudes[:, 0], h.amplitudes[:, 1],
                                     *v.wavevectors.T, v.phases, v.amplitudes[:, 2],
                                     [0.0, 0.0, self.source.parameters()[-1]]]).tolist())

    def parameters(self) -> tuple[float, ...]:
        return self._table

    def wind(self, params: Any, position: Any, t: Any) -> Any:
        n = (len(self.parameters()) - 3) // 11
        row = [params[i * n : (i + 1) * n] for i in range(11)]
        north, east, up = position[0] - params[11 * n] * t, position[1] - params[11 * n + 1] * t, position[2]
        cos_h = ca.cos(row[0] * north + row[1] * east + row[2] * up + row[3])
        cos_v = ca.cos(row[6] * north + row[7] * east + row[8] * up + row[9])
        ratio = (params[11 * n + 2] / clipped_altitude_factor(up)) ** 0.4
        return ca.vertcat(ratio * ca.dot(row[4], cos_h), ratio * ca.dot(row[5], cos_h), ca.dot(row[10], cos_v))


@dataclass(frozen=True)
class RecurrenceOnly(DrydenTurbulence):
    """v3's field with each point evaluated on its own (no shared span) and its gradient by differentiation."""

    kind: ClassVar[str] = "dryden_recurrence_only"

    def wind_span(self, params: Any, position: Any, offset: Any, t: Any, max_offset: float) -> Any:
        return AirComponent.wind_span(self, params, position, offset, t, max_offset)

    def wind_and_gradient(self, params: Any, position: Any, t: Any) -> Any:
        return None


def airs() -> dict[str, Air]:
    moderate = DrydenTurbulence(intensity="moderate")
    return {
        "calm": Air(),
        "bell thermal": Air((BellThermal(),)),
        "cosines, 32 random modes per field": Air((CosineModes(moderate, previous=True),)),
        "cosines, v3's 20 modes": Air((CosineModes(moderate, previous=False),)),
        "v3, recurrence only": Air((RecurrenceOnly(intensity="moderate"),)),
        "v3": Air((moderate,)),
    }


def cpu_per_simulated_second(fidelity: str, air: Air, n: int, holds: int) -> float:
    """Process CPU seconds per glider and simulated second: ``holds`` one-second holds of ``n`` gliders."""
    plant = make_plant(fidelity, air)
    step = plant.native_step if n == 1 else plant.batch_step(n)
    state = initial_state(plant, air, -50.0, -50.0, 100.0, 8.0)
    states = state if n == 1 else np.tile(state[:, None], (1, n))
    commands = np.array([-0.02, 0.5]) if n == 1 else np.tile([[-0.02], [0.5]], (1, n))
    params = air.parameter_vector() if n == 1 else np.tile(air.parameter_vector()[:, None], (1, n))
    start = time.process_time()
    for _ in range(holds):
        states = step(states, commands, params)
    return (time.process_time() - start) / (n * holds)


def energy_error(fidelity: str, air: Air, holds: int = 100) -> float:
    """|energy change - (aero + updraft + gust work)| over ``holds`` holds (J/kg), random commands."""
    plant = make_plant(fidelity, air)
    params = air.parameter_vector()
    state = initial_state(plant, air, -50.0, -50.0, 100.0, 8.0)
    start = plant.read(state, params)["energy"]
    rng = np.random.default_rng(3)
    work = 0.0
    for _ in range(holds):
        command = [rng.uniform(math.radians(-10), 0.0), rng.uniform(-0.7, 0.7)]
        next_state, budget = plant.budget_step(state, command, params)
        state = np.asarray(next_state, dtype=float).ravel()
        work += float(np.sum(np.asarray(budget, dtype=float)))
    return abs(plant.read(state, params)["energy"] - start - work)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer holds, two seeds for the energy error")
    parser.add_argument("--out", default=None, help="JSON file (default benchmarks/results/turbulence_speed.json)")
    args = parser.parse_args()
    holds = {1: 20 if args.quick else 60, BATCH: 2 if args.quick else 6}
    seeds = range(2 if args.quick else 5)
    configurations = airs()
    with Recording("turbulence_speed", quick=args.quick, out=args.out) as recording:
        figures = recording.figures
        figures["clock"] = "time.process_time: CPU seconds of every thread of this process per glider-second"
        figures["holds"] = {str(n): h for n, h in holds.items()}
        for fidelity in FIDELITIES:  # compile (or load) every plant before timing
            for air in configurations.values():
                make_plant(fidelity, air).native_step  # noqa: B018
        runs: dict[tuple[str, str, int], list[float]] = {}
        for _ in range(3):  # interleaved, so that a busy spell of the machine touches every configuration
            for fidelity in FIDELITIES:
                for label, air in configurations.items():
                    for n in holds:
                        runs.setdefault((fidelity, label, n), []).append(
                            cpu_per_simulated_second(fidelity, air, n, holds[n]))
        cost, ratio_calm, ratio_bell = {}, {}, {}
        for fidelity in FIDELITIES:
            print(f"\n{fidelity}: CPU ms per simulated second (best of 3; x calm air, x bell thermal)")
            for n in holds:
                print(f"  N = {n}")
                for label in configurations:
                    best = min(runs[(fidelity, label, n)])
                    calm, bell = min(runs[(fidelity, "calm", n)]), min(runs[(fidelity, "bell thermal", n)])
                    cost.setdefault(fidelity, {}).setdefault(label, {})[str(n)] = {
                        "best_ms": best * 1e3, "runs_ms": [r * 1e3 for r in runs[(fidelity, label, n)]]}
                    ratio_calm.setdefault(fidelity, {}).setdefault(label, {})[str(n)] = best / calm
                    ratio_bell.setdefault(fidelity, {}).setdefault(label, {})[str(n)] = best / bell
                    print(f"    {label:36s} {best * 1e3:8.4f} ms  {best / calm:6.2f} x  {best / bell:6.2f} x")
        figures["cpu_ms_per_simulated_second"] = cost
        figures["over_calm_air"] = ratio_calm
        figures["over_bell_thermal"] = ratio_bell
        errors: dict[str, dict[str, list[float]]] = {}
        print("\n100 s energy error |dE - budget| (J/kg), worst of seeds", list(seeds))
        for fidelity in FIDELITIES:
            for label, make in (("cosines, 32 random modes per field",
                                 lambda seed: CosineModes(DrydenTurbulence(intensity="moderate", seed=seed))),
                                ("v3", lambda seed: DrydenTurbulence(intensity="moderate", seed=seed))):
                values = [energy_error(fidelity, Air((make(seed),))) for seed in seeds]
                errors.setdefault(fidelity, {})[label] = values
                listed = ", ".join(f"{v:.2g}" for v in values)
                print(f"  {fidelity:10s} {label:36s} {max(values):.3g}  (seeds: {listed})")
        figures["energy_error_J_per_kg_100_holds"] = errors
        recording.notes.append("The previous field is a reference copy in this file (previous_modes, CosineModes),"
                               " evaluated as soarbench evaluated it: its cost and its energy error are those of"
                               " the implementation before direction groups.")
    recording.save()


if __name__ == "__main__":
    main()

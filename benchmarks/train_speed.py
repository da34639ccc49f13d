"""TD3 training speed: environment steps per second and wall time to the stop rule, both fidelities.

For each fidelity, one seed is trained with the brief protocol (``soarbench.baselines.td3.train.train_seed``, the
shipped configuration) until the stop rule fires or the cap is reached. Reported:

* ``steps/s (all)``: environment steps per wall second over the whole run (warm-up included);
* ``steps/s (learning)``: after the 1000 random warm-up steps, when every step also takes one critic
  update (and every second one an actor + target update) — the rate that decides training time;
* ``env only``: the bare environment stepping random actions, for scale;
* wall time and steps to the stop (``rule`` or ``cap``).

Run: ``.venv/bin/python benchmarks/train_speed.py [--quick] [--seed S] [--fidelity sixdof|pointmass]``.
``--quick`` caps training at 3000 steps (about 30 s per fidelity on a free core); the full run trains to
the stop rule (minutes). Numbers depend on how busy the machine is; torch runs single-threaded (as in
training). Figures and machine to ``benchmarks/results/train_speed.json``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import Recording  # noqa: E402


def env_only_rate(fidelity: str, steps: int = 2000) -> float:
    """Environment steps per second with uniformly random actions (no learning)."""
    from soarbench.env import ThermalSoaringEnv

    env = ThermalSoaringEnv(fidelity=fidelity)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        *_, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2))
        if terminated or truncated:
            env.reset(seed=0)
    return steps / (time.perf_counter() - start)


def train_rate(fidelity: str, cap: int, seed: int) -> dict[str, float | str | int]:
    """Train one seed to the stop rule or ``cap``; rates and wall time."""
    from soarbench.baselines.td3.train import TrainingConfig, train_seed

    config = TrainingConfig(fidelity=fidelity, max_steps=cap)
    marks: dict[int, float] = {}

    def report(update) -> None:
        marks[update.steps] = time.perf_counter()

    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        result = train_seed(seed, config, out, report)
        wall = time.perf_counter() - start
    first = config.learning_starts
    learning = (result.steps - first) / (marks[result.steps] - marks[first]) if first in marks and \
        result.steps > first else float("nan")
    return {"steps": result.steps, "wall_s": wall, "rate_all": result.steps / wall, "rate_learning": learning,
            "stopped_by": result.stopped_by, "eval_return": result.eval_return,
            "final_ma40": result.final_ma40}


def main() -> None:
    parser = argparse.ArgumentParser(description="TD3 training speed")
    parser.add_argument("--quick", action="store_true", help="cap training at 3000 steps")
    parser.add_argument("--cap", type=int, default=60_000, help="step cap without --quick")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fidelity", choices=("sixdof", "pointmass"), action="append")
    parser.add_argument("--out", default=None, help="JSON file (default benchmarks/results/train_speed.json)")
    args = parser.parse_args()
    with Recording("train_speed", quick=args.quick, out=args.out) as recording:
        recording.figures.update(_measure(args))
    recording.save()


def _measure(args: argparse.Namespace) -> dict:
    cap = 3000 if args.quick else args.cap
    fidelities = args.fidelity or ["sixdof", "pointmass"]
    figures: dict = {"seed": args.seed, "cap_steps": cap}
    print(f"TD3 brief protocol, seed {args.seed}, cap {cap} steps")
    print(f"{'fidelity':>9} {'env only':>9} {'steps/s all':>11} {'steps/s learning':>16} {'steps':>6} "
          f"{'wall s':>7} {'stopped_by':>10} {'eval J/kg':>9}")
    for fidelity in fidelities:
        env_rate = env_only_rate(fidelity)
        r = train_rate(fidelity, cap, args.seed)
        print(f"{fidelity:>9} {env_rate:>9.0f} {r['rate_all']:>11.0f} {r['rate_learning']:>16.0f} "
              f"{r['steps']:>6} {r['wall_s']:>7.0f} {r['stopped_by']:>10} {r['eval_return']:>9.0f}",
              flush=True)
        figures[fidelity] = {"env_only_steps_per_s": env_rate, "steps_per_s_all": r["rate_all"],
                             "steps_per_s_learning": r["rate_learning"], "steps": r["steps"], "wall_s": r["wall_s"],
                             "stopped_by": r["stopped_by"], "eval_return_J_per_kg": r["eval_return"]}
    return figures


if __name__ == "__main__":
    main()

"""Which way a trained actor (TD3's, or SAC's / PPO's) circles: the side that strategy symmetry feeds it.

Strategy symmetry [P, Sec. 4.1] feeds the agent the tau of "the side it learnt best" and mirrors its roll
on the other side. The paper's agent learnt the clockwise side (tau < 0); a retrained seed may learn the
other. So the side is measured once per actor [C]: the actor flies the paper's training flight
(:func:`soarbench.env.training_scenario`, deterministic) on the 6-DOF, and the sign of the mean tau over
the flight's second half says where the thermal lay while it circled: tau < 0 (the right wing inward)
is clockwise, tau > 0 counter-clockwise. The result is stored in the actor's manifest as
``circling_side`` with the numbers it rests on (``circling_side_evidence``), and the symmetric
controllers read it from there.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from soarbench.baselines.td3.policy import ActorPolicy, PolicyFileError, manifest_path_for

CLOCKWISE, COUNTER_CLOCKWISE = "clockwise", "counter-clockwise"
SIDES = {CLOCKWISE: -1.0, COUNTER_CLOCKWISE: +1.0}  # the sign of tau on that side [P]
SECOND_HALF_S = 50.0  # s: the mean tau is taken from here on, once the agent has found the thermal [C]


def measure_circling_side(actor: ActorPolicy, fidelity: str = "sixdof") -> dict[str, Any]:
    """Fly the training flight with ``actor``; its side and the evidence (mean tau and roll, t >= 50 s)."""
    from soarbench.env import training_scenario
    from soarbench.flight import Flight

    scenario = training_scenario()
    flight = Flight(scenario, fidelity, seed=0)
    reading = flight.reset()
    taus, rolls = [], []
    while not reading.done:
        difference = np.float64(reading.updraft_left) - np.float64(reading.updraft_right)
        theta, phi = actor.policy_map(np.array([actor.torque_scale * difference]), np.array([reading.updraft]))
        reading = flight.step((float(theta[0]), float(phi[0])))
        if reading.time >= SECOND_HALF_S and not reading.terminated:
            taus.append(reading.tau)
            rolls.append(reading.roll)
    mean_tau = float(np.mean(taus)) if taus else 0.0
    return {
        "side": CLOCKWISE if mean_tau <= 0.0 else COUNTER_CLOCKWISE,
        "evidence": {"flight": f"{scenario.name}, {fidelity}, t >= {SECOND_HALF_S:g} s",
                     "mean_tau": mean_tau, "mean_roll_deg": float(np.degrees(np.mean(rolls))) if rolls else 0.0,
                     "steps": len(taus), "end": reading.end_reason},
    }


def circling_side(manifest: dict[str, Any], where: str | Path) -> str:
    """The side recorded in an actor manifest; one-line PolicyFileError when it is missing or unknown."""
    side = manifest.get("circling_side")
    if side not in SIDES:
        raise PolicyFileError(f"{where}: strategy symmetry needs the actor's circling_side ({' or '.join(SIDES)}),"
                              f" got {side!r}; record it with python -m soarbench.baselines.td3.circling {where}")
    return str(side)


def record_circling_side(path: str | Path) -> dict[str, Any]:
    """Measure the actor at ``path`` and write ``circling_side`` into its manifest (weights untouched)."""
    manifest_path = manifest_path_for(path)
    actor = ActorPolicy.load(manifest_path, kind=None)  # TD3's, SAC's or PPO's
    fidelity = str((actor.manifest.get("training") or {}).get("fidelity", "sixdof"))
    measured = measure_circling_side(actor, fidelity)
    manifest = json.loads(manifest_path.read_text())
    manifest["circling_side"], manifest["circling_side_evidence"] = measured["side"], measured["evidence"]
    manifest_path.write_text(json.dumps(manifest, indent=2) + "\n")
    return measured


def main(argv: list[str] | None = None) -> None:
    """``python -m soarbench.baselines.td3.circling MANIFEST...``: record each actor's circling side in its manifest."""
    import sys

    paths = sys.argv[1:] if argv is None else argv
    if not paths:
        print("usage: python -m soarbench.baselines.td3.circling MANIFEST.json [...]", file=sys.stderr)
        raise SystemExit(2)
    for path in paths:
        try:
            measured = record_circling_side(path)
        except PolicyFileError as error:
            print(f"error: {error}", file=sys.stderr)
            raise SystemExit(2) from None
        evidence = measured["evidence"]
        print(f"{path}: {measured['side']} (mean tau {evidence['mean_tau']:+.2f} m/s, mean roll"
              f" {evidence['mean_roll_deg']:+.1f} deg over {evidence['steps']} steps)")


if __name__ == "__main__":
    main()

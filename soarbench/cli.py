"""The ``soarbench`` command line.

Bad input gets one line naming the field and what is allowed, and exit code 2 (no traceback).
"""

from __future__ import annotations

import math

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="soarbench: autonomous thermal-soaring benchmark.")
console = Console()


def fail(message: str) -> None:
    """Print one clear line and exit with code 2."""
    Console(stderr=True).print(f"error: {message}", highlight=False, markup=False)
    raise typer.Exit(code=2)


@app.command()
def airframe() -> None:
    """Print the glider's polar (stall, minimum sink, best L/D) for the 6-DOF trim and the 3-DOF model."""
    from soarbench.model.airframe import DEFAULT_AIRFRAME
    from soarbench.model.polar import glide_polar

    a = DEFAULT_AIRFRAME
    console.print(f"[bold]{a.name}[/bold]  m = {a.mass} kg, b = {a.span} m, S = {a.wing_area} m^2, "
                  f"AR = {a.aspect_ratio:.2f}, W/S = {a.wing_loading:.1f} N/m^2")
    console.print(f"source: {a.source}", highlight=False)
    table = Table("quantity", "6-DOF trim", "3-DOF", "difference")
    polars = [glide_polar("sixdof"), glide_polar("pointmass")]
    rows = [
        ("stall speed (m/s)", "stall_speed", 1.0),
        ("min-sink speed (m/s)", "min_sink_speed", 1.0),
        ("min-sink rate (m/s)", "min_sink_rate", 1.0),
        ("min-sink pitch (deg)", "min_sink_pitch", 180 / math.pi),
        ("best L/D", "best_glide_ratio", 1.0),
        ("best-L/D speed (m/s)", "best_glide_speed", 1.0),
    ]
    for label, field, scale in rows:
        six, three = (getattr(p, field) * scale for p in polars)
        diff = f"{100 * (three - six) / six:+.2f} %" if abs(six) > 1e-3 else f"{three - six:+.3f}"
        table.add_row(label, f"{six:.3f}", f"{three:.3f}", diff)
    console.print(table)


@app.command()
def demo(
    fidelity: str = typer.Option("sixdof", help="sixdof or pointmass"),
    pitch_deg: float = typer.Option(0.0, help="held pitch command, deg"),
    roll_deg: float = typer.Option(30.0, help="held roll command, deg"),
) -> None:
    """Fly one paper-training episode at a fixed attitude and print the energy gain."""
    from soarbench.env import PITCH_MAX, PITCH_MIN, ROLL_LIMIT, ThermalSoaringEnv, command_to_action

    if fidelity not in ("sixdof", "pointmass"):
        fail(f"--fidelity must be sixdof or pointmass, got {fidelity!r}")
    pitch, roll = math.radians(pitch_deg), math.radians(roll_deg)
    if not (math.isfinite(pitch) and PITCH_MIN <= pitch <= PITCH_MAX):
        fail(f"--pitch-deg must be in [{math.degrees(PITCH_MIN):g}, {math.degrees(PITCH_MAX):g}], got {pitch_deg}")
    if not (math.isfinite(roll) and abs(roll) <= ROLL_LIMIT):
        fail(f"--roll-deg must be in [-{math.degrees(ROLL_LIMIT):g}, {math.degrees(ROLL_LIMIT):g}], got {roll_deg}")
    env = ThermalSoaringEnv(fidelity=fidelity)
    _, info = env.reset(seed=0)
    energy0, total = info["energy"], 0.0
    action = command_to_action(np.array([pitch, roll]))
    while True:
        _, reward, terminated, truncated, info = env.step(action)
        total += reward
        if terminated or truncated:
            break
    console.print(f"{fidelity}: fixed attitude theta = {pitch_deg:g} deg, phi = {roll_deg:g} deg, "
                  f"{info['time']:.0f} s, end: {info['end_reason']}")
    console.print(f"energy gain {total:.1f} J/kg (from {energy0:.1f} J/kg), final altitude "
                  f"{info['state']['h']:.1f} m, airspeed {info['airspeed']:.2f} m/s")


def main() -> None:
    app()


if __name__ == "__main__":
    main()

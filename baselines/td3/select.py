"""Which of the trained TD3 seeds is "the" agent: the paper's selection over four initial positions.

The paper trains five agents and shows their results "at four different initial positions" (Figure 4),
then keeps "the first agent", which "had the best result" [P: Sec. 3.2]. soarbench reads the four
positions as Table 2's starts (±50, ±50) m [I] and the best result as the highest mean energy gain over
them [I]: each seed's kept actor flies the four starts of ``paper-t2`` deterministically on the plant it
was trained on, each flight scored as the report scores it (an early end charged,
:func:`soarbench.report.analysis.scored_energy_gain`), and the highest mean wins (ties: the lower seed).
Those four flights are the selection flights: the report's Table 2 marks them in-sample.

``python -m soarbench.baselines.td3.select FOLDER`` applies the rule to the ``seed_<N>.json`` actors of a training
folder and writes ``chosen.*`` (the same bytes as the winner's, so the same version) with the per-seed means.
The same rule picks the shipped SAC and PPO agents (their actors' manifests say which controller flies them).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

SELECTION_SUITE = "paper-t2"
RULE = ("best mean scored energy gain over the four starts of paper-t2 (Table 2, (±50, ±50) m), flown"
        " deterministically [P: Sec. 3.2, Figure 4 judges the five agents at four initial positions; I: which"
        " four, and the mean]")


def controller_class(kind: str) -> Any:
    """The controller class that flies an actor manifest of ``kind`` (td3-actor, sac-actor, ppo-actor)."""
    from soarbench.baselines.td3.controllers import TD3Controller
    from soarbench.baselines.td3.sb3_agents import PPOAgent, SACAgent

    classes = {cls.actor_kind: cls for cls in (TD3Controller, SACAgent, PPOAgent)}
    if kind not in classes:
        raise ValueError(f"no controller flies a {kind!r} manifest (known: {', '.join(classes)})")
    return classes[kind]


def _kind(path: Path) -> str:
    return str(json.loads(Path(path).read_text()).get("kind", "td3-actor"))


def selection_means(actor_paths: dict[int, Path], fidelity: str = "sixdof") -> dict[int, dict[str, Any]]:
    """Seed -> {"mean": J/kg, "flights": {scenario: J/kg}}: scored energy gains over the selection suite's starts."""
    from soarbench.harness.runner import EpisodeTask, run_episode
    from soarbench.report.analysis import scored_energy_gain
    from soarbench.suites import load_suite

    suite = load_suite(SELECTION_SUITE)
    means: dict[int, dict[str, Any]] = {}
    for seed, path in sorted(actor_paths.items()):
        cls = controller_class(_kind(path))
        controller = cls(policy=path)
        flights = {}
        for scenario in suite.scenarios:
            record = run_episode(EpisodeTask(suite.name, scenario, f"{cls.name}@{seed}", 0, fidelity),
                                 controller=controller)
            flights[scenario.name] = float(scored_energy_gain(record))
        means[seed] = {"mean": sum(flights.values()) / len(flights), "flights": flights}
    return means


def chosen_seed(means: dict[int, dict[str, Any]]) -> int:
    """The seed with the highest mean (ties: the lower seed)."""
    return sorted(means, key=lambda seed: (-means[seed]["mean"], seed))[0]


def write_chosen(folder: str | Path, seed: int, means: dict[int, dict[str, Any]]) -> Path:
    """Copy ``seed_<seed>.*`` to ``chosen.*`` (same weights bytes) with the rule and every seed's means."""
    folder = Path(folder)
    source = folder / f"seed_{seed}.json"
    manifest = json.loads(source.read_text())
    (folder / "chosen.safetensors").write_bytes((folder / manifest["weights"]).read_bytes())
    manifest["weights"], manifest["name"] = "chosen.safetensors", f"{controller_class(manifest['kind']).name}-chosen"
    from soarbench.suites import load_suite

    manifest["chosen"] = {"from": source.name, "seed": seed, "rule": RULE, "selection_suite": SELECTION_SUITE,
                          "selection_scenario_digests": [s.digest() for s in load_suite(SELECTION_SUITE).scenarios],
                          "selection_means_J_per_kg": {str(s): v for s, v in sorted(means.items())}}
    target = folder / "chosen.json"
    target.write_text(json.dumps(manifest, indent=2) + "\n")
    return target


def select(folder: str | Path, seeds: list[int] | None = None,
           fidelity: str | None = None) -> tuple[int, dict[int, dict[str, Any]]]:
    """Apply the rule to the ``seed_<N>.json`` actors of ``folder`` (those of ``seeds``, default every one
    there) and write ``chosen.*``; returns the chosen seed and every seed's means."""
    folder = Path(folder)
    paths = {int(p.stem.removeprefix("seed_")): p for p in folder.glob("seed_*.json")
             if p.stem.removeprefix("seed_").isdigit()}
    if seeds is not None:
        paths = {seed: path for seed, path in paths.items() if seed in seeds}
    if not paths:
        raise ValueError(f"{folder}: no seed_<N>.json actors to choose from")
    if fidelity is None:
        first = json.loads(next(iter(paths.values())).read_text())
        fidelity = str((first.get("training") or {}).get("fidelity", "sixdof"))
    means = selection_means(paths, fidelity)
    seed = chosen_seed(means)
    write_chosen(folder, seed, means)
    return seed, means


def main(argv: list[str] | None = None) -> None:
    import sys

    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m soarbench.baselines.td3.select FOLDER", file=sys.stderr)
        raise SystemExit(2)
    try:
        seed, means = select(args[0])
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        raise SystemExit(2) from None
    for s, value in sorted(means.items()):
        print(f"seed {s}: mean {value['mean']:.1f} J/kg over {len(value['flights'])} starts"
              f"{'  <- chosen' if s == seed else ''}")


if __name__ == "__main__":
    main()

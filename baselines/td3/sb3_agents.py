"""SAC and PPO (stable-baselines3) beside TD3: shipped as soarbench policy files and flown by name.

``soarbench train sb3`` writes SB3's ``model_<seed>.zip`` (read without unpickling, :mod:`soarbench.sb3`).
The shipped agents are the models' deterministic actors as plain MLPs in soarbench's policy format
(safetensors + JSON manifest, :mod:`soarbench.baselines.td3.policy`), so they load as TD3's do, never through a zip:

* SAC: ``tanh(mu(latent_pi(obs)))``, the squashed mean of its Gaussian policy, which is what SB3's
  ``predict(obs, deterministic=True)`` returns; kind ``sac-actor``; with SB3's default net_arch
  ``MLPSpec(2, (256, 256), 2, "relu", "tanh")``.
* PPO: ``clip(action_net(policy_net(obs)), -1, 1)``, its mean action clipped to the action box as
  ``predict`` clips it; kind ``ppo-actor``; with SB3's defaults ``MLPSpec(2, (64, 64), 2, "tanh", "clip")``.

SB3's ``predict`` also maps a squashed action from [-1, 1] onto the action box (here [-1, 1] too):
``-1 + 0.5 (a + 1) 2`` in float32, which can move ``a`` by one rounding step (about 6e-8). The file's
actions are the network's; each manifest records the largest difference from ``predict`` over a grid of
observations (``export_check``), and the export refuses a difference above :data:`MATCH_TOLERANCE`.

``python -m soarbench.baselines.td3.sb3_agents RUN OUT`` converts every finished seed of a training run (its
``seed_<s>_run.json`` written by :func:`soarbench.sb3.train_seed`) into ``OUT/seed_<s>.safetensors`` +
``.json`` (the training record with the training scenarios' digests, the deterministic return on the
training flight, the circling side) and copies its episode log; a seed already converted from the same
model file is skipped. ``--select`` then applies TD3's selection rule (:mod:`soarbench.baselines.td3.select`: the
best mean over Table 2's four starts) and writes ``chosen.*``; ``summary.json`` lists every seed.

Registered as the controllers ``sac`` and ``ppo`` (the chosen seed), ``sac@N`` / ``ppo@N`` (seed N) and
``sac@all`` / ``ppo@all``; ``td3-general`` and ``sac-general`` likewise, trained on the randomised distribution of
:mod:`soarbench.baselines.td3.general_training` instead of the paper's one flight.
"""

from __future__ import annotations

import csv
import json
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from soarbench.baselines.td3.controllers import POLICY_DIR, TD3Controller
from soarbench.baselines.td3.policy import MLPSpec, action_spec, build_mlp, observation_spec, save_network

KINDS = {"SAC": "sac-actor", "PPO": "ppo-actor", "TD3": "td3-actor"}
MATCH_TOLERANCE = 1e-6  # action units: the export must fly what predict flies, up to float32 rounding
_ACTIVATION_NAMES = {nn.ReLU: "relu", nn.Tanh: "tanh"}
# observations the export is checked on: tau (k = 100, m/s) and w (m/s) over the range the agents meet
CHECK_TAU = np.linspace(-150.0, 150.0, 31)
CHECK_W = np.linspace(-2.0, 9.0, 23)


class SACAgent(TD3Controller):
    """SAC's deterministic actor (``baselines/policies/sac``), flown as TD3's actor is: [tau, w] -> commands."""

    name = "sac"
    actor_kind = "sac-actor"
    policy_dir = POLICY_DIR / "sac"


class PPOAgent(TD3Controller):
    """PPO's deterministic actor (``baselines/policies/ppo``), flown as TD3's actor is: [tau, w] -> commands."""

    name = "ppo"
    actor_kind = "ppo-actor"
    policy_dir = POLICY_DIR / "ppo"


class TD3General(TD3Controller):
    """TD3 trained on the randomised distribution (``baselines/policies/td3-general``; the scenarios of
    ``policies/general-training.toml``, :mod:`soarbench.baselines.td3.general_training`), flown as TD3's actor is."""

    name = "td3-general"
    actor_kind = "td3-actor"
    policy_dir = POLICY_DIR / "td3-general"


class SACGeneral(TD3Controller):
    """SAC trained on the randomised distribution (``baselines/policies/sac-general``), flown as TD3's actor is."""

    name = "sac-general"
    actor_kind = "sac-actor"
    policy_dir = POLICY_DIR / "sac-general"


def _hidden_layers(modules: list[nn.Module], where: str) -> tuple[list[nn.Linear], str]:
    """The Linear layers of ``Linear, act, Linear, act, ...`` and the activation's name; ValueError otherwise."""
    linears = modules[0::2]
    activations = {type(m) for m in modules[1::2]}
    if (not modules or len(modules) % 2 or not all(isinstance(m, nn.Linear) for m in linears)
            or len(activations) != 1 or next(iter(activations)) not in _ACTIVATION_NAMES):
        raise ValueError(f"{where}: not Linear/activation pairs with one ReLU or Tanh activation: {modules}")
    return linears, _ACTIVATION_NAMES[next(iter(activations))]


def deterministic_actor(model: Any) -> tuple[MLPSpec, dict[str, torch.Tensor], str]:
    """The deterministic actor of an SB3 SAC, PPO or TD3 model as (spec, tensors, kind), tensors in
    :func:`soarbench.baselines.td3.policy.build_mlp`'s layout (module docstring for what each algorithm's is)."""
    from stable_baselines3.common.torch_layers import FlattenExtractor

    algo = type(model).__name__
    if algo == "SAC":
        actor = model.actor
        if actor.use_sde or not isinstance(actor.features_extractor, FlattenExtractor):
            raise ValueError("SAC: only the plain MlpPolicy (no gSDE, a flatten extractor) is exported")
        hidden, head, output = list(actor.latent_pi), actor.mu, "tanh"
    elif algo == "PPO":
        policy = model.policy
        if policy.use_sde or policy.squash_output or not isinstance(policy.pi_features_extractor, FlattenExtractor):
            raise ValueError("PPO: only the plain MlpPolicy (no gSDE, no squashing, a flatten extractor) is exported")
        hidden, head, output = list(policy.mlp_extractor.policy_net), policy.action_net, "clip"
    elif algo == "TD3":
        layers = list(model.actor.mu)
        hidden, head, output = layers[:-2], layers[-2], "tanh"
    else:
        raise ValueError(f"cannot export a {algo} model (SAC, PPO or TD3)")
    linears, activation = _hidden_layers(hidden, algo)
    spec = MLPSpec(2, tuple(layer.out_features for layer in linears), 2, activation, output)
    state: dict[str, torch.Tensor] = {}
    for j, layer in enumerate([*linears, head]):
        state[f"layers.{2 * j}.weight"] = layer.weight.detach().cpu().clone()
        state[f"layers.{2 * j}.bias"] = layer.bias.detach().cpu().clone()
    return spec, state, KINDS[algo]


def predict_difference(model: Any, module: nn.Module) -> float:
    """Largest |file action - model.predict(deterministic)| over the :data:`CHECK_TAU` x :data:`CHECK_W` grid."""
    tau, w = np.meshgrid(CHECK_TAU, CHECK_W)
    obs = np.stack([tau.ravel(), w.ravel()], axis=1).astype(np.float32)
    predicted, _ = model.predict(obs, deterministic=True)
    with torch.no_grad():
        mine = module(torch.as_tensor(obs)).numpy()
    return float(np.max(np.abs(mine.astype(np.float64) - np.asarray(predicted, dtype=np.float64))))


def deterministic_return(path: Path, scenario: Any, fidelity: str) -> tuple[float, str]:
    """The actor at ``path`` flown once on ``scenario`` through the gymnasium env (no noise): (J/kg, end reason)."""
    from soarbench.baselines.td3.policy import ActorPolicy
    from soarbench.env import ThermalSoaringEnv

    actor = ActorPolicy.load(path, kind=None)
    env = ThermalSoaringEnv(scenario=scenario, fidelity=fidelity)
    obs, _ = env.reset(seed=0)
    total = 0.0
    while True:
        action = actor.network(obs[None, :])[0]
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        if terminated or truncated:
            return total, str(info["end_reason"])


def _episodes(path: Path) -> list[dict[str, Any]]:
    with path.open(newline="") as handle:
        return [{"return_J_per_kg": float(row["return_J_per_kg"]), "last_step": int(row["last_step"]),
                 "counted": row["counted"] == "True"} for row in csv.DictReader(handle)]


def export_seed(run_dir: str | Path, seed: int, out_dir: str | Path) -> Path:
    """Convert seed ``seed`` of the ``soarbench train sb3`` run in ``run_dir`` into ``out_dir/seed_<seed>.*``
    (module docstring); returns the manifest's path."""
    from soarbench.baselines.td3.circling import record_circling_side
    from soarbench.baselines.td3.train import curve_summary
    from soarbench.env import TORQUE_SCALE
    from soarbench.sb3 import STOP_BAND, STOP_WINDOW, load_model
    from soarbench.scenarios import Scenario

    run_dir, out = Path(run_dir), Path(out_dir)
    record = json.loads((run_dir / f"seed_{seed}_run.json").read_text())
    settings, run = record["settings"], record["run"]
    model = load_model(run_dir / run["model"], settings["algo"])
    spec, state, kind = deterministic_actor(model)
    module = build_mlp(spec)
    module.load_state_dict(state, strict=True)
    difference = predict_difference(model, module)
    if not difference <= MATCH_TOLERANCE:
        raise ValueError(f"{run_dir / run['model']}: the exported actor differs from predict by {difference:g}")
    scenarios = [Scenario.from_dict(data) for data in record.get("scenarios") or ()]
    if [s.digest() for s in scenarios] != settings["training_scenario_digests"]:
        raise ValueError(f"{run_dir / f'seed_{seed}_run.json'}: its scenarios are not those it was trained on"
                         " (digests differ: another model version?)")
    one = scenarios[0] if len(scenarios) == 1 else None
    episodes = _episodes(run_dir / run["episodes_csv"])
    manifest = {
        "name": f"{settings['algo'].lower()}-seed-{seed}",
        "description": f"{settings['algo']} deterministic actor (stable-baselines3, soarbench train sb3); input"
                       " [tau, w], output [pitch, roll] in [-1, 1]",
        "observation": observation_spec(TORQUE_SCALE),
        "action": action_spec(),
        "training": {
            "algorithm": f"{settings['algo']} (stable-baselines3)", "seed": seed, "fidelity": settings["fidelity"],
            "suite": settings["suite"], "scenario": one.to_dict() if one is not None else None,
            "scenario_digest": one.digest() if one is not None else None,
            "training_scenario_digests": settings["training_scenario_digests"],
            "timesteps_budget": settings["timesteps"], "steps": run["timesteps"], "episodes": run["episodes"],
            "wall_s": run["wall_s"], "stopped_by": run["stopped_by"], "final_ma40": run["final_ma40"],
            "stop_rule": {"on": settings["stop_rule"], "window_episodes": STOP_WINDOW, "band_J_per_kg": STOP_BAND},
            "hyperparameters": settings["hyperparameters"] or "stable-baselines3 defaults",
            "model_file": run["model"], "model_version": run["version"],
            "torch": settings["torch"], "stable_baselines3": settings["stable_baselines3"],
        },
        "export_check": {"grid": f"tau {CHECK_TAU[0]:g}..{CHECK_TAU[-1]:g} m/s ({len(CHECK_TAU)}) x w "
                                 f"{CHECK_W[0]:g}..{CHECK_W[-1]:g} m/s ({len(CHECK_W)})",
                         "max_abs_action_difference_from_predict": difference},
        "training_curve": curve_summary([{**e, "counted": True} for e in episodes], [], STOP_WINDOW),
    }
    stem = out / f"seed_{seed}"
    save_network(module, spec, stem, kind, manifest)
    if one is not None:
        value, reason = deterministic_return(stem.with_suffix(".json"), one, settings["fidelity"])
        document = json.loads(stem.with_suffix(".json").read_text())
        document["training"]["final_eval_return"], document["training"]["final_eval_end"] = value, reason
        stem.with_suffix(".json").write_text(json.dumps(document, indent=2) + "\n")
        record_circling_side(stem)
    shutil.copyfile(run_dir / run["episodes_csv"], out / f"seed_{seed}_episodes.csv")
    return stem.with_suffix(".json")


def _converted(out: Path, seed: int, version: str) -> bool:
    try:
        return json.loads((out / f"seed_{seed}.json").read_text())["training"]["model_version"] == version
    except (OSError, ValueError, KeyError, TypeError):
        return False


def export_run(run_dir: str | Path, out_dir: str | Path, select: bool = False) -> dict[str, Any]:
    """Convert every finished seed of ``run_dir`` not yet in ``out_dir``; with ``select`` pick ``chosen``;
    write and return ``out_dir/summary.json``."""
    from soarbench.baselines.td3 import select as selection

    run_dir, out = Path(run_dir), Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seeds = sorted(int(p.name.removeprefix("seed_").removesuffix("_run.json")) for p in run_dir.glob("seed_*_run.json"))
    if not seeds:
        raise ValueError(f"{run_dir}: no finished seed (seed_<s>_run.json) to convert")
    results = []
    for seed in seeds:
        record = json.loads((run_dir / f"seed_{seed}_run.json").read_text())
        if not _converted(out, seed, record["run"]["version"]):
            export_seed(run_dir, seed, out)
        training = json.loads((out / f"seed_{seed}.json").read_text())["training"]
        results.append({"seed": seed, **{k: training.get(k) for k in (
            "steps", "episodes", "wall_s", "stopped_by", "final_ma40", "final_eval_return", "model_version")}})
    summary: dict[str, Any] = {"settings": record["settings"], "results": results}
    if select:
        chosen, means = selection.select(out, seeds=seeds, fidelity=record["settings"]["fidelity"])
        summary["chosen_seed"], summary["chosen_path"] = chosen, str(out / "chosen.json")
        summary["selection"] = {"rule": selection.RULE, "means_J_per_kg": {
            str(s): round(v["mean"], 2) for s, v in sorted(means.items())}}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def main(argv: list[str] | None = None) -> None:
    """``python -m soarbench.baselines.td3.sb3_agents RUN OUT [--select]``."""
    args = sys.argv[1:] if argv is None else argv
    select = "--select" in args
    paths = [a for a in args if a != "--select"]
    if len(paths) != 2:
        print("usage: python -m soarbench.baselines.td3.sb3_agents RUN_FOLDER OUT_FOLDER [--select]", file=sys.stderr)
        raise SystemExit(2)
    try:
        summary = export_run(paths[0], paths[1], select=select)
    except (ValueError, OSError) as error:
        print(f"error: {' '.join(str(error).split())}", file=sys.stderr)
        raise SystemExit(2) from None
    for row in summary["results"]:
        mark = "  <- chosen" if row["seed"] == summary.get("chosen_seed") else ""
        print(f"seed {row['seed']}: {row['steps']} steps, final MA40 {row['final_ma40']}, deterministic return"
              f" {row['final_eval_return']} J/kg{mark}")


if __name__ == "__main__":
    main()

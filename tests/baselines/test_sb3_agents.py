"""SAC and PPO beside TD3: an SB3 model's deterministic actor as a soarbench policy file, flown by name."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from soarbench.baselines.td3.controllers import DEFAULT_ACTOR
from soarbench.baselines.td3.policy import ActorPolicy, PolicyFileError, build_mlp
from soarbench.baselines.td3.sb3_agents import PPOAgent, SACAgent, deterministic_actor, export_run, predict_difference
from soarbench.env import ThermalSoaringEnv, training_scenario

TRAINING_SUITE = Path(__file__).resolve().parents[2] / "baselines" / "policies" / "paper-training.toml"


def _model(algo: str, **kwargs):
    import stable_baselines3

    return getattr(stable_baselines3, algo)("MlpPolicy", ThermalSoaringEnv(fidelity="pointmass"), seed=1,
                                            device="cpu", **kwargs)


@pytest.mark.parametrize(("algo", "activation", "output"), [("SAC", "relu", "tanh"), ("PPO", "tanh", "clip"),
                                                            ("TD3", "relu", "tanh")])
@pytest.mark.slow
def test_the_exported_actor_flies_what_predict_flies(algo, activation, output):
    model = _model(algo, policy_kwargs={"net_arch": [16, 8]})
    if algo == "PPO":  # large weights: means far outside [-1, 1], so the clip is exercised
        with torch.no_grad():
            model.policy.action_net.weight.mul_(1000.0)
    spec, state, kind = deterministic_actor(model)
    assert (spec.hidden, spec.activation, spec.output_activation, kind) == ((16, 8), activation, output,
                                                                            f"{algo.lower()}-actor")
    module = build_mlp(spec)
    module.load_state_dict(state, strict=True)
    assert predict_difference(model, module) <= 1e-6
    if algo == "PPO":
        obs = torch.tensor([[150.0, 9.0], [-150.0, -2.0]])
        with torch.no_grad():
            assert module(obs).abs().max().item() == 1.0  # clipped at the box, as predict clips


def test_a_policy_of_another_kind_is_refused_in_one_line():
    with pytest.raises(PolicyFileError, match="holds a 'td3-actor' network, expected 'sac-actor'"):
        SACAgent(policy=DEFAULT_ACTOR)
    with pytest.raises(PolicyFileError, match="expected 'ppo-actor'"):
        PPOAgent(policy=DEFAULT_ACTOR)


@pytest.mark.slow
def test_a_training_run_exports_seed_files_that_fly_and_declare_their_training(tmp_path):
    from soarbench.harness.runner import EpisodeTask, run_episode
    from soarbench.sb3 import train_sb3

    train_sb3(algo="SAC", suite=str(TRAINING_SUITE), seeds=1, timesteps=150, out=tmp_path / "run",
              fidelity="pointmass")
    summary = export_run(tmp_path / "run", tmp_path / "sac", select=True)
    manifest = json.loads((tmp_path / "sac" / "seed_0.json").read_text())
    training = manifest["training"]
    assert training["scenario_digest"] == training_scenario().digest() and training["steps"] == 150
    assert training["model_version"] == json.loads((tmp_path / "run" / "seed_0_run.json").read_text())["run"]["version"]
    assert manifest["export_check"]["max_abs_action_difference_from_predict"] <= 1e-6
    assert manifest["circling_side"] in ("clockwise", "counter-clockwise")
    assert (tmp_path / "sac" / "seed_0_episodes.csv").read_bytes() == (tmp_path / "run" / "seed_0_episodes.csv"
                                                                       ).read_bytes()
    assert summary["chosen_seed"] == 0 and json.loads((tmp_path / "sac" / "chosen.json").read_text())["name"] == \
        "sac-chosen"
    agent = SACAgent(policy=tmp_path / "sac" / "seed_0.json")
    assert agent.version == ActorPolicy.load(tmp_path / "sac" / "seed_0.json", kind="sac-actor").sha256[:12]
    record = run_episode(EpisodeTask("t", training_scenario(), "sac@0", 0, "pointmass"), controller=agent)
    assert record.status == "ok" and record.metrics["in_sample"] == 1.0
    before = (tmp_path / "sac" / "seed_0.safetensors").stat().st_mtime_ns
    export_run(tmp_path / "run", tmp_path / "sac")  # converted already from this model file: skipped
    assert (tmp_path / "sac" / "seed_0.safetensors").stat().st_mtime_ns == before


@pytest.mark.parametrize("name", ["sac", "ppo"])
def test_every_shipped_seed_flies_by_name_and_the_unsuffixed_name_is_the_selected_one(name):
    from soarbench.controllers import available_controllers, expand_population, make_controller

    cls = {"sac": SACAgent, "ppo": PPOAgent}[name]
    assert available_controllers()[name] == f"soarbench.baselines.td3.sb3_agents:{cls.__name__}"
    assert expand_population([f"{name}@all"]) == [f"{name}@{seed}" for seed in range(5)]
    agents = [make_controller(f"{name}@{seed}") for seed in range(5)]
    assert [a.name for a in agents] == [f"{name}@{seed}" for seed in range(5)] and len({a.version for a in agents}) == 5
    for seed, agent in enumerate(agents):
        manifest = agent.actor.manifest
        assert manifest["kind"] == cls.actor_kind and manifest["training"]["seed"] == seed
        assert manifest["training"]["scenario_digest"] == training_scenario().digest()
        assert training_scenario().digest() in agent.training_scenario_digests
    summary = json.loads((cls.policy_dir / "summary.json").read_text())
    means = summary["selection"]["means_J_per_kg"]
    assert summary["chosen_seed"] == int(min(means, key=lambda s: (-means[s], int(s))))  # the best mean
    chosen = make_controller(name)
    assert chosen.version == agents[summary["chosen_seed"]].version
    assert len(chosen.training_scenario_digests) == 4  # the training flight is one of Table 2's four starts


@pytest.mark.parametrize("name", ["td3-general", "sac-general"])
def test_the_general_agents_learnt_on_the_randomised_distribution_and_never_on_a_test_scenario(name):
    from soarbench.baselines.td3 import general_training
    from soarbench.baselines.td3.sb3_agents import SACGeneral, TD3General
    from soarbench.controllers import available_controllers, expand_population, make_controller
    from soarbench.suites import list_suites, load_suite

    cls = {"td3-general": TD3General, "sac-general": SACGeneral}[name]
    assert available_controllers()[name] == f"soarbench.baselines.td3.sb3_agents:{cls.__name__}"
    assert expand_population([f"{name}@all"]) == [f"{name}@{seed}" for seed in range(5)]
    training = [s.digest() for s in load_suite(str(general_training.TRAINING_FILE)).scenarios]
    tested = {s.digest() for suite in list_suites() for s in load_suite(suite).scenarios}
    agents = [make_controller(f"{name}@{seed}") for seed in range(5)]
    assert len({a.version for a in agents}) == 5
    for seed, agent in enumerate(agents):
        manifest = agent.actor.manifest
        assert manifest["kind"] == cls.actor_kind and manifest["training"]["seed"] == seed
        assert manifest["training"]["training_scenario_digests"] == training
        assert set(agent.training_scenario_digests) == set(training) and not tested & set(training)
    summary = json.loads((cls.policy_dir / "summary.json").read_text())
    means = summary["selection"]["means_J_per_kg"]
    assert summary["chosen_seed"] == int(min(means, key=lambda s: (-means[s], int(s))))
    chosen = make_controller(name)
    assert chosen.version == agents[summary["chosen_seed"]].version
    # selected on Table 2's four starts: those four are in-sample for the chosen agent, the general suite is not
    paper_t2 = {s.digest() for s in load_suite("paper-t2").scenarios}
    assert paper_t2 <= set(chosen.training_scenario_digests)
    assert not {s.digest() for s in load_suite("general").scenarios} & set(chosen.training_scenario_digests)

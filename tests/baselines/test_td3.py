"""TD3 baselines: training end to end, policy files (safe loading), symmetry, correction, controllers."""

import json
import math
import pickle
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from soarbench.baselines.td3.controllers import DEFAULT_ACTOR, TD3Controller
from soarbench.baselines.td3.optimised import (
    CORRECTION_SPEC,
    W_THRESHOLD,
    CorrectionModule,
    CorrectionNet,
    TD3Symmetry,
    best_k,
    fit_branch,
)
from soarbench.baselines.td3.policy import (
    ActorPolicy,
    MLPSpec,
    PolicyFileError,
    action_spec,
    build_mlp,
    load_network,
    observation_spec,
    save_network,
)
from soarbench.baselines.td3.train import (
    LogLinearSchedule,
    TrainingConfig,
    actor_state,
    moving_average,
    plateau_reached,
    train_td3,
)
from soarbench.env import training_scenario
from soarbench.harness.runner import EpisodeTask, run_episode
from soarbench.scenarios import StartState

# ---------------------------------------------------------------------------------------------- training


def soarbench(*args):
    return subprocess.run([sys.executable, "-m", "soarbench.cli", *args], capture_output=True, text=True,
                          timeout=600, check=False)


@pytest.mark.slow
def test_short_training_through_the_cli_writes_loadable_files(tmp_path):
    result = soarbench("train", "td3", "--seeds", "1", "--fidelity", "pointmass", "--max-steps", "300",
                       "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    assert "chosen: seed 0" in result.stdout
    for name in ("seed_0.safetensors", "seed_0.json", "seed_0_episodes.csv", "seed_0_evals.csv",
                 "chosen.safetensors", "chosen.json", "summary.json"):
        assert (tmp_path / name).is_file(), name
    rows = (tmp_path / "seed_0_episodes.csv").read_text().splitlines()
    assert rows[0].startswith("episode,first_step,last_step,return_J_per_kg") and len(rows) >= 3
    manifest = json.loads((tmp_path / "chosen.json").read_text())
    assert manifest["training"]["fidelity"] == "pointmass" and manifest["training"]["stopped_by"] == "cap"
    assert manifest["observation"]["torque_scale_k"] == 100.0
    assert manifest["circling_side"] in ("clockwise", "counter-clockwise")  # measured for strategy symmetry
    assert manifest["circling_side_evidence"]["flight"].startswith("paper-training, pointmass")
    controller = TD3Controller(tmp_path / "chosen.json")
    assert controller.version == manifest["weights_sha256"][:12]
    theta, phi = controller.policy_map(np.array([-5.0, 0.0, 5.0]), np.array([1.0, 1.0, 1.0]))
    assert theta.shape == (3,) and np.all(np.isfinite(phi))


@pytest.mark.parametrize("args, field", [
    (["td3", "--seeds", "0"], "--seeds"),
    (["td3", "--fidelity", "ninedof"], "--fidelity"),
    (["td3", "--max-steps", "-5"], "--max-steps"),
    (["correction", "--policy", "/nonexistent/actor"], "--policy"),
])
def test_bad_training_options_get_one_line_and_exit_2(args, field):
    result = soarbench("train", *args)
    assert result.returncode == 2
    assert field in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert "Traceback" not in result.stderr
    assert result.stdout.strip() == ""  # not even an empty progress bar before the error


@pytest.mark.slow
def test_training_with_updates_is_deterministic(tmp_path):
    config = TrainingConfig(learning_starts=100, batch_size=32, eval_every=100)
    hashes = []
    for run in ("a", "b"):
        summary = train_td3(seeds=(3,), fidelity="pointmass", max_steps=250, out_dir=tmp_path / run,
                            config=config)
        hashes.append(json.loads(Path(summary.chosen_path).read_text())["weights_sha256"])
    assert hashes[0] == hashes[1]


def test_stop_rule_and_schedule():
    flat = [1000.0 + 10 * math.sin(i) for i in range(79)]
    assert not plateau_reached(flat[:78]) and plateau_reached(flat)
    rising = list(np.linspace(0.0, 4000.0, 200))
    assert not plateau_reached(rising)
    assert moving_average([1, 2, 3, 4], 2).tolist() == [1.5, 2.5, 3.5]
    schedule = LogLinearSchedule(1e-2, 1e-3)
    assert schedule(1.0) == pytest.approx(1e-2) and schedule(0.0) == pytest.approx(1e-3)
    assert schedule(0.5) == pytest.approx(math.sqrt(1e-5))


# ---------------------------------------------------------------------------------------------- policy files


def _saved_actor(tmp_path, seed=0):
    """A small SB3 TD3 model (untrained) and its actor saved as a policy file."""
    from stable_baselines3 import TD3

    from soarbench.env import ThermalSoaringEnv

    model = TD3("MlpPolicy", ThermalSoaringEnv(fidelity="pointmass"),
                policy_kwargs={"net_arch": [16, 16]}, seed=seed, device="cpu", learning_starts=10)
    spec = MLPSpec(2, (16, 16), 2, "relu", "tanh")
    module = build_mlp(spec)
    module.load_state_dict(actor_state(model))
    manifest = save_network(module, spec, tmp_path / "actor", "td3-actor",
                            {"observation": observation_spec(), "action": action_spec()})
    return model, manifest


def test_save_load_gives_identical_actions(tmp_path):
    model, manifest = _saved_actor(tmp_path)
    policy = ActorPolicy.load(manifest)
    rng = np.random.default_rng(0)
    obs = np.column_stack([rng.normal(0, 20, 200), rng.uniform(-1, 8, 200)]).astype(np.float32)
    loaded = policy.actions(obs[:, 0], obs[:, 1]).astype(np.float32)
    with torch.no_grad():
        expected = model.actor(torch.as_tensor(obs)).numpy()
    np.testing.assert_array_equal(loaded, expected)  # the same network, bit for bit
    # SB3's predict() adds a float32 rescaling round trip [-1, 1] -> [-1, 1]: equal to ~1 ulp
    predicted, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(loaded, predicted, rtol=0, atol=1e-6)


class _Trap:
    """Unpickling this would create a file: proof that loading never unpickles."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def _rehash(manifest: Path) -> None:
    """Make the manifest agree with whatever the weights file now holds (an attacker's move)."""
    import hashlib

    data = json.loads(manifest.read_text())
    blob = manifest.with_name(data["weights"]).read_bytes()
    data["weights_sha256"], data["weights_bytes"] = hashlib.sha256(blob).hexdigest(), len(blob)
    manifest.write_text(json.dumps(data))


@pytest.mark.parametrize("writer", ["pickle", "torch.save"])
def test_pickle_bearing_file_is_refused_without_unpickling(tmp_path, writer):
    _, manifest = _saved_actor(tmp_path)
    weights, marker = manifest.with_suffix(".safetensors"), tmp_path / "pwned"
    if writer == "pickle":
        weights.write_bytes(pickle.dumps({"layers.0.weight": _Trap(marker)}, protocol=4))
    else:
        torch.save({"trap": _Trap(marker)}, weights)
    _rehash(manifest)  # even with a matching hash, a pickle is not weights
    with pytest.raises(ValueError, match="not safetensors") as error:
        ActorPolicy.load(manifest)
    assert "\n" not in str(error.value) and not marker.exists()


def test_truncated_file_is_refused(tmp_path):
    _, manifest = _saved_actor(tmp_path)
    weights = manifest.with_suffix(".safetensors")
    weights.write_bytes(weights.read_bytes()[:-100])
    with pytest.raises(ValueError, match="truncated"):
        ActorPolicy.load(manifest)
    _rehash(manifest)  # a consistent but cut file still fails to parse
    with pytest.raises(ValueError, match="not a valid safetensors file"):
        ActorPolicy.load(manifest)


def test_tampered_file_is_refused(tmp_path):
    _, manifest = _saved_actor(tmp_path)
    weights = manifest.with_suffix(".safetensors")
    blob = bytearray(weights.read_bytes())
    blob[-5] ^= 0x01  # one bit of one weight
    weights.write_bytes(bytes(blob))
    with pytest.raises(ValueError, match="SHA-256 .* does not match") as error:
        ActorPolicy.load(manifest)
    assert "\n" not in str(error.value)


def test_manifest_architecture_mismatch_is_refused(tmp_path):
    _, manifest = _saved_actor(tmp_path)
    data = json.loads(manifest.read_text())
    data["architecture"]["hidden"] = [32, 16]
    data["architecture"].pop("tensors")
    manifest.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="do not match the manifest's architecture"):
        ActorPolicy.load(manifest)
    data["weights"] = "../elsewhere.safetensors"
    manifest.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="plain .safetensors file name"):
        ActorPolicy.load(manifest)


def test_shipped_policies_load():
    for path in [DEFAULT_ACTOR, *sorted(DEFAULT_ACTOR.parent.glob("seed_*.json"))]:
        assert ActorPolicy.load(path).sha256
    assert len(list(DEFAULT_ACTOR.parent.glob("seed_?.json"))) == 5
    chosen = json.loads(DEFAULT_ACTOR.read_text())
    source = json.loads(DEFAULT_ACTOR.with_name(chosen["chosen"]["from"]).read_text())
    assert chosen["weights_sha256"] == source["weights_sha256"]
    CorrectionModule.load()


# ---------------------------------------------------------------------------------------------- optimised TD3


def test_symmetry_mirrors_roll_and_keeps_pitch():
    symmetric, plain = TD3Symmetry(), TD3Controller()
    tau = np.linspace(-30.0, 30.0, 61)
    tau = tau[tau != 0.0]
    w = np.full_like(tau, 1.5)
    theta, phi = symmetric.policy_map(tau, w)
    theta_m, phi_m = symmetric.policy_map(-tau, w)
    np.testing.assert_allclose(theta, theta_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(phi, -phi_m, rtol=0, atol=1e-12)
    # on the side the agent learnt (its manifest's circling_side) the wrapper is the agent itself
    left = tau < 0 if symmetric.side == "clockwise" else tau > 0
    theta_p, phi_p = plain.policy_map(tau[left], w[left])
    np.testing.assert_allclose(theta[left], theta_p, atol=1e-12)
    np.testing.assert_allclose(phi[left], phi_p, atol=1e-12)


def _constant_branch(tmp_path, name, k):
    module = build_mlp(CORRECTION_SPEC)
    with torch.no_grad():  # a constant network: k everywhere
        module.layers[-1].weight.zero_()
        module.layers[-1].bias.fill_(math.log10(k))
    manifest = {"branch": name, "transform": {"input": "log10(max(w, w_floor))", "w_floor": 1e-6,
                                              "log10_k_range": [1.0, 3.0]}}
    path = save_network(module, CORRECTION_SPEC, tmp_path / name, "correction-k", manifest)
    return CorrectionNet.load(path)


def test_correction_picks_strong_branch_at_and_above_threshold(tmp_path):
    strong, weak = _constant_branch(tmp_path, "strong", 30.0), _constant_branch(tmp_path, "weak", 600.0)
    module = CorrectionModule(strong, weak)
    w = np.array([-0.5, 0.0, 1e-8, 0.05, 0.0999, W_THRESHOLD, 0.1001, 1.0, 8.0])
    k = module.k(w)
    strong = w >= 0.1
    np.testing.assert_array_equal(module.is_strong(w), strong)
    np.testing.assert_allclose(k[strong], 30.0, rtol=1e-5)
    np.testing.assert_allclose(k[~strong], 600.0, rtol=1e-5)


def test_constant_fallback_fit():
    module, record = fit_branch([], [])
    assert record["constant_fallback"]
    with torch.no_grad():
        out = module(torch.linspace(-6, 1, 8).reshape(-1, 1))
    np.testing.assert_allclose(out.numpy(), 2.0, atol=1e-7)  # log10 k = 2: the uncorrected k = 100


def test_best_k_rule():
    k = [10.0, 100.0, 1000.0]
    assert best_k([1.0, 5.0, 3.0], k) == (100.0, True)
    assert best_k([7.0, 7.0, 7.0], k) == (100.0, False)  # uninformative, tie -> closest to 100
    assert best_k([9.0, 2.0, 9.0 - 1e-9], k)[0] == 10.0


def test_policy_maps_are_arrays_in_rad():
    from soarbench.baselines.td3.optimised import OptimisedTD3
    from soarbench.model.plant import PITCH_MAX, PITCH_MIN, ROLL_LIMIT

    tau, w = np.meshgrid(np.linspace(-20, 20, 9), np.linspace(0, 8, 5))
    for controller in (TD3Controller(), OptimisedTD3()):
        theta, phi = controller.policy_map(tau, w)
        assert theta.shape == phi.shape == tau.shape
        assert np.all((theta >= PITCH_MIN - 1e-12) & (theta <= PITCH_MAX + 1e-12))
        assert np.all(np.abs(phi) <= ROLL_LIMIT + 1e-12)


def test_copy_of_policy_elsewhere_loads(tmp_path):
    for suffix in (".json", ".safetensors"):
        shutil.copy(DEFAULT_ACTOR.with_suffix(suffix), tmp_path / f"chosen{suffix}")
    copied = load_network(tmp_path / "chosen.safetensors", kind="td3-actor")
    assert copied.sha256 == TD3Controller().actor.sha256


def _mirrored_actor(tmp_path, source=DEFAULT_ACTOR):
    """A copy of ``source`` that flies the mirror image: tau enters negated, roll leaves negated (exact); it
    circles the other way."""
    from soarbench.baselines.td3.circling import record_circling_side

    original = ActorPolicy.load(source)
    module = original.network.module
    spec = original.network.spec
    mirrored = build_mlp(spec)
    state = {name: tensor.clone() for name, tensor in module.state_dict().items()}
    state["layers.0.weight"][:, 0] *= -1.0  # the input tau
    last = f"layers.{len(spec.hidden) * 2}"
    state[f"{last}.weight"][1, :] *= -1.0  # the output roll
    state[f"{last}.bias"][1] *= -1.0
    mirrored.load_state_dict(state)
    manifest = {key: original.manifest[key] for key in ("observation", "action", "training")}
    path = save_network(mirrored, spec, tmp_path / "mirrored", "td3-actor", manifest)
    record_circling_side(path)
    return path


def test_the_learnt_side_is_measured_and_shipped_with_each_actor():
    """Seeds 2 and 3 circle counter-clockwise on the training flight; symmetry must feed them +|tau|."""
    from soarbench.baselines.td3.circling import measure_circling_side

    for seed in range(5):
        path = DEFAULT_ACTOR.with_name(f"seed_{seed}.json")
        actor = ActorPolicy.load(path)
        assert actor.manifest["circling_side"] == measure_circling_side(actor)["side"], seed
    assert [ActorPolicy.load(DEFAULT_ACTOR.with_name(f"seed_{s}.json")).manifest["circling_side"]
            for s in range(5)] == ["clockwise", "clockwise", "counter-clockwise", "counter-clockwise", "clockwise"]


def test_a_mirrored_copy_under_symmetry_flies_the_originals_symmetric_flight_to_the_bit(tmp_path):
    mirrored = _mirrored_actor(tmp_path)
    original, copy = TD3Symmetry(), TD3Symmetry(policy=mirrored)
    assert {original.side, copy.side} == {"clockwise", "counter-clockwise"}  # the copy learnt the other side
    tau, w = np.meshgrid(np.linspace(-40.0, 40.0, 81), np.linspace(-1.0, 8.0, 10))
    (theta, phi), (theta_copy, phi_copy) = original.policy_map(tau, w), copy.policy_map(tau, w)
    assert np.array_equal(theta, theta_copy)
    sided = tau != 0.0  # at tau = 0 exactly each flies its own learnt side's answer: mirror images there
    assert np.array_equal(phi[sided], phi_copy[sided]) and np.array_equal(phi[~sided], -phi_copy[~sided])
    scenario = replace(training_scenario(), start=StartState(x=-50.0, y=50.0))  # the thermal on the left
    flown = [run_episode(EpisodeTask("t", scenario, "td3-symmetry", 0, "sixdof"), controller=c)
             for c in (original, copy)]
    assert flown[0].trajectory == flown[1].trajectory and flown[0].status == "ok"


def test_symmetry_refuses_an_actor_without_a_recorded_side(tmp_path):
    mirrored = _mirrored_actor(tmp_path)
    manifest = json.loads(mirrored.read_text())
    del manifest["circling_side"]
    mirrored.write_text(json.dumps(manifest))
    with pytest.raises(PolicyFileError, match="circling_side"):
        TD3Symmetry(policy=mirrored)

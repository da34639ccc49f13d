"""A refused policy file is one line naming the file and the field, exit 2, in ``soarbench run`` and
``soarbench train``: no traceback (RecursionError, UFuncNoLoopError, a numpy ValueError naming no file)."""

import hashlib
import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from soarbench.baselines.td3.policy import MLPSpec, action_spec, build_mlp, observation_spec, save_network

REPO = Path(__file__).resolve().parents[2]


def _actor(tmp_path: Path) -> Path:
    spec = MLPSpec(2, (8,), 2, "relu", "tanh")
    return save_network(build_mlp(spec), spec, tmp_path / "actor", "td3-actor",
                        {"observation": observation_spec(), "action": action_spec()})


def _rehash(manifest: Path) -> None:
    document = json.loads(manifest.read_text())
    data = manifest.with_suffix(".safetensors").read_bytes()
    document["weights_sha256"], document["weights_bytes"] = hashlib.sha256(data).hexdigest(), len(data)
    manifest.write_text(json.dumps(document))


def flipped_byte(manifest: Path) -> str:
    weights = manifest.with_suffix(".safetensors")
    data = bytearray(weights.read_bytes())
    data[-3] ^= 0x01
    weights.write_bytes(bytes(data))
    return "SHA-256"


def wrong_hash(manifest: Path) -> str:
    document = json.loads(manifest.read_text())
    document["weights_sha256"] = "0" * 64
    manifest.write_text(json.dumps(document))
    return "SHA-256"


def pickle_inside(manifest: Path) -> str:
    manifest.with_suffix(".safetensors").write_bytes(pickle.dumps({"w": [1.0, 2.0]}, protocol=2))
    _rehash(manifest)
    return "pickle"


def deep_nested(manifest: Path) -> str:
    document = manifest.read_text()
    manifest.write_text(document[:-2] + ', "notes": ' + "[" * 100_000 + "]" * 100_000 + "}")
    return "nested"


def mistyped(manifest: Path) -> str:
    document = json.loads(manifest.read_text())
    document["action"]["pitch_cmd_rad"] = ["low", "high"]
    manifest.write_text(json.dumps(document))
    return "action.pitch_cmd_rad"


def mistyped_architecture(manifest: Path) -> str:
    document = json.loads(manifest.read_text())
    document["architecture"]["hidden"] = [{"size": 8}]
    manifest.write_text(json.dumps(document))
    return "architecture.hidden[0]"


DAMAGES = [flipped_byte, wrong_hash, pickle_inside, deep_nested, mistyped, mistyped_architecture]


def _one_line(result, *words):
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2, result.stderr[-3000:]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr[-3000:]
    for word in words:
        assert word in lines[0], lines[0]


@pytest.mark.slow
@pytest.mark.parametrize("damage", DAMAGES, ids=lambda f: f.__name__)
def test_run_refuses_a_damaged_policy_in_one_line_naming_the_file(tmp_path, damage):
    manifest = _actor(tmp_path)
    field = damage(manifest)
    result = subprocess.run(
        [sys.executable, "-m", "soarbench.cli", "run", "--suite", "paper-t5", "--controller",
         "tests.harness.faulty_controllers:td3_from_test_policy", "--results", str(tmp_path / "r"),
         "--fidelity", "pointmass"],
        capture_output=True, text=True, cwd=REPO, timeout=600,
        # the controller reads a policy outside its module's folder: the host may read it only when told so
        env=dict(os.environ, SOARBENCH_TEST_POLICY=str(manifest), SOARBENCH_HOST_READABLE=str(tmp_path)))
    _one_line(result, "actor.", field)
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
@pytest.mark.parametrize("damage", [deep_nested, mistyped], ids=lambda f: f.__name__)
def test_train_refuses_a_damaged_policy_in_one_line_naming_the_file(tmp_path, damage):
    manifest = _actor(tmp_path)
    field = damage(manifest)
    result = subprocess.run(
        [sys.executable, "-m", "soarbench.cli", "train", "correction", "--policy", str(manifest),
         "--out", str(tmp_path / "out")], capture_output=True, text=True, cwd=REPO, timeout=600)
    _one_line(result, "actor.json", field)

"""``soarbench train td3 --resume``: a seed finished with the same configuration is kept, any other retrains."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from soarbench.baselines.td3 import train as train_module
from soarbench.baselines.td3.policy import MLPSpec, action_spec, build_mlp, observation_spec, save_network
from soarbench.baselines.td3.train import TrainingConfig, finished_seed, train_td3
from soarbench.env import training_scenario

CONFIG = TrainingConfig(fidelity="pointmass", max_steps=300)


def _finished(folder: Path, seed: int, config: TrainingConfig = CONFIG, **training) -> Path:
    """A seed's files as train_seed leaves them (an untrained actor, with its record)."""
    spec = MLPSpec(2, (8,), 2, "relu", "tanh")
    record = {"seed": seed, "fidelity": config.fidelity, "config": config.to_dict(),
              "scenario_digest": training_scenario().digest(), "steps": 300, "episodes": 3, "wall_s": 2.0,
              "stopped_by": "cap", "final_ma40": None, "kept": "best", "kept_step": 200, "kept_eval_return": 12.5,
              "final_eval_return": 10.0, **training}
    path = save_network(build_mlp(spec), spec, folder / f"seed_{seed}", "td3-actor",
                        {"observation": observation_spec(), "action": action_spec(), "training": record})
    manifest = json.loads(path.read_text())
    manifest["circling_side"] = "clockwise"
    path.write_text(json.dumps(manifest))
    for log in ("episodes", "evals"):
        (folder / f"seed_{seed}_{log}.csv").write_text("step\n")
    return path


def _no_training(*args, **kwargs):
    raise AssertionError("a finished seed was trained again")


def test_a_finished_seed_is_kept_with_its_recorded_result(tmp_path, monkeypatch):
    _finished(tmp_path, 0)
    monkeypatch.setattr(train_module, "train_seed", _no_training)
    summary = train_td3(seeds=(0,), fidelity="pointmass", max_steps=300, out_dir=tmp_path, config=CONFIG,
                        resume=True)
    (result,) = summary.results
    assert (result.seed, result.steps, result.eval_return, result.eval_step, result.wall_s) == (0, 300, 12.5, 200, 2.0)
    assert summary.chosen_seed == 0 and (tmp_path / "chosen.json").is_file()
    assert set(summary.selection["means_J_per_kg"]) == {"0"}


@pytest.mark.parametrize("change", ["config", "digest", "side", "log", "weights"])
def test_a_seed_of_another_run_or_left_unfinished_trains_again(tmp_path, change):
    path = _finished(tmp_path, 1, config=TrainingConfig(fidelity="pointmass", max_steps=300, batch_size=32)
                     if change == "config" else CONFIG,
                     **({"scenario_digest": "0123456789abcdef"} if change == "digest" else {}))
    assert change in ("config", "digest") or finished_seed(tmp_path, 1, CONFIG) is not None
    if change == "side":
        manifest = json.loads(path.read_text())
        del manifest["circling_side"]
        path.write_text(json.dumps(manifest))
    elif change == "log":
        (tmp_path / "seed_1_evals.csv").unlink()  # written last: the run died before
    elif change == "weights":
        data = bytearray(path.with_suffix(".safetensors").read_bytes())
        data[-1] ^= 1
        path.with_suffix(".safetensors").write_bytes(bytes(data))
    assert finished_seed(tmp_path, 1, CONFIG) is None


def test_without_resume_every_seed_trains(tmp_path, monkeypatch):
    _finished(tmp_path, 0)
    trained = []

    def train_seed(seed, config, out, progress):
        trained.append(seed)
        raise RuntimeError("stop here")

    monkeypatch.setattr(train_module, "train_seed", train_seed)
    with pytest.raises(RuntimeError, match="stop here"):
        train_td3(seeds=(0,), fidelity="pointmass", max_steps=300, out_dir=tmp_path, config=CONFIG)
    assert trained == [0]


def test_resume_without_out_is_one_line(tmp_path):
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-m", "soarbench.cli", "train", "td3", "--resume"], capture_output=True,
                         text=True, cwd=tmp_path, timeout=300)
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert run.returncode == 2 and len(lines) == 1 and "--resume needs --out" in lines[0], run.stderr

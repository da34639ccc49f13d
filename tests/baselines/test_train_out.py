"""Where ``soarbench train`` writes without ``--out``: a new folder under the working directory."""

from datetime import UTC, datetime
from pathlib import Path
from types import SimpleNamespace

from soarbench import baselines
from soarbench.baselines.td3 import commands
from soarbench.baselines.td3 import optimised as optimised_module
from soarbench.baselines.td3 import train as train_module

PACKAGE = Path(baselines.__file__).resolve().parent


def _fake_training(seen):
    def train_td3(*, out_dir, **options):
        seen.append(Path(out_dir))
        return SimpleNamespace(wall_s=0.0, table=lambda: "", chosen_seed=0, chosen_path=Path(out_dir) / "chosen.json")
    return train_td3


def test_train_td3_defaults_to_a_new_folder_under_the_working_directory(tmp_path, monkeypatch):
    seen = []
    monkeypatch.setattr(train_module, "train_td3", _fake_training(seen))
    monkeypatch.chdir(tmp_path)
    commands.train_td3_command(seeds=1, max_steps=10)
    commands.train_td3_command(seeds=1, max_steps=10, out="mine")
    default, explicit = seen
    assert default.parent == tmp_path / "policies" and default.name.startswith("td3-")
    assert PACKAGE not in default.parents  # never the shipped policies
    assert explicit == Path("mine")


def test_train_correction_defaults_outside_the_package(tmp_path, monkeypatch):
    seen = []

    def train_correction(*, out_dir, **options):
        seen.append(Path(out_dir))
        return SimpleNamespace(starts=0, informative=0, strong_pairs=0, weak_pairs=0, wall_s=0.0,
                               strong_path="s", weak_path="w", sweep_csv="c")

    monkeypatch.setattr(optimised_module, "train_correction", train_correction)
    monkeypatch.chdir(tmp_path)
    commands.train_correction_command()
    assert seen[0].parent == tmp_path / "policies" and seen[0].name.startswith("correction-")


def test_an_existing_default_folder_is_never_reused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    moment = datetime(2026, 1, 2, 3, 4, 5, tzinfo=UTC)
    first = commands.default_out_dir("td3", now=moment)
    assert first == tmp_path / "policies" / "td3-20260102-030405"
    first.mkdir(parents=True)
    assert commands.default_out_dir("td3", now=moment) == tmp_path / "policies" / "td3-20260102-030405-2"

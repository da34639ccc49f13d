"""The env id's version and the package version.

``soarbench/ThermalSoaring-v1`` is model v2's env; v0 (before model v2) is refused by gymnasium with one
line naming v1, through ``gym.make`` and ``gym.make_vec`` alike. The package version is written once, in
pyproject.toml, and ``soarbench.__version__`` / ``soarbench --version`` read it from the installed metadata.
"""

from __future__ import annotations

import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

import gymnasium as gym
import pytest
from gymnasium.error import DeprecatedEnv

import soarbench
from soarbench.env import ThermalSoaringEnv, ThermalSoaringVectorEnv

ROOT = Path(__file__).resolve().parents[1]
SOARBENCH = Path(sys.executable).with_name("soarbench")


def test_v1_is_the_registered_id_of_both_envs():
    assert soarbench.ENV_ID == "soarbench/ThermalSoaring-v1"
    spec = gym.spec("soarbench/ThermalSoaring-v1")
    assert spec.entry_point == "soarbench.env:ThermalSoaringEnv"
    assert spec.vector_entry_point == "soarbench.env:ThermalSoaringVectorEnv"
    assert spec.max_episode_steps is None  # the scenario's horizon ends an episode
    assert not [env_id for env_id in gym.registry if env_id.startswith("soarbench/") and env_id.endswith("-v0")]


def test_v1_makes_both_envs():
    env = gym.make("soarbench/ThermalSoaring-v1", fidelity="pointmass")
    try:
        assert isinstance(env.unwrapped, ThermalSoaringEnv)
    finally:
        env.close()
    envs = gym.make_vec("soarbench/ThermalSoaring-v1", num_envs=2, vectorization_mode="vector_entry_point",
                        fidelity="pointmass")
    try:
        assert isinstance(envs.unwrapped, ThermalSoaringVectorEnv)
    finally:
        envs.close()


@pytest.mark.parametrize("make", [
    lambda: gym.make("soarbench/ThermalSoaring-v0"),
    lambda: gym.make("soarbench/ThermalSoaring-v0", fidelity="pointmass"),
    lambda: gym.make_vec("soarbench/ThermalSoaring-v0", num_envs=2, vectorization_mode="vector_entry_point"),
], ids=["make", "make-with-kwargs", "make_vec"])
def test_v0_is_refused_in_one_line_naming_v1(make):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # gymnasium's own "out of date" warning beside it
        with pytest.raises(DeprecatedEnv) as refused:
            make()
    message = str(refused.value)
    assert "\n" not in message
    assert "soarbench/ThermalSoaring-v1" in message and "v0" in message


def test_the_env_docstring_has_a_version_history_of_both_ids():
    history = ThermalSoaringEnv.__doc__.split("## Version History", 1)[1]
    assert "* v0:" in history and "* v1" in history and "model v2" in history


def _pyproject_version() -> str:
    with open(ROOT / "pyproject.toml", "rb") as file:
        return tomllib.load(file)["project"]["version"]


def test_the_package_version_is_pyprojects():
    assert _pyproject_version() == "0.2.0"
    # the installed metadata (stale after an edit of pyproject.toml until `make venv` reinstalls)
    assert soarbench.__version__ == _pyproject_version()


def test_soarbench_version_prints_it():
    done = subprocess.run([str(SOARBENCH), "--version"], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"soarbench {_pyproject_version()}"


def test_the_version_falls_back_to_the_checkouts_pyproject_outside_an_installation(monkeypatch):
    import importlib.metadata

    def not_installed(name: str) -> str:
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "version", not_installed)
    assert soarbench._package_version() == _pyproject_version()


def test_the_changelog_names_this_version():
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert f"## {_pyproject_version()}" in changelog
    for category in ("Breaking Changes", "New Features", "Bug Fixes", "Documentation", "Others"):
        assert f"### {category}" in changelog

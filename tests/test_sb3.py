"""The SB3/gymnasium adapter: from_policy, from_sb3 (without unpickling), sb3:ALGO:PATH in the harness,
``soarbench train sb3`` and the README's SB3 section through the installed command (tiny budgets)."""

import base64
import json
import shlex
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from soarbench.controllers import (
    Observation,
    PolicyController,
    file_version,
    from_policy,
    from_sb3,
    make_controller,
    parameters_version,
)
from soarbench.env import action_to_command
from soarbench.harness.records import Status
from soarbench.harness.runner import EpisodeTask, run_episode
from soarbench.sb3 import load_model, plateau_reached
from soarbench.scenarios import load_suite
from tests.test_readme import code_blocks, section, soarbench

BUDGET = ("--seeds", "1", "--timesteps", "200", "--fidelity", "pointmass")


def _observation(tau: float, updraft: float) -> Observation:
    return Observation(time=0.0, tau=tau, updraft=updraft, updraft_left=0.0, updraft_right=0.0, airspeed=8.0,
                       altitude=100.0, x=0.0, y=0.0, roll=0.0, pitch=0.0, heading=0.0, climb_rate=0.0,
                       energy_rate=0.0, energy=1013.0)


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """`soarbench train sb3` through the installed command, SAC, 1 seed, 200 steps, point mass."""
    out = tmp_path_factory.mktemp("sb3")
    run = soarbench("train", "sb3", "--algo", "SAC", "--suite", "paper-t2", *BUDGET, "--out", "runs", cwd=out)
    assert "model_0.zip" in run.stdout
    return out / "runs"


def test_from_policy_feeds_the_env_observation_and_maps_actions_like_the_env():
    seen = []

    def policy(obs):
        seen.append(obs)
        return np.array([0.5, -2.0])  # roll beyond the box: clipped as the env clips it

    controller = from_policy(policy, name="half", version="1")
    command = controller.act(_observation(-12.5, 3.25))
    assert seen[0].dtype == np.float32 and seen[0].tolist() == [-12.5, 3.25]
    np.testing.assert_array_equal(command, action_to_command(np.array([0.5, -1.0])))
    with pytest.raises(ValueError, match="finite"):
        from_policy(lambda obs: [np.nan, 0.0], name="nan", version="1").act(_observation(0.0, 0.0))


def test_from_policy_version_hashes_the_parameters_and_is_required_otherwise():
    weights = {"w": np.arange(4.0), "b": np.zeros(2)}
    v1 = from_policy(lambda obs: [0, 0], name="p", parameters=weights).version
    assert v1 == parameters_version(dict(weights)) and len(v1) == 16
    assert from_policy(lambda obs: [0, 0], name="p", parameters={**weights, "b": np.ones(2)}).version != v1
    with pytest.raises(ValueError, match="give version"):
        from_policy(lambda obs: [0, 0], name="p")


def test_train_writes_models_and_manifest(trained):
    manifest = json.loads((trained / "manifest.json").read_text())
    assert manifest["algo"] == "SAC" and manifest["suite"] == "paper-t2" and manifest["fidelity"] == "pointmass"
    (seed,) = manifest["seeds"]
    assert seed["timesteps"] == 200 and seed["stopped_by"] == "budget" and seed["episodes"] > 0
    assert seed["version"] == file_version(trained / "model_0.zip")


def test_from_sb3_acts_as_the_model_and_versions_by_file_hash(trained):
    import stable_baselines3

    path = trained / "model_0.zip"
    controller = from_sb3(path, algo="SAC")
    assert isinstance(controller, PolicyController) and controller.name == "sb3-sac-model_0"
    assert controller.version == file_version(path)
    model = stable_baselines3.SAC.load(path, device="cpu")
    for tau, w in [(-30.0, 4.0), (12.0, 0.5), (0.0, 8.0)]:
        action, _ = model.predict(np.array([tau, w], dtype=np.float32), deterministic=True)
        np.testing.assert_array_equal(controller.act(_observation(tau, w)), action_to_command(action))
    with pytest.raises(ValueError, match="cannot load as PPO"):
        load_model(path, "PPO")


def test_loading_a_model_never_unpickles_its_blobs(trained, tmp_path):
    """A .zip whose pickled entry would write a file: SB3's own load runs it, soarbench's does not."""
    import cloudpickle
    import stable_baselines3

    marker = tmp_path / "pwned"

    class Trap:
        def __reduce__(self):
            return (Path.touch, (marker,))

    trapped = tmp_path / "trapped.zip"
    with zipfile.ZipFile(trained / "model_0.zip") as source, zipfile.ZipFile(trapped, "w") as target:
        for item in source.infolist():
            payload = source.read(item.filename)
            if item.filename == "data":
                data = json.loads(payload)
                data["lr_schedule"][":serialized:"] = base64.b64encode(cloudpickle.dumps(Trap())).decode()
                payload = json.dumps(data).encode()
            target.writestr(item, payload)
    from_sb3(trapped, algo="SAC").act(_observation(0.0, 1.0))
    assert not marker.exists()
    try:
        stable_baselines3.SAC.load(trapped, device="cpu")
    except Exception:  # lr_schedule became None: whether SB3 copes or not, the blob has run
        pass
    assert marker.exists()  # the trap is real: the test above can fail


def test_harness_flies_an_sb3_spec(trained):
    spec = f"sb3:SAC:{trained / 'model_0.zip'}"
    assert make_controller(spec).version == file_version(trained / "model_0.zip")
    scenario = load_suite("paper-t2").scenarios[0]
    record = run_episode(EpisodeTask("paper-t2", scenario, spec, 0, "pointmass"))
    assert record.status in (Status.OK, Status.TERMINATED) and record.controller_version == file_version(
        trained / "model_0.zip")


def test_stop_rule_is_the_papers_plateau():
    flat = [500.0 + 40 * np.sin(i) for i in range(79)]
    assert plateau_reached(flat) and not plateau_reached(flat[:78])
    assert not plateau_reached([10.0 * i for i in range(200)])  # still improving


def test_train_bad_options_are_one_line_exit_2(tmp_path):
    for args, field in ((("--algo", "DQN"), "--algo"), (("--timesteps", "0"), "--timesteps"),
                        (("--suite", "nope"), "nope")):
        run = soarbench("train", "sb3", *args, "--out", "o", cwd=tmp_path, check=False)
        assert run.returncode == 2 and field in run.stderr and len(run.stderr.strip().splitlines()) == 1
        assert run.stdout.strip() == ""  # the line on stderr is all there is


def test_readme_sb3_section_runs_through_the_installed_command(tmp_path):
    shell, python = code_blocks(section("SB3 (stable-baselines3)")), code_blocks(section("SB3 (stable-baselines3)"),
                                                                                  "python")
    (commands,), (snippet,) = shell, python
    lines = [shlex.split(line) for line in commands.splitlines() if line.strip()]
    assert len(lines) + len(snippet.splitlines()) <= 10
    for argv in lines:
        assert argv[0] == "soarbench"
        args = argv[1:]
        if args[:2] == ["train", "sb3"]:  # the README's budget, shrunk to a test's
            for option in ("--seeds", "--timesteps"):
                i = args.index(option)
                del args[i:i + 2]
            args += list(BUDGET)
        elif args[0] == "run":
            args += ["--fidelity", "pointmass"]
        soarbench(*args, cwd=tmp_path)
    assert (tmp_path / "runs" / "sac" / "model_0.zip").is_file()
    check = snippet + "\nprint(controller.name, controller.version)\n"
    result = subprocess.run([sys.executable, "-c", check], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["sb3-sac-model_0", file_version(tmp_path / "runs" / "sac" / "model_0.zip")]
    table = soarbench("results", "results", cwd=tmp_path).stdout
    assert "sb3:SAC:runs/sac/model_0.zip" in table

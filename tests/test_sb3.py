"""The SB3/gymnasium adapter: from_policy, from_sb3 (without unpickling), sb3:ALGO:PATH in the harness,
``soarbench train sb3`` and the README's SB3 section through the installed command (tiny budgets)."""

import base64
import csv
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
from soarbench.harness.store import ResultStore
from soarbench.report.build import read_learning_curves
from soarbench.sb3 import load_model, plateau_reached
from soarbench.suites import load_suite
from tests.test_readme import code_blocks, section, soarbench

BUDGET = ("--seeds", "1", "--timesteps", "200", "--fidelity", "pointmass")


def _observation(tau: float, updraft: float) -> Observation:
    return Observation(time=0.0, tau=tau, updraft=updraft, updraft_left=0.0, updraft_right=0.0, airspeed=8.0,
                       altitude=100.0, x=0.0, y=0.0, roll=0.0, pitch=0.0, heading=0.0, climb_rate=0.0,
                       energy_rate=0.0, energy=1013.0)


@pytest.fixture(scope="module")
def training_run(tmp_path_factory) -> tuple[Path, str]:
    """`soarbench train sb3` through the installed command, SAC, 1 seed, 200 steps, point mass: (folder, stdout)."""
    out = tmp_path_factory.mktemp("sb3")
    run = soarbench("train", "sb3", "--algo", "SAC", "--suite", "paper-t2", *BUDGET, "--out", "runs", cwd=out)
    assert "model_0.zip" in run.stdout
    return out / "runs", run.stdout


@pytest.fixture(scope="module")
def trained(training_run) -> Path:
    return training_run[0]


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
    with pytest.raises(ValueError, match="holds a SAC model, asked to load it as PPO"):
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
    (tmp_path / "unknown.yaml").write_text("SAC:\n  batch_size: 64\n  n_timesteps: 1000\n")
    (tmp_path / "seed.yaml").write_text("SAC:\n  seed: 3\n")
    (tmp_path / "code.yaml").write_text("SAC:\n  policy_kwargs: \"dict(net_arch=__import__('os').getcwd())\"\n")
    for args, field in ((("--algo", "DQN"), "--algo"), (("--timesteps", "0"), "--timesteps"),
                        (("--suite", "nope"), "nope"), (("-j", "0"), "-j/--jobs"), (("--eval-suite", "nope"), "nope"),
                        (("--hyperparams", "unknown.yaml"), "unknown SAC hyperparameter(s) 'n_timesteps'"),
                        (("--hyperparams", "seed.yaml"), "'seed'"), (("--hyperparams", "missing.yaml"), "no such file"),
                        (("--hyperparams", "code.yaml"), "net_arch must be a literal")):
        run = soarbench("train", "sb3", *args, "--out", "o", cwd=tmp_path, check=False)
        assert run.returncode == 2 and field in run.stderr and len(run.stderr.strip().splitlines()) == 1
        assert run.stdout.strip() == ""  # the line on stderr is all there is


def test_readme_sb3_section_runs_through_the_installed_command(tmp_path):
    text = section("Train and evaluate an SB3 agent")
    shell, python = code_blocks(text), code_blocks(text, "python")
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
    assert "sb3-sac-model_0" in table  # the file flown by sb3:ALGO:PATH is stored under the model's name


def _member(path: Path, name: str) -> bytes:
    with zipfile.ZipFile(path) as archive:
        return archive.read(name)


def test_training_logs_every_episode_in_the_reports_learning_curve_format(trained):
    """A per-episode CSV per seed, the TD3 trainer's format, which the report reads."""
    curves, problems, _ = read_learning_curves(trained)
    assert problems == [] and [curve.seed for curve in curves] == [0]
    with (trained / "seed_0_episodes.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    (seed,) = json.loads((trained / "manifest.json").read_text())["seeds"]
    assert seed["episodes_csv"] == "seed_0_episodes.csv" and len(rows) == seed["episodes"] == len(curves[0].steps)
    np.testing.assert_array_equal(curves[0].returns, [float(row["return_J_per_kg"]) for row in rows])
    # the episodes tile the steps: each starts after the last one's end
    assert [int(row["first_step"]) for row in rows] == [1] + [int(row["last_step"]) + 1 for row in rows[:-1]]
    assert all(int(r["length_steps"]) == int(r["last_step"]) - int(r["first_step"]) + 1 for r in rows)
    assert all(-2000 < float(row["return_J_per_kg"]) < 2000 for row in rows)  # J/kg, not a sum over seeds


def test_training_names_its_suite_and_the_out_of_sample_command(training_run):
    """The training suite, its digests in the manifest, a disjoint evaluation suite and its command."""
    folder, stdout = training_run
    manifest = json.loads((folder / "manifest.json").read_text())
    digests = [scenario.digest() for scenario in load_suite("paper-t2").scenarios]
    assert manifest["training_scenario_digests"] == digests
    assert manifest["scenarios"] == list(load_suite("paper-t2").names)
    assert not set(digests) & {scenario.digest() for scenario in load_suite("general").scenarios}
    lines = stdout.splitlines()
    assert any(line.startswith("trained on suite paper-t2: 4 scenario(s)") for line in lines)
    assert any(line.startswith("evaluate out of sample on suite general") for line in lines)
    command = "soarbench run --suite general --controller sb3:SAC:runs/model_0.zip --fidelity pointmass"
    assert lines[-1].strip() == command


def test_sb3_model_flown_off_its_training_fidelity_is_marked(trained, tmp_path):
    """The manifest beside the model says pointmass; flown on the 6-DOF, every record is marked."""
    spec = f"sb3:SAC:{trained / 'model_0.zip'}"
    for fidelity in ("pointmass", "sixdof"):
        soarbench("run", "--suite", "paper-t2", "--controller", spec, "--fidelity", fidelity, "--results", "res",
                  cwd=tmp_path)
    records = ResultStore(str(tmp_path / "res")).records()
    assert len(records) == 8
    assert {(r.fidelity, r.metrics["off_training_fidelity"]) for r in records} == {("pointmass", 0.0), ("sixdof", 1.0)}
    assert from_sb3(trained / "model_0.zip").trained_fidelities == ("pointmass",)
    alone = tmp_path / "alone" / "model_0.zip"  # no manifest beside it: it claims nothing
    alone.parent.mkdir()
    alone.write_bytes((trained / "model_0.zip").read_bytes())
    assert not hasattr(from_sb3(alone), "trained_fidelities")


def test_sb3_model_flown_on_its_training_suite_is_in_sample_and_elsewhere_not(trained, tmp_path):
    """The records of a model on the scenarios it was trained on are marked in-sample."""
    spec = f"sb3:SAC:{trained / 'model_0.zip'}"
    for suite in ("paper-t2", "paper-t5"):  # trained on paper-t2
        soarbench("run", "--suite", suite, "--controller", spec, "--fidelity", "pointmass", "--results", "res",
                  cwd=tmp_path)
    rows = [json.loads(line) for line in soarbench("results", "res", "--json", cwd=tmp_path).stdout.splitlines()]
    assert {(row["suite"], row["in_sample"]) for row in rows} == {("paper-t2", True), ("paper-t5", False)}
    table = soarbench("results", "res", cwd=tmp_path).stdout
    assert "§" in table  # the in-sample mark on the paper-t2 row


def test_a_model_loaded_as_another_algorithm_is_one_line(tmp_path):
    """A model loaded as another algorithm is refused in one line naming both, from Python and the CLI."""
    import stable_baselines3

    from soarbench.env import ThermalSoaringEnv

    env = ThermalSoaringEnv(fidelity="pointmass")
    stable_baselines3.PPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=0, device="cpu").save(tmp_path / "ppo.zip")
    stable_baselines3.TD3("MlpPolicy", env, seed=0, device="cpu").save(tmp_path / "td3.zip")
    with pytest.raises(ValueError, match="ppo.zip holds a PPO model, asked to load it as SAC"):
        from_sb3(tmp_path / "ppo.zip", algo="SAC")
    with pytest.raises(ValueError, match="td3.zip holds a TD3 model, asked to load it as PPO"):
        from_sb3(tmp_path / "td3.zip", algo="PPO")
    assert from_sb3(tmp_path / "ppo.zip", algo="PPO").name == "sb3-ppo-ppo"
    run = soarbench("run", "--suite", "paper-t2", "--controller", "sb3:SAC:ppo.zip", "--fidelity", "pointmass",
                    cwd=tmp_path, check=False)
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert "holds a PPO model, asked to load it as SAC" in run.stderr and "Traceback" not in run.stderr


def test_seeds_train_alike_whatever_the_jobs(trained, tmp_path):
    """-j 2 trains seeds 0 and 1 in worker processes; seed 0 is the fixture's in-process seed 0.

    Compared: the weights and optimiser states in the .zip and the episode log. The .zip's ``data``
    entry holds SB3's wall-clock start time, so its bytes differ between any two runs, even at one -j.
    """
    soarbench("train", "sb3", "--algo", "SAC", "--suite", "paper-t2", "--seeds", "2", "--timesteps", "200",
              "--fidelity", "pointmass", "-j", "2", "--out", "par", cwd=tmp_path)
    par = tmp_path / "par"
    for member in ("policy.pth", "actor.optimizer.pth", "critic.optimizer.pth", "ent_coef_optimizer.pth"):
        assert _member(par / "model_0.zip", member) == _member(trained / "model_0.zip", member), member
    assert (par / "seed_0_episodes.csv").read_bytes() == (trained / "seed_0_episodes.csv").read_bytes()
    assert _member(par / "model_1.zip", "policy.pth") != _member(par / "model_0.zip", "policy.pth")
    assert [s["seed"] for s in json.loads((par / "manifest.json").read_text())["seeds"]] == [0, 1]


def test_hyperparameter_file_is_used_and_recorded(tmp_path):
    """--hyperparams (rl-zoo style YAML) reaches SB3's constructor and manifest.json; and an evaluation
    suite holding training scenarios is said to."""
    import torch

    (tmp_path / "hp.yaml").write_text("SAC:\n  learning_rate: 3e-4\n  batch_size: 32\n  learning_starts: 50\n"
                                      "  policy_kwargs: \"dict(net_arch=[16, 16], activation_fn=nn.Tanh)\"\n"
                                      "PPO:\n  n_steps: 64\n")
    run = soarbench("train", "sb3", "--algo", "SAC", "--suite", "paper-t2", "--seeds", "1", "--timesteps", "100",
                    "--fidelity", "pointmass", "--hyperparams", "hp.yaml", "--eval-suite", "paper", "--out", "hp",
                    cwd=tmp_path)
    manifest = json.loads((tmp_path / "hp" / "manifest.json").read_text())
    assert manifest["hyperparameters_file"] == "hp.yaml"
    assert manifest["hyperparameters"] == {"learning_rate": 3e-4, "batch_size": 32, "learning_starts": 50,
                                           "policy_kwargs": {"net_arch": [16, 16], "activation_fn": "Tanh"}}
    model = load_model(tmp_path / "hp" / "model_0.zip", "SAC")
    assert model.batch_size == 32 and model.learning_starts == 50 and model.learning_rate == 3e-4
    layers = list(model.actor.latent_pi)
    assert [m.out_features for m in layers if isinstance(m, torch.nn.Linear)] == [16, 16]
    assert any(isinstance(m, torch.nn.Tanh) for m in layers)
    warning = next(line for line in run.stdout.splitlines() if line.startswith("warning:"))
    assert "paper is not disjoint" in warning and all(name in warning for name in load_suite("paper-t2").names)


def test_action_noise_comes_from_rl_zoo_keys_for_off_policy_algorithms(tmp_path):
    """noise_type: normal + noise_std give TD3 and SAC Gaussian action noise (TD3 explores with nothing else);
    PPO has no action noise, and half a pair or another noise is one line naming the keys."""
    from soarbench.sb3 import _constructor_kwargs, read_hyperparams

    path = tmp_path / "hp.yaml"
    path.write_text("TD3:\n  noise_type: normal\n  noise_std: 0.1\nPPO:\n  noise_std: 0.1\n")
    noise = _constructor_kwargs(read_hyperparams(path, "TD3"))["action_noise"]
    assert np.allclose(noise._sigma, [0.1, 0.1]) and np.allclose(noise._mu, [0.0, 0.0])
    with pytest.raises(ValueError, match="unknown PPO hyperparameter.*'noise_std'"):
        read_hyperparams(path, "PPO")
    for body in ("  noise_std: 0.1\n", "  noise_type: ornstein-uhlenbeck\n  noise_std: 0.1\n",
                 "  noise_type: normal\n  noise_std: 0\n"):
        path.write_text("TD3:\n" + body)
        with pytest.raises(ValueError, match="noise_type: normal with noise_std in"):
            read_hyperparams(path, "TD3")
    # the shipped td3-general configuration reads
    shipped = Path(__file__).resolve().parents[1] / "baselines" / "policies" / "td3-general-hyperparams.yaml"
    assert read_hyperparams(shipped, "TD3")["noise_std"] == 0.1


def test_resume_keeps_a_seed_finished_with_the_same_settings(trained, tmp_path, monkeypatch):
    """Each seed's run record (seed_<s>_run.json, written last) lets a stopped run continue where it was."""
    import shutil

    import soarbench.sb3 as sb3

    shutil.copytree(trained, tmp_path / "runs")
    record = json.loads((tmp_path / "runs" / "seed_0_run.json").read_text())
    assert record["settings"]["training_scenario_digests"] == [s.digest() for s in load_suite("paper-t2").scenarios]
    trained_again = []

    def train_seed(seed, settings, out, report=None):
        trained_again.append((seed, settings.timesteps))
        return sb3.SeedRun(seed, "model_0.zip", "v", settings.timesteps, 1, None, "budget", 0.0, "seed_0_episodes.csv")

    monkeypatch.setattr(sb3, "train_seed", train_seed)
    options = {"algo": "SAC", "suite": "paper-t2", "seeds": 1, "fidelity": "pointmass", "resume": True}
    (kept,) = sb3.train_sb3(timesteps=200, out=tmp_path / "runs", **options)
    assert trained_again == [] and kept == sb3.SeedRun(**record["run"])
    assert json.loads((tmp_path / "runs" / "manifest.json").read_text())["seeds"] == [record["run"]]
    sb3.train_sb3(timesteps=300, out=tmp_path / "runs", **options)  # another budget: another training
    (tmp_path / "runs" / "model_0.zip").write_bytes(b"replaced")  # not the model the record names
    sb3.train_sb3(timesteps=200, out=tmp_path / "runs", **options)
    assert trained_again == [(0, 300), (0, 200)]

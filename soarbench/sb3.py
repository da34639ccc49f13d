"""stable-baselines3 on the soarbench environment: load a model as a controller, train over a suite.

* :func:`load_model` / :func:`from_sb3`: a ``model.zip`` written by SB3's ``model.save`` becomes a
  controller (``soarbench.controllers.from_sb3``, or ``--controller sb3:SAC:model.zip``).
* :func:`train_sb3`: ``soarbench train sb3 --algo SAC|PPO|TD3 --suite paper-t2 --seeds 5 [-j N]
  [--hyperparams FILE]``: models, per-episode logs and a manifest; then the out-of-sample command.

About pickle: SB3's .zip holds the network weights (``policy.pth``, loaded by ``torch.load(...,
weights_only=True)``) and a JSON ``data`` entry in which every value JSON cannot hold (the spaces,
the learning-rate schedule, the policy class, ...) is a cloudpickle blob. ``Algorithm.load`` would
unpickle those blobs, and unpickling runs whatever code the file's author put there (Python's
``pickle`` documentation: never unpickle untrusted data). :func:`load_model` uses the algorithm class's
``load``, but hands it a replacement (``custom_objects``) for *every* pickled entry, so no blob is ever
unpickled: the spaces are the environment's, the policy class is the algorithm's ``MlpPolicy``, the schedules are
constants (only used to train), and ``policy_kwargs`` is rebuilt from its JSON-readable fields.
A model with another policy class or extractor therefore fails to load (a clear error) instead
of running code. Treat a .zip from elsewhere as untrusted anyway: torch's loader is the remaining
attack surface. stable_baselines3 is imported lazily, only by the functions that need it.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing as mp
import re
import shlex
import time
import zipfile
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from soarbench.controllers import PolicyController, file_version
from soarbench.ranges import check_integer

ALGORITHMS = ("SAC", "PPO", "TD3")
STOP_WINDOW = 40  # episodes [P: "the average reward fluctuation of 40 episodes is within 100"]
STOP_BAND = 100.0  # J/kg [P]
MANIFEST_FORMAT = "soarbench-sb3/1"


def algorithm_name(algo: str) -> str:
    """``algo`` as one of :data:`ALGORITHMS` (case-insensitive); ValueError naming ``--algo`` otherwise."""
    name = str(algo).upper()
    if name not in ALGORITHMS:
        raise ValueError(f"--algo must be one of {', '.join(ALGORITHMS)}, got {algo!r}")
    return name


def algorithm_class(algo: str) -> Any:
    """The SB3 class for ``algo`` (one of :data:`ALGORITHMS`, case-insensitive)."""
    import stable_baselines3

    return getattr(stable_baselines3, algorithm_name(algo))


def _constant(value: float) -> Callable[[float], float]:
    return lambda _progress_remaining: value


def _policy_kwargs(entry: Any) -> dict[str, Any]:
    """``policy_kwargs`` from its JSON form: plain values kept, torch.nn activations by name."""
    import torch

    if not isinstance(entry, dict):
        return {}
    if ":serialized:" not in entry:
        return dict(entry)
    kwargs: dict[str, Any] = {}
    for key, value in entry.items():
        if key in (":type:", ":serialized:"):
            continue
        if key == "activation_fn" and isinstance(value, str):
            class_name = value.rsplit(".", 1)[-1].rstrip("'>")
            activation = getattr(torch.nn, class_name, None)
            if activation is None:
                raise ValueError(f"policy_kwargs.activation_fn {value!r} is not a torch.nn activation")
            kwargs[key] = activation
        elif key == "net_arch":
            kwargs[key] = json.loads(value.replace("'", '"')) if isinstance(value, str) else value
        elif isinstance(value, (int, float, bool, list)) or value is None:
            kwargs[key] = value
        else:
            raise ValueError(f"policy_kwargs.{key} ({value!r:.60}) cannot be rebuilt without unpickling")
    return kwargs


def _replacements(data: dict[str, Any], cls: Any) -> dict[str, Any]:
    """A ``custom_objects`` entry for every pickled value of the .zip's ``data`` (module docstring)."""
    from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit

    known: dict[str, Any] = {
        "observation_space": _observation_space(data),
        "action_space": _action_space(),
        "policy_class": cls.policy_aliases["MlpPolicy"],
        "lr_schedule": _constant(0.0),
        "learning_rate": 0.0,
        "clip_range": _constant(0.2),
        "clip_range_vf": None,
        "train_freq": TrainFreq(1, TrainFrequencyUnit.STEP),
    }
    replacements: dict[str, Any] = {}
    for key, value in data.items():
        if key == "policy_kwargs":
            replacements[key] = _policy_kwargs(value)
        elif isinstance(value, dict) and ":serialized:" in value:
            replacements[key] = known.get(key)
    return replacements


def _action_space() -> Any:
    from gymnasium import spaces

    return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


def _observation_space(data: dict[str, Any]) -> Any:
    """A Box(2,) float32 with the saved bounds when the JSON carries them, else unbounded."""
    from gymnasium import spaces

    saved = data.get("observation_space", {})
    shape = saved.get("_shape") or saved.get("shape") if isinstance(saved, dict) else None
    if shape is not None and str(shape).replace(" ", "") not in ("(2,)", "[2]"):
        raise ValueError(f"the model observes shape {shape}, the soarbench env gives (2,) [tau, w]")
    return spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)


def held_algorithm(data: dict[str, Any]) -> str | None:
    """Which of :data:`ALGORITHMS` a model's JSON ``data`` holds, read without unpickling; None if unknown.

    SAC and TD3 name their policy's module in the JSON (``policy_class.__module__``, e.g.
    ``stable_baselines3.sac.policies``); PPO's policy is the shared ``ActorCriticPolicy``, so PPO is
    told by its own hyperparameters (``clip_range``, ``n_epochs``), which A2C lacks.
    """
    policy = data.get("policy_class")
    module = str(policy.get("__module__", "")) if isinstance(policy, dict) else ""
    for name in ("SAC", "TD3"):
        if module.startswith(f"stable_baselines3.{name.lower()}."):
            return name
    if module.startswith("stable_baselines3.common.") and {"clip_range", "n_epochs"} <= set(data):
        return "PPO"
    return None


def load_model(path: str | Path, algo: str = "SAC") -> Any:
    """The SB3 model saved at ``path``, loaded on the CPU without unpickling (module docstring).

    A file of another algorithm than ``algo`` (:func:`held_algorithm`) is a ValueError naming both.
    """
    cls = algorithm_class(algo)
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data").decode())
    except FileNotFoundError:
        raise ValueError(f"{path}: no such model file") from None
    except (zipfile.BadZipFile, KeyError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: not a stable-baselines3 model file ({error})") from None
    held = held_algorithm(data) if isinstance(data, dict) else None
    if held is not None and held != cls.__name__:
        raise ValueError(f"{path} holds a {held} model, asked to load it as {cls.__name__}: "
                         f"give algo {held!r} (--controller sb3:{held}:{path})")
    try:
        return cls.load(path, device="cpu", custom_objects=_replacements(data, cls))
    except Exception as error:  # a mismatched algorithm or policy: one line
        first = str(error).splitlines()[0] if str(error) else ""
        raise ValueError(f"{path}: cannot load as {cls.__name__}: {type(error).__name__}: {first}") from None


def from_sb3(path: str | Path, algo: str = "SAC", name: str | None = None, version: str | None = None,
             deterministic: bool = True) -> PolicyController:
    """A controller flying the SB3 model at ``path`` (:class:`soarbench.controllers.PolicyController`).

    Args:
        path: a ``model.zip`` from ``model.save``.
        algo: "SAC", "PPO" or "TD3".
        name: default ``sb3-<algo>-<file stem>``.
        version: default the sha256 of the file's bytes (first 16 hex).
        deterministic: ``model.predict(obs, deterministic=...)``; True flies the policy's mean action.

    The controller declares ``trained_fidelities`` and ``training_scenario_digests`` from the
    ``manifest.json`` beside the file when that manifest (``soarbench train sb3``) lists this file with its
    hash (:func:`manifest_fidelity`); otherwise it claims nothing.
    """
    model = load_model(path, algo)
    trained = manifest_fidelity(path)
    training = manifest_training_digests(path) if trained is not None else None

    def policy(obs: np.ndarray) -> np.ndarray:
        action, _ = model.predict(obs, deterministic=deterministic)
        return action

    label = name or f"sb3-{str(algo).lower()}-{Path(path).stem}"
    controller = PolicyController(policy, label, version or file_version(path))
    if trained is not None:
        controller.trained_fidelities = (trained,)  # type: ignore[attr-defined]
    if training is not None:  # its records on these scenarios are marked in-sample
        controller.training_scenario_digests = training  # type: ignore[attr-defined]
    return controller


def manifest_training_digests(path: str | Path) -> tuple[str, ...] | None:
    """The training scenarios' digests of the manifest beside ``path`` (``training_scenario_digests``), or
    None where it records none; call it only after :func:`manifest_fidelity` found the file listed."""
    try:
        manifest = json.loads(Path(path).with_name("manifest.json").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    digests = manifest.get("training_scenario_digests") if isinstance(manifest, dict) else None
    if not (isinstance(digests, list) and all(isinstance(d, str) for d in digests)):
        return None
    return tuple(digests)


def manifest_fidelity(path: str | Path) -> str | None:
    """The fidelity ``soarbench train sb3`` trained the model at ``path`` on, read from the
    ``manifest.json`` beside it; None when there is none, it is another tool's, or it does not list
    this file with this file's hash (a replaced file is not the one the manifest describes)."""
    from soarbench.model.plant import check_fidelity

    model = Path(path)
    manifest_path = model.with_name("manifest.json")
    if not manifest_path.is_file():
        return None
    try:
        manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{manifest_path}: not a readable JSON manifest ({error})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        return None
    version = file_version(model)
    listed = [s for s in manifest.get("seeds") or [] if isinstance(s, dict) and s.get("model") == model.name]
    if not any(s.get("version") == version for s in listed):
        return None
    return str(check_fidelity(manifest.get("fidelity"), f"{manifest_path}: fidelity"))


# --------------------------------------------------------------------------------------------------
# training


def plateau_reached(returns: Sequence[float], window: int = STOP_WINDOW, band: float = STOP_BAND) -> bool:
    """The paper's stop rule, made precise as in ``soarbench.baselines.td3.train`` [P/C]: the ``window``-episode
    moving average of the returns has stayed within ``band`` J/kg (max - min) over the last ``window``
    episodes (so at least 2 window - 1 returns)."""
    values = np.asarray(returns, dtype=float)
    if len(values) < 2 * window - 1:
        return False
    cumulative = np.concatenate([[0.0], np.cumsum(values[-(2 * window - 1):])])
    averages = (cumulative[window:] - cumulative[:-window]) / window
    return float(averages.max() - averages.min()) <= band


EPISODE_COLUMNS = ("episode", "first_step", "last_step", "return_J_per_kg", "length_steps", "end_reason",
                   "counted", "ma40")  # soarbench.baselines.td3.train's seed_<s>_episodes.csv, which the report reads
EVALUATION_SUITE = "general"  # disjoint from paper-t2 by scenario digest (checked after every training)
# constructor arguments soarbench train sb3 sets itself, so a hyperparameter file may not
_SET_BY_SOARBENCH = ("self", "policy", "env", "seed", "device", "verbose", "_init_setup_model")
_NOISE_KEYS = ("noise_type", "noise_std")  # rl-zoo's keys for an off-policy algorithm's action noise
_EXPONENT_ONLY = re.compile(r"[+-]?\d+[eE][+-]?\d+")  # 3e-4: a string in YAML 1.1, a number in YAML 1.2


@dataclass(frozen=True)
class SeedRun:
    """One trained seed: where its model and episode log went and how training ended."""

    seed: int
    model: str
    version: str
    timesteps: int
    episodes: int
    final_ma40: float | None  # J/kg, the mean return of the last 40 episodes (None before 40)
    stopped_by: str  # "rule" (the paper's stop rule) or "budget" (--timesteps reached)
    wall_s: float
    episodes_csv: str  # seed_<seed>_episodes.csv, one row per training episode (EPISODE_COLUMNS)


@dataclass(frozen=True)
class SeedProgress:
    """How one training seed stands, sent to ``progress`` (from its worker process when ``jobs > 1``)."""

    seed: int
    steps: int
    total: int  # --timesteps
    episodes: int
    last_return: float | None  # J/kg, the last finished episode's
    done: bool = False


@dataclass(frozen=True)
class TrainingSettings:
    """What every seed of one ``soarbench train sb3`` shares (picklable: sent to worker processes)."""

    algo: str
    suite: Any  # a soarbench.suites.Suite
    timesteps: int
    fidelity: str
    stop_rule: bool
    hyperparams: dict[str, Any]  # read_hyperparams' checked values; {} = SB3's defaults

    def record(self) -> dict[str, Any]:
        """What a seed's result depends on, JSON-ready: a seed trained with an equal record is the same
        training (``resume`` keeps it). The libraries' versions are part of it."""
        import stable_baselines3
        import torch

        return {"algo": self.algo, "suite": self.suite.name,
                "training_scenario_digests": [scenario.digest() for scenario in self.suite.scenarios],
                "fidelity": self.fidelity, "timesteps": self.timesteps, "stop_rule": self.stop_rule,
                "hyperparameters": self.hyperparams, "stable_baselines3": stable_baselines3.__version__,
                "torch": torch.__version__}


# --------------------------------------------------------------------------------------------------
# hyperparameter files


def read_hyperparams(path: str | Path, algo: str) -> dict[str, Any]:
    """The ``algo`` section of an rl-zoo style YAML file, checked and JSON-ready (the manifest records it).

    The file maps algorithm names to constructor arguments of that SB3 class, e.g.
    ``SAC: {learning_rate: 3.0e-4, batch_size: 256, policy_kwargs: "dict(net_arch=[64, 64])"}``
    [C: rl-baselines3-zoo's layout, keyed by algorithm instead of env id]. ``policy_kwargs`` is a mapping
    or rl-zoo's ``dict(...)`` string, read as literals and never evaluated; its ``activation_fn`` a
    torch.nn class name (``nn.Tanh``, ``Tanh``). ``policy`` may only be ``MlpPolicy`` (what
    :func:`load_model` loads); ``env``, ``seed``, ``device`` and ``verbose`` are soarbench's. ``3e-4``
    (a string to PyYAML, which reads YAML 1.1) is read as the number YAML 1.2 and JSON make it.
    Any other key, or a bad file, is a ValueError of one line naming ``--hyperparams``.
    """
    import inspect

    import yaml

    name = algorithm_name(algo)
    label = f"--hyperparams {path}"
    try:
        document = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{label}: no such file") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as error:
        raise ValueError(f"{label}: not a readable YAML file ({' '.join(str(error).split())})") from None
    if not isinstance(document, dict):
        raise ValueError(f"{label}: must map an algorithm name to its hyperparameters, "
                         f"e.g. {name}: {{batch_size: 256}}")
    sections = {str(key).upper(): value for key, value in document.items()}
    if name not in sections:
        raise ValueError(f"{label}: no {name} section (it has {', '.join(map(repr, document)) or 'none'})")
    values = sections[name] or {}
    if not isinstance(values, dict):
        raise ValueError(f"{label}: {name} must be a mapping of hyperparameters, got {type(values).__name__}")
    allowed = [p for p in inspect.signature(algorithm_class(name).__init__).parameters if p not in _SET_BY_SOARBENCH]
    noise = "action_noise" in allowed  # off-policy: rl-zoo's noise_type and noise_std build its action noise
    allowed = [p for p in allowed if p != "action_noise"] + (list(_NOISE_KEYS) if noise else [])
    unknown = [str(key) for key in values if key not in allowed and key != "policy"]
    if unknown:
        raise ValueError(f"{label}: unknown {name} hyperparameter(s) {', '.join(map(repr, unknown))}; "
                         f"allowed: {', '.join(allowed)}")
    noise_type, noise_std = values.get("noise_type"), values.get("noise_std")
    noise_valid = noise_type == "normal" and isinstance(noise_std, (int, float)) and 0 < noise_std <= 1
    if any(key in values for key in _NOISE_KEYS) and not noise_valid:  # neither key, or both and valid
        raise ValueError(f"{label}: {name} action noise is noise_type: normal with noise_std in (0, 1] (action"
                         f" units), both given; got noise_type {noise_type!r}, noise_std {noise_std!r}")
    if values.get("policy", "MlpPolicy") != "MlpPolicy":
        raise ValueError(f"{label}: {name}.policy must be 'MlpPolicy' (the policy soarbench loads), "
                         f"got {values['policy']!r}")
    checked: dict[str, Any] = {}
    for key, value in values.items():
        if key == "policy_kwargs":
            checked[key] = _read_policy_kwargs(value, f"{label}: {name}.policy_kwargs")
        elif isinstance(value, str) and _EXPONENT_ONLY.fullmatch(value.strip()):
            checked[key] = float(value)
        elif key != "policy":
            checked[key] = value
    return checked


def _read_policy_kwargs(value: Any, label: str) -> dict[str, Any]:
    if isinstance(value, str):
        value = _literal_call(value, label)
    if not isinstance(value, dict):
        raise ValueError(f"{label} must be a mapping or dict(key=value, ...), got {value!r:.60}")
    kwargs = {str(key): item for key, item in value.items()}
    if "activation_fn" in kwargs:
        kwargs["activation_fn"] = _activation_name(kwargs["activation_fn"], f"{label}.activation_fn")
    return kwargs


def _literal_call(text: str, label: str) -> Any:
    """rl-zoo's ``dict(net_arch=dict(pi=[64], qf=[64]), activation_fn=nn.Tanh)`` as data: literals and
    nested ``dict(...)`` calls only; an activation's dotted name is kept as text. Nothing is evaluated."""
    import ast

    def read(node: ast.AST, key: str | None) -> Any:
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" \
                and not node.args and all(k.arg is not None for k in node.keywords):
            return {k.arg: read(k.value, k.arg) for k in node.keywords}
        if key == "activation_fn" and isinstance(node, ast.Attribute | ast.Name):
            return ast.unparse(node)
        try:
            return ast.literal_eval(node)
        except ValueError:
            raise ValueError(f"{label}: {key} must be a literal (number, string, list) or dict(...), "
                             f"got {ast.unparse(node)!r:.60}") from None

    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError:
        raise ValueError(f"{label}: cannot read {text!r:.60}; write dict(key=value, ...) or a mapping") from None
    return read(tree.body, "policy_kwargs")


def _activation_name(value: Any, label: str) -> str:
    """``nn.Tanh`` / ``torch.nn.Tanh`` / ``Tanh`` -> "Tanh", a torch.nn module class."""
    import torch

    short = str(value).rsplit(".", 1)[-1]
    activation = getattr(torch.nn, short, None)
    if not (isinstance(activation, type) and issubclass(activation, torch.nn.Module)):
        raise ValueError(f"{label} must name a torch.nn activation such as nn.Tanh or nn.ReLU, got {value!r}")
    return short


def _constructor_kwargs(hyperparams: dict[str, Any]) -> dict[str, Any]:
    """:func:`read_hyperparams`' values as the SB3 constructor takes them (activation by class)."""
    import torch

    kwargs = dict(hyperparams)
    if "noise_std" in kwargs:  # Gaussian exploration noise on each action, as rl-zoo's noise_type: normal
        from stable_baselines3.common.noise import NormalActionNoise

        kwargs.pop("noise_type")
        sigma = float(kwargs.pop("noise_std"))
        kwargs["action_noise"] = NormalActionNoise(mean=np.zeros(2), sigma=np.full(2, sigma))
    if "activation_fn" in kwargs.get("policy_kwargs", {}):
        policy = dict(kwargs["policy_kwargs"])
        policy["activation_fn"] = getattr(torch.nn, policy["activation_fn"])
        kwargs["policy_kwargs"] = policy
    return kwargs


# --------------------------------------------------------------------------------------------------
# training


def _episode_callback(seed: int, settings: TrainingSettings, report: Callable[[SeedProgress], None] | None):
    from stable_baselines3.common.callbacks import BaseCallback

    class EpisodeLog(BaseCallback):
        """Logs every episode of the one training env (the columns of :data:`EPISODE_COLUMNS`), reports
        progress at each episode end and every 1000 steps, and with the stop rule ends at the plateau."""

        def __init__(self) -> None:
            super().__init__(verbose=0)
            self.episodes: list[dict[str, Any]] = []
            self.returns: list[float] = []
            self.stopped_by = "budget"
            self._return, self._length, self._first_step = 0.0, 0, 1

        def ma40(self) -> float | None:
            return float(np.mean(self.returns[-STOP_WINDOW:])) if len(self.returns) >= STOP_WINDOW else None

        def _on_step(self) -> bool:
            step = int(self.num_timesteps)
            self._return += float(self.locals["rewards"][0])
            self._length += 1
            keep_going = True
            if bool(self.locals["dones"][0]):
                self.returns.append(self._return)
                # every episode counts for the stop rule and MA40 (the column says so, as TD3's CSV does)
                self.episodes.append({
                    "episode": len(self.episodes) + 1, "first_step": self._first_step, "last_step": step,
                    "return_J_per_kg": self._return, "length_steps": self._length,
                    "end_reason": self.locals["infos"][0].get("end_reason"), "counted": True, "ma40": self.ma40(),
                })
                self._return, self._length, self._first_step = 0.0, 0, step + 1
                if settings.stop_rule and plateau_reached(self.returns):
                    self.stopped_by, keep_going = "rule", False
            if report is not None and (bool(self.locals["dones"][0]) or step % 1000 == 0):
                report(SeedProgress(seed, step, settings.timesteps, len(self.returns),
                                    self.returns[-1] if self.returns else None))
            return keep_going

    return EpisodeLog()


def train_seed(seed: int, settings: TrainingSettings, out_dir: str | Path,
               report: Callable[[SeedProgress], None] | Any | None = None) -> SeedRun:
    """Train one agent (seed ``seed`` seeds SB3 and the env) and write ``model_<seed>.zip`` and
    ``seed_<seed>_episodes.csv`` into ``out_dir``; ``report`` is a callable, a queue (``put``) or None."""
    import torch

    from soarbench.env import ThermalSoaringEnv

    if report is not None and not callable(report):
        report = report.put  # a multiprocessing queue from train_sb3(jobs > 1)
    out = Path(out_dir)
    cls = algorithm_class(settings.algo)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small networks: threads only add overhead, and seeds run side by side
    env = ThermalSoaringEnv(suite=settings.suite, fidelity=settings.fidelity)
    try:
        try:
            model = cls("MlpPolicy", env, seed=seed, device="cpu", verbose=0,
                        **_constructor_kwargs(settings.hyperparams))
        except (TypeError, ValueError, AssertionError, KeyError) as error:
            raise ValueError(f"--hyperparams: {cls.__name__} refused {json.dumps(settings.hyperparams)}: "
                             f"{type(error).__name__}: {' '.join(str(error).split())}") from None
        callback = _episode_callback(seed, settings, report)
        started = time.perf_counter()
        model.learn(total_timesteps=settings.timesteps, callback=callback, progress_bar=False)
        wall = time.perf_counter() - started
        path = out / f"model_{seed}.zip"
        model.save(path)
        log = out / f"seed_{seed}_episodes.csv"
        with log.open("w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(EPISODE_COLUMNS))
            writer.writeheader()
            for row in callback.episodes:
                writer.writerow({k: ("" if row[k] is None else row[k]) for k in EPISODE_COLUMNS})
        steps = int(model.num_timesteps)
        if report is not None:
            report(SeedProgress(seed, steps, settings.timesteps, len(callback.returns),
                                callback.returns[-1] if callback.returns else None, done=True))
        run = SeedRun(seed, path.name, file_version(path), steps, len(callback.returns), callback.ma40(),
                      callback.stopped_by, round(wall, 3), log.name)
        # written last: its presence says the seed finished (resume)
        document = {"settings": settings.record(), "run": _json_run(run),
                    "scenarios": [scenario.to_dict() for scenario in settings.suite.scenarios]}
        (out / f"seed_{seed}_run.json").write_text(json.dumps(document, indent=2, default=str) + "\n")
        return run
    finally:
        env.close()
        torch.set_num_threads(threads)


def _json_run(run: SeedRun) -> dict[str, Any]:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(run).items()}


def finished_seed(out_dir: str | Path, seed: int, settings: TrainingSettings) -> SeedRun | None:
    """Seed ``seed``'s run already finished in ``out_dir`` with these settings, or None (then it trains).

    Finished: its ``seed_<seed>_run.json`` (written last) records settings equal to ``settings.record()``
    (algorithm, training scenarios by digest, fidelity, budget, stop rule, hyperparameters, library versions),
    and its model file and episode log are there, the model with the version the record names.
    """
    out = Path(out_dir)
    try:
        document = json.loads((out / f"seed_{seed}_run.json").read_text(encoding="utf-8"))
        run = SeedRun(**document["run"])
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError):
        return None
    if document.get("settings") != settings.record() or run.seed != seed or not (out / run.episodes_csv).is_file():
        return None
    model = out / run.model
    if not model.is_file() or file_version(model) != run.version:
        return None
    return run


def train_sb3(algo: str = "SAC", suite: str = "paper-t2", seeds: int = 5, timesteps: int = 20_000,
              out: str | Path = "runs/sb3", fidelity: str = "sixdof", stop_rule: bool = False,
              progress: Callable[[SeedProgress], None] | None = None, jobs: int = 1,
              hyperparams: str | Path | None = None, resume: bool = False) -> list[SeedRun]:
    """Train ``seeds`` agents (seeds 0 .. seeds-1) with SB3's ``algo`` over every scenario of ``suite``.

    The env is ``ThermalSoaringEnv(suite=suite)``: each episode draws a scenario of the suite and new
    turbulence from the env's generator, seeded with the agent's seed. ``MlpPolicy`` with SB3's default
    hyperparameters for ``algo`` [C], or those of the ``hyperparams`` YAML file (:func:`read_hyperparams`).
    Writes per seed ``model_<seed>.zip``, ``seed_<seed>_episodes.csv`` (every episode's return, the
    TD3 trainer's columns, read by the report's learning curves) and ``seed_<seed>_run.json`` (the seed's
    result, the settings it was trained with and the training scenarios, written when it finishes), and
    ``manifest.json`` (format
    :data:`MANIFEST_FORMAT`: algo, suite, its scenarios and their digests ``training_scenario_digests``
    (``Scenario.digest()``, in the order of ``scenarios``: rows of these scenarios are in-sample), fidelity,
    the budget, the hyperparameters, SB3's version, and per seed the model file, its sha256 version,
    timesteps, episodes, final 40-episode mean return, what stopped it) into ``out``.

    Args:
        stop_rule: also stop a seed at the paper's plateau (:func:`plateau_reached`) before ``timesteps``.
        progress: called with :class:`SeedProgress` at each episode end and every 1000 steps of each seed
            (in the calling process, also when ``jobs > 1``).
        jobs: seeds trained at once, each > 1 in its own spawned process
            (:func:`soarbench.harness.executors.process_pool`); a seed's model and returns do not depend on it.
        resume: keep every seed already finished in ``out`` with these settings (:func:`finished_seed`)
            instead of training it again, so a stopped run continues where it was.
    """
    from soarbench.model.plant import check_fidelity
    from soarbench.suites import load_suite

    # every option is checked before torch and SB3 are imported (~3 s): a bad one fails at once
    name = algorithm_name(algo)
    check_integer("--seeds", seeds, 1)
    check_integer("--timesteps", timesteps, 1)
    check_integer("-j/--jobs", jobs, 1)
    check_fidelity(fidelity)
    suite_obj = load_suite(suite)  # SuiteError (a ValueError) names a bad suite
    values = read_hyperparams(hyperparams, name) if hyperparams is not None else {}

    import stable_baselines3

    from soarbench.harness.executors import drain, process_pool

    settings = TrainingSettings(name, suite_obj, timesteps, fidelity, stop_rule, values)
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = [run for run in (finished_seed(out_dir, seed, settings) for seed in range(seeds)) if run is not None] \
        if resume else []
    for run in runs:
        if progress is not None:
            progress(SeedProgress(run.seed, run.timesteps, timesteps, run.episodes, None, done=True))
    to_train = [seed for seed in range(seeds) if seed not in {run.seed for run in runs}]
    if jobs == 1 or len(to_train) <= 1:
        runs += [train_seed(seed, settings, out_dir, progress) for seed in to_train]
    else:
        # spawned workers (a fork would copy torch and CasADi state), killed at once by Ctrl-C or SIGTERM
        with mp.get_context("spawn").Manager() as manager, process_pool(min(jobs, len(to_train))) as pool:
            updates = manager.Queue()
            pending = {pool.submit(train_seed, seed, settings, out_dir, updates) for seed in to_train}
            while pending:
                finished, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                drain(updates, progress)
                runs.extend(future.result() for future in finished)
            drain(updates, progress)
    runs.sort(key=lambda run: run.seed)
    manifest = {
        "format": MANIFEST_FORMAT, "algo": name, "suite": suite_obj.name,
        "scenarios": list(suite_obj.names),
        "training_scenario_digests": [scenario.digest() for scenario in suite_obj.scenarios],
        "fidelity": fidelity, "timesteps": timesteps,
        "stop_rule": {"on": stop_rule, "window_episodes": STOP_WINDOW, "band_J_per_kg": STOP_BAND},
        "hyperparameters_file": None if hyperparams is None else str(hyperparams),
        "hyperparameters": values,
        "stable_baselines3": stable_baselines3.__version__,
        "seeds": [_json_run(run) for run in runs],
    }
    (out_dir / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return runs




def in_sample(training: Any, evaluation: Any) -> list[str]:
    """Names of ``evaluation``'s scenarios that are scenarios of ``training`` (the same ``digest()``)."""
    digests = {scenario.digest() for scenario in training.scenarios}
    return [scenario.name for scenario in evaluation.scenarios if scenario.digest() in digests]


def train_sb3_command(algo: str, suite: str, seeds: int, timesteps: int, out: str | None, fidelity: str,
                      stop_rule: bool, progress: Callable[[SeedProgress], None] | None = None, jobs: int = 1,
                      hyperparams: str | None = None, eval_suite: str = EVALUATION_SUITE,
                      resume: bool = False) -> str:
    """``soarbench train sb3``: train, then a plain-text summary: the models, the suite trained on and
    the command that evaluates them out of sample on ``eval_suite`` (checked disjoint by digest)."""
    from soarbench.suites import load_suite

    out_dir = Path(out) if out else Path("runs") / f"sb3-{str(algo).lower()}"
    evaluation = load_suite(eval_suite)  # a bad --eval-suite fails before training
    runs = train_sb3(algo=algo, suite=suite, seeds=seeds, timesteps=timesteps, out=out_dir, fidelity=fidelity,
                     stop_rule=stop_rule, progress=progress, jobs=jobs, hyperparams=hyperparams, resume=resume)
    training = load_suite(suite)
    name = algorithm_name(algo)
    lines = [f"{name} on {suite} ({fidelity}), {timesteps} timesteps per seed"
             f"{', paper stop rule' if stop_rule else ''}"
             f"{f', hyperparameters from {hyperparams}' if hyperparams else ''}:",
             f"{'seed':>4} {'steps':>7} {'episodes':>8} {'MA40 J/kg':>9} {'stopped':>7}  model (version)"]
    for run in runs:
        ma = f"{run.final_ma40:9.1f}" if run.final_ma40 is not None else f"{'-':>9}"
        lines.append(f"{run.seed:>4} {run.timesteps:>7} {run.episodes:>8} {ma} {run.stopped_by:>7}  "
                     f"{out_dir / run.model} ({run.version})")
    lines.append(f"manifest: {out_dir / 'manifest.json'}; episode logs: {out_dir / 'seed_<seed>_episodes.csv'}")
    lines.append(f"trained on suite {training.name}: {len(training)} scenario(s), {', '.join(training.names)}")
    overlap = in_sample(training, evaluation)
    if overlap:
        lines.append(f"warning: evaluation suite {evaluation.name} is not disjoint from the training suite: "
                     f"{len(overlap)} of its {len(evaluation)} scenarios are training scenarios (same digest): "
                     f"{', '.join(overlap)}; their rows are in-sample (choose another with --eval-suite)")
        lines.append(f"evaluate (partly in-sample) on {evaluation.name}:")
    else:
        lines.append(f"evaluate out of sample on suite {evaluation.name}: none of its {len(evaluation)} scenarios "
                     f"is a training scenario (by digest):")
    controllers = ",".join(f"sb3:{name}:{out_dir / run.model}" for run in runs)
    lines.append(f"  soarbench run --suite {shlex.quote(eval_suite)} --controller {shlex.quote(controllers)} "
                 f"--fidelity {fidelity}")
    return "\n".join(lines)

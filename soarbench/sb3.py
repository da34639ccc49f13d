"""stable-baselines3 on the soarbench environment: load a model as a controller, train over a suite.

* :func:`load_model` / :func:`from_sb3`: a ``model.zip`` written by SB3's ``model.save`` becomes a
  controller (``soarbench.controllers.from_sb3``, or ``--controller sb3:SAC:model.zip``).
* :func:`train_sb3`: ``soarbench train sb3 --algo SAC|PPO|TD3 --suite paper-t2 --seeds 5``.

About pickle: SB3's .zip holds the network weights (``policy.pth``, loaded by ``torch.load(...,
weights_only=True)``) and a JSON ``data`` entry in which every value JSON cannot hold (the spaces,
the learning-rate schedule, the policy class, ...) is a cloudpickle blob. ``Algorithm.load`` would
unpickle those blobs, and unpickling runs whatever code the file's author put there (SB3 issue
tracker; ../shared/STYLE.md). :func:`load_model` still uses the algorithm class's ``load``, but hands
it a replacement (``custom_objects``) for *every* pickled entry, so no blob is ever unpickled: the
spaces are the environment's, the policy class is the algorithm's ``MlpPolicy``, the schedules are
constants (only used to train), and ``policy_kwargs`` is rebuilt from its JSON-readable fields.
A model with another policy class or extractor therefore fails to load (a clear error) instead
of running code. Treat a .zip from elsewhere as untrusted anyway: torch's loader is the remaining
attack surface. stable_baselines3 is imported lazily, only by the functions that need it.
"""

from __future__ import annotations

import json
import math
import time
import zipfile
from collections.abc import Callable, Sequence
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


def load_model(path: str | Path, algo: str = "SAC") -> Any:
    """The SB3 model saved at ``path``, loaded on the CPU without unpickling (module docstring)."""
    cls = algorithm_class(algo)
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data").decode())
    except FileNotFoundError:
        raise ValueError(f"{path}: no such model file") from None
    except (zipfile.BadZipFile, KeyError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: not a stable-baselines3 model file ({error})") from None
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
    """
    model = load_model(path, algo)

    def policy(obs: np.ndarray) -> np.ndarray:
        action, _ = model.predict(obs, deterministic=deterministic)
        return action

    label = name or f"sb3-{str(algo).lower()}-{Path(path).stem}"
    return PolicyController(policy, label, version or file_version(path))


# --------------------------------------------------------------------------------------------------
# training


def plateau_reached(returns: Sequence[float], window: int = STOP_WINDOW, band: float = STOP_BAND) -> bool:
    """The paper's stop rule, made precise as in ``baselines.td3.train`` [P/C]: the ``window``-episode
    moving average of the returns has stayed within ``band`` J/kg (max - min) over the last ``window``
    episodes (so at least 2 window - 1 returns)."""
    values = np.asarray(returns, dtype=float)
    if len(values) < 2 * window - 1:
        return False
    cumulative = np.concatenate([[0.0], np.cumsum(values[-(2 * window - 1):])])
    averages = (cumulative[window:] - cumulative[:-window]) / window
    return float(averages.max() - averages.min()) <= band


@dataclass(frozen=True)
class SeedRun:
    """One trained seed: where its model went and how training ended."""

    seed: int
    model: str
    version: str
    timesteps: int
    episodes: int
    final_ma40: float | None  # J/kg, the mean return of the last 40 episodes (None before 40)
    stopped_by: str  # "rule" (the paper's stop rule) or "budget" (--timesteps reached)
    wall_s: float


def _stop_callback(stop_rule: bool):
    from stable_baselines3.common.callbacks import BaseCallback

    class EpisodeReturns(BaseCallback):
        """Collects every episode's return (J/kg); with ``stop_rule`` ends training at the plateau."""

        def __init__(self) -> None:
            super().__init__(verbose=0)
            self.returns: list[float] = []
            self._running: np.ndarray | None = None
            self.stopped_by = "budget"

        def _on_step(self) -> bool:
            rewards = np.asarray(self.locals["rewards"], dtype=float)
            dones = np.asarray(self.locals["dones"], dtype=bool)
            self._running = rewards if self._running is None else self._running + rewards
            for i in np.flatnonzero(dones):
                self.returns.append(float(self._running[i]))
                self._running[i] = 0.0
            if stop_rule and dones.any() and plateau_reached(self.returns):
                self.stopped_by = "rule"
                return False
            return True

    return EpisodeReturns()


def train_sb3(algo: str = "SAC", suite: str = "paper-t2", seeds: int = 5, timesteps: int = 20_000,
              out: str | Path = "runs/sb3", fidelity: str = "sixdof", stop_rule: bool = False,
              progress: Callable[[int, int], None] | None = None) -> list[SeedRun]:
    """Train ``seeds`` agents (seeds 0 .. seeds-1) with SB3's ``algo`` over every scenario of ``suite``.

    The env is ``ThermalSoaringEnv(suite=suite)``: each episode draws a scenario of the suite and new
    turbulence from the env's generator, seeded with the agent's seed. SB3's default hyperparameters
    for ``algo`` with ``MlpPolicy`` [C]. Writes ``model_<seed>.zip`` per seed and ``manifest.json``
    (format :data:`MANIFEST_FORMAT`: algo, suite, fidelity, the budget, SB3's version, and per seed
    the model file, its sha256 version, timesteps, episodes, final 40-episode mean return, what
    stopped it) into ``out``.

    Args:
        stop_rule: also stop a seed at the paper's plateau (:func:`plateau_reached`) before ``timesteps``.
        progress: called with (seeds done, seeds) after each seed.
    """
    from soarbench.model.plant import check_fidelity
    from soarbench.scenarios import load_suite

    # every option is checked before torch and SB3 are imported (~3 s): a bad one fails at once
    algorithm_name(algo)
    check_integer("--seeds", seeds, 1)
    check_integer("--timesteps", timesteps, 1)
    check_fidelity(fidelity)
    suite_obj = load_suite(suite)  # SuiteError (a ValueError) names a bad suite

    import stable_baselines3
    import torch

    from soarbench.env import ThermalSoaringEnv

    cls = algorithm_class(algo)
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs: list[SeedRun] = []
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small networks: threads only add overhead
    try:
        for seed in range(seeds):
            env = ThermalSoaringEnv(suite=suite_obj, fidelity=fidelity)
            model = cls("MlpPolicy", env, seed=seed, device="cpu", verbose=0)
            callback = _stop_callback(stop_rule)
            started = time.perf_counter()
            model.learn(total_timesteps=timesteps, callback=callback, progress_bar=False)
            wall = time.perf_counter() - started
            path = out_dir / f"model_{seed}.zip"
            model.save(path)
            returns = callback.returns
            final = float(np.mean(returns[-STOP_WINDOW:])) if len(returns) >= STOP_WINDOW else None
            runs.append(SeedRun(seed, path.name, file_version(path), int(model.num_timesteps), len(returns),
                                final, callback.stopped_by, round(wall, 3)))
            env.close()
            if progress is not None:
                progress(seed + 1, seeds)
    finally:
        torch.set_num_threads(threads)
    manifest = {
        "format": MANIFEST_FORMAT, "algo": cls.__name__, "suite": suite_obj.name,
        "scenarios": list(suite_obj.names), "fidelity": fidelity, "timesteps": timesteps,
        "stop_rule": {"on": stop_rule, "window_episodes": STOP_WINDOW, "band_J_per_kg": STOP_BAND},
        "stable_baselines3": stable_baselines3.__version__,
        "seeds": [{k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                   for k, v in asdict(run).items()} for run in runs],
    }
    (out_dir / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return runs


def train_sb3_command(algo: str, suite: str, seeds: int, timesteps: int, out: str | None, fidelity: str,
                      stop_rule: bool, progress: Callable[[int, int], None] | None = None) -> str:
    """``soarbench train sb3``: train, then a plain-text summary (how to fly the models included)."""
    out_dir = Path(out) if out else Path("runs") / f"sb3-{str(algo).lower()}"
    runs = train_sb3(algo=algo, suite=suite, seeds=seeds, timesteps=timesteps, out=out_dir, fidelity=fidelity,
                     stop_rule=stop_rule, progress=progress)
    lines = [f"{str(algo).upper()} on {suite} ({fidelity}), {timesteps} timesteps per seed"
             f"{', paper stop rule' if stop_rule else ''}:",
             f"{'seed':>4} {'steps':>7} {'episodes':>8} {'MA40 J/kg':>9} {'stopped':>7}  model (version)"]
    for run in runs:
        ma = f"{run.final_ma40:9.1f}" if run.final_ma40 is not None else f"{'-':>9}"
        lines.append(f"{run.seed:>4} {run.timesteps:>7} {run.episodes:>8} {ma} {run.stopped_by:>7}  "
                     f"{out_dir / run.model} ({run.version})")
    lines.append(f"manifest: {out_dir / 'manifest.json'}")
    lines.append(f"fly one: soarbench run --suite {suite} --controller sb3:{str(algo).upper()}:"
                 f"{out_dir / runs[0].model}")
    return "\n".join(lines)

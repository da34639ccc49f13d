"""Train the paper's TD3 glider agents (Aerospace 10(10):895, 2023, Sec. 3.2) with stable-baselines3.

The "brief" protocol as implemented. Tags: [P] stated by the paper, [I] inferred, [C] soarbench's choice.

* Environment: ``ThermalSoaringEnv(training_scenario(), fidelity)``: round thermal w_max = 8 m/s,
  R = 50 m at the origin, start (-50, -50) m, h0 = 100 m, V0 = 8 m/s, heading +x, fixed without any
  variance [P/I]; agent step 1 s, horizon 100 s [P]; observation [tau, w] with k = 100 [P]; reward
  Delta(g h + V^2/2) in J/kg [P]. Fidelity "sixdof" (the paper's 6-DOF + PID) by default [P];
  "pointmass" (3-DOF) as a cheaper option [C].
* TD3 (SB3 ``TD3``): policy and target networks updated every 2 critic updates (``policy_delay=2``),
  one gradient step per environment step (``train_freq=1``, ``gradient_steps=1``) [P: "target and
  policy update frequency 2"]; discount 0.99 [P].
* Learning rate 0.01 decaying to 0.001 [P]; shape [C]: log-linear (exponential) in environment steps,
  ``lr(t) = 0.01 * 0.1 ** (t / max_steps)``, so it reaches 0.001 only at the step cap (60,000 steps).
  The stop rule below usually ends a run first, and then the rate never gets there: it ends at
  ``0.01 * 0.1 ** (stop / 60000)``, e.g. 0.0080 at 5,776 steps, 0.0058 at 14,218, 0.0044 at 21,559 (the
  shipped seeds' first, median and last stops), and the kept snapshot was trained at a rate between 0.01
  and that. So "0.01 -> 0.001" describes the schedule over the cap, not what a stopped run saw [C: the
  paper gives neither its run length nor the decay's horizon; its rule stops runs, ours keeps the cap as
  the horizon so that a run's rate at step t does not depend on when it will stop]. Every evaluation's
  rate is in ``seed_<s>_evals.csv``. Actor and critics share it (SB3 uses one schedule for both).
* Lost from the paper, chosen here [C]: actor and critics [64, 64] ReLU (SB3 ``create_mlp``; actor ends
  in tanh), batch 256, replay buffer 1e5 transitions (every transition of a 60k-step run fits),
  Gaussian exploration noise sigma = 0.1 in action units ([-1, 1]), 1000 uniformly random warm-up
  steps (``learning_starts``), soft target update 0.005, target policy smoothing noise 0.2 clipped at
  0.5 (Fujimoto et al. 2018's values, SB3's defaults).
* Five agents from five seeds [P]: seed s seeds SB3 (torch, numpy, action sampling); the environment
  itself is deterministic (no turbulence in the training scenario).
* Stop rule [P: "the training stops when the average reward fluctuation of 40 episodes is within
  100"], made precise [C]: let R_i be the returns (J/kg) of the episodes that *start after the warm-up*
  (random warm-up episodes are not the agent's), and MA_i = mean(R_{i-39}, ..., R_i) the 40-episode
  moving average. After each episode with at least 79 such returns, stop when
  ``max(MA over the last 40 episodes) - min(MA over the last 40 episodes) <= 100 J/kg``.
  Checked by :class:`PlateauStop` (an SB3 callback) at every episode end. Otherwise stop at the step
  cap ``max_steps`` (reported as ``stopped_by = "cap"``).
* The best agent [P: "the first agent had the best result and will be used"], made precise [C]:
  every ``eval_every`` steps after the warm-up and once at the stop, the current actor flies one
  deterministic episode (no noise) on the training scenario; each seed keeps the actor snapshot with
  the best such return (``keep="best"``; ``keep="final"`` keeps the last actor), and ``chosen`` is
  the seed whose kept actor has the best mean energy gain over Table 2's four starts, the paper's four
  initial positions (:mod:`soarbench.baselines.td3.select`; ties: lower seed).

Outputs in ``out_dir``: ``seed_<s>.safetensors`` + ``seed_<s>.json`` (the kept actor, see
:mod:`soarbench.baselines.td3.policy`), ``seed_<s>_episodes.csv`` (every training episode's return),
``seed_<s>_evals.csv`` (the evaluation curve), ``chosen.safetensors`` + ``chosen.json`` (a copy of the
best seed's actor) and ``summary.json``.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing as mp
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from soarbench.baselines.td3.select import RULE, select
from soarbench.harness.executors import drain, process_pool
from soarbench.model.plant import check_fidelity
from soarbench.sb3 import plateau_reached  # the paper's stop rule, written once for TD3 and SB3 training

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "policies" / "td3"


@dataclass(frozen=True)
class TrainingConfig:
    """Everything that defines a training run (see the module docstring for the tags).

    Units: steps are 1 s agent steps; returns and ``stop_band`` in J/kg; learning rates per Adam step.
    """

    fidelity: str = "sixdof"  # [P] 6-DOF; "pointmass" [C]
    max_steps: int = 60_000  # step cap [C]
    net_arch: tuple[int, ...] = (64, 64)  # [C]
    batch_size: int = 256  # [C]
    buffer_size: int = 100_000  # [C]
    learning_starts: int = 1000  # random warm-up steps [C]
    action_noise_std: float = 0.1  # Gaussian, action units [C]
    lr_start: float = 1e-2  # [P]
    lr_end: float = 1e-3  # [P]
    lr_shape: str = "log-linear over max_steps"  # [C]
    gamma: float = 0.99  # [P]
    polyak: float = 0.005  # soft target update [C: SB3 default]
    policy_delay: int = 2  # [P]
    train_freq: int = 1  # [P/I]
    gradient_steps: int = 1  # [C]
    target_policy_noise: float = 0.2  # [C: SB3/Fujimoto default]
    target_noise_clip: float = 0.5  # [C: SB3/Fujimoto default]
    stop_window: int = 40  # episodes [P]
    stop_band: float = 100.0  # J/kg [P]
    eval_every: int = 1000  # steps between deterministic evaluations [C]
    keep: str = "best"  # "best" evaluated snapshot or "final" actor [C]

    def __post_init__(self) -> None:
        check_fidelity(self.fidelity, "fidelity")
        if not isinstance(self.max_steps, int) or self.max_steps < 1:
            raise ValueError(f"max_steps must be a positive integer, got {self.max_steps!r}")
        if self.keep not in ("best", "final"):
            raise ValueError(f"keep must be 'best' or 'final', got {self.keep!r}")
        if not (self.lr_start > 0 and self.lr_end > 0):
            raise ValueError("learning rates must be > 0")

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["net_arch"] = list(self.net_arch)
        return data


class LogLinearSchedule:
    """SB3 learning-rate schedule: ``start * (end / start) ** (1 - progress_remaining)``.

    SB3 passes ``progress_remaining = 1 - steps / total_timesteps`` (1 at the start, 0 at the cap),
    so the rate falls exponentially in steps from ``start`` to ``end`` at the step cap [C].
    """

    def __init__(self, start: float, end: float) -> None:
        self.start, self.end = float(start), float(end)

    def __call__(self, progress_remaining: float) -> float:
        done = min(max(1.0 - float(progress_remaining), 0.0), 1.0)
        return self.start * (self.end / self.start) ** done


def moving_average(values: Sequence[float], window: int) -> np.ndarray:
    """MA_i = mean(values[i-window+1 .. i]) for i >= window-1 (length len(values) - window + 1)."""
    arr = np.asarray(values, dtype=float)
    if len(arr) < window:
        return np.zeros(0)
    cumulative = np.concatenate([[0.0], np.cumsum(arr)])
    return (cumulative[window:] - cumulative[:-window]) / window


@dataclass(frozen=True)
class ProgressUpdate:
    """What a training run reports now and then (every ~1000 steps and at its end)."""

    seed: int
    steps: int
    max_steps: int
    episodes: int
    ma40: float | None  # J/kg, the latest 40-episode moving average (None before 40 counted episodes)
    best_eval: float | None  # J/kg
    done: bool = False


@dataclass(frozen=True)
class SeedResult:
    """One seed's run. Returns in J/kg; wall time in s."""

    seed: int
    steps: int
    episodes: int
    wall_s: float
    final_ma40: float | None  # moving average of the last 40 counted episodes at the stop
    eval_return: float  # deterministic training-scenario return of the kept actor
    eval_step: int  # the step at which the kept actor was evaluated
    final_eval_return: float  # deterministic return of the actor at the stop
    stopped_by: str  # "rule" or "cap"
    policy_path: str
    steps_per_s: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class TrainingSummary:
    """All seeds' results and the chosen one."""

    config: TrainingConfig
    results: tuple[SeedResult, ...]
    chosen_seed: int
    chosen_path: str
    out_dir: str
    wall_s: float
    jobs: int = 1
    selection: dict[str, Any] | None = None  # the rule and each seed's mean over its flights (J/kg)

    def to_dict(self) -> dict[str, Any]:
        return {"config": self.config.to_dict(), "results": [r.to_dict() for r in self.results],
                "chosen_seed": self.chosen_seed, "chosen_path": self.chosen_path, "out_dir": self.out_dir,
                "wall_s": self.wall_s, "jobs": self.jobs, "selection": self.selection}

    def table(self) -> str:
        """A plain-text table, one line per seed."""
        lines = [f"{'seed':>4} {'steps':>6} {'episodes':>8} {'wall s':>7} {'steps/s':>7} {'MA40':>8} "
                 f"{'eval':>8} {'at step':>7} {'final eval':>10} stopped_by"]
        for r in self.results:
            ma = f"{r.final_ma40:8.1f}" if r.final_ma40 is not None else f"{'-':>8}"
            mark = " *" if r.seed == self.chosen_seed else ""
            lines.append(f"{r.seed:>4} {r.steps:>6} {r.episodes:>8} {r.wall_s:>7.0f} {r.steps_per_s:>7.0f} "
                         f"{ma} {r.eval_return:>8.1f} {r.eval_step:>7} {r.final_eval_return:>10.1f} "
                         f"{r.stopped_by}{mark}")
        return "\n".join(lines)


def actor_state(model: Any) -> dict[str, torch.Tensor]:
    """The SB3 TD3 actor's ``mu`` tensors, renamed to :func:`soarbench.baselines.td3.policy.build_mlp`'s layout.

    ``create_mlp`` builds Linear, ReLU, ..., Linear, Tanh — the same indices as ``build_mlp``; SB3's
    ``FlattenExtractor`` has no parameters, so ``mu`` is the whole actor.
    """
    return {name.replace("mu.", "layers.", 1): t.detach().cpu().clone()
            for name, t in model.actor.state_dict().items() if name.startswith("mu.")}


def evaluate_actor(model: Any, env: Any) -> tuple[float, str]:
    """One deterministic episode (no exploration noise) on ``env``; (return J/kg, end reason)."""
    obs, _ = env.reset(seed=0)
    total = 0.0
    while True:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        if terminated or truncated:
            return total, str(info["end_reason"])


def _make_callback_class():
    from stable_baselines3.common.callbacks import BaseCallback

    class PlateauStop(BaseCallback):
        """Tracks episode returns, applies the stop rule, evaluates and keeps the best actor snapshot.

        One training environment (SB3 wraps it in a DummyVecEnv of size 1).
        """

        def __init__(self, config: TrainingConfig, seed: int, eval_env: Any,
                     report: Callable[[ProgressUpdate], None] | None) -> None:
            super().__init__(verbose=0)
            self.config, self.seed, self.eval_env, self.report = config, seed, eval_env, report
            self.episodes: list[dict[str, Any]] = []
            self.counted: list[float] = []
            self.evals: list[dict[str, Any]] = []
            self._return, self._length, self._first_step = 0.0, 0, 1
            self.best: tuple[float, int, dict[str, torch.Tensor]] | None = None
            self.stopped_by = "cap"

        def _ma40(self) -> float | None:
            window = self.config.stop_window
            return float(np.mean(self.counted[-window:])) if len(self.counted) >= window else None

        def evaluate(self) -> float:
            value, reason = evaluate_actor(self.model, self.eval_env)
            step = int(self.num_timesteps)
            lr = float(self.model.lr_schedule(self.model._current_progress_remaining))
            self.evals.append({"step": step, "eval_return": value, "end_reason": reason, "learning_rate": lr})
            if self.best is None or value > self.best[0]:
                self.best = (value, step, actor_state(self.model))
            return value

        def _on_step(self) -> bool:
            reward = float(self.locals["rewards"][0])
            done = bool(self.locals["dones"][0])
            self._return += reward
            self._length += 1
            step = int(self.num_timesteps)
            keep_going = True
            if done:
                counted = self._first_step > self.config.learning_starts
                info = self.locals["infos"][0]
                if counted:
                    self.counted.append(self._return)
                self.episodes.append({
                    "episode": len(self.episodes) + 1, "first_step": self._first_step, "last_step": step,
                    "return_J_per_kg": self._return, "length_steps": self._length,
                    "end_reason": info.get("end_reason"), "counted": counted, "ma40": self._ma40(),
                })
                self._return, self._length, self._first_step = 0.0, 0, step + 1
                if counted and plateau_reached(self.counted, self.config.stop_window, self.config.stop_band):
                    self.stopped_by = "rule"
                    keep_going = False
            if step >= self.config.learning_starts and step % self.config.eval_every == 0:
                self.evaluate()
            if self.report is not None and (step % 1000 == 0):
                best = self.best[0] if self.best else None
                self.report(ProgressUpdate(self.seed, step, self.config.max_steps, len(self.episodes),
                                           self._ma40(), best))
            return keep_going

    return PlateauStop


def _write_csv(path: Path, rows: list[dict[str, Any]], columns: Sequence[str]) -> None:
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(columns))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in columns})


def curve_summary(episodes: list[dict[str, Any]], evals: list[dict[str, Any]],
                  window: int) -> dict[str, Any]:
    """A compact training curve for the manifest: MA40 every 10 counted episodes, every evaluation."""
    counted = [e["return_J_per_kg"] for e in episodes if e["counted"]]
    ma = moving_average(counted, window)
    ends = [e["last_step"] for e in episodes if e["counted"]]
    points = [{"episode": i + window, "step": ends[i + window - 1], "ma40": round(float(v), 2)}
              for i, v in enumerate(ma) if (i + window) % 10 == 0 or i == len(ma) - 1]
    return {
        "episodes": len(episodes), "counted_episodes": len(counted),
        "warmup_episodes": len(episodes) - len(counted),
        "return_stats_counted": {"min": float(np.min(counted)), "mean": float(np.mean(counted)),
                                 "max": float(np.max(counted))} if counted else None,
        "ma40": points,
        "evals": [{"step": e["step"], "return": round(e["eval_return"], 2)} for e in evals],
    }


def train_seed(seed: int, config: TrainingConfig, out_dir: str | Path,
               report: Callable[[ProgressUpdate], None] | Any | None = None) -> SeedResult:
    """Train one agent (one seed) and write its files; see the module docstring.

    Args:
        seed: the SB3 seed (torch, numpy, action sampling).
        config: the run's configuration.
        out_dir: where ``seed_<seed>.*`` go.
        report: a callable taking :class:`ProgressUpdate`, or a queue (``put``), or None.
    """
    from stable_baselines3 import TD3
    from stable_baselines3.common.noise import NormalActionNoise

    from soarbench.baselines.td3.circling import record_circling_side
    from soarbench.baselines.td3.policy import MLPSpec, action_spec, build_mlp, observation_spec, save_network
    from soarbench.env import TORQUE_SCALE, ThermalSoaringEnv, training_scenario

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if report is not None and not callable(report):
        sink = report
        report = sink.put  # a multiprocessing queue from train_td3(jobs > 1)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny networks: threads only add overhead, and seeds run side by side
    try:
        scenario = training_scenario()
        env = ThermalSoaringEnv(scenario=scenario, fidelity=config.fidelity)
        eval_env = ThermalSoaringEnv(scenario=scenario, fidelity=config.fidelity)
        noise = NormalActionNoise(mean=np.zeros(2), sigma=config.action_noise_std * np.ones(2))
        model = TD3(
            "MlpPolicy", env, learning_rate=LogLinearSchedule(config.lr_start, config.lr_end),
            buffer_size=config.buffer_size, learning_starts=config.learning_starts,
            batch_size=config.batch_size, tau=config.polyak, gamma=config.gamma,
            train_freq=config.train_freq, gradient_steps=config.gradient_steps, action_noise=noise,
            policy_delay=config.policy_delay, target_policy_noise=config.target_policy_noise,
            target_noise_clip=config.target_noise_clip,
            policy_kwargs={"net_arch": list(config.net_arch)}, seed=seed, device="cpu", verbose=0,
        )
        callback = _make_callback_class()(config, seed, eval_env, report)
        started = time.perf_counter()
        model.learn(total_timesteps=config.max_steps, callback=callback, progress_bar=False)
        wall = time.perf_counter() - started
        steps = int(model.num_timesteps)
        if not callback.evals or callback.evals[-1]["step"] != steps:
            callback.evaluate()  # the actor at the stop is always evaluated
        final_eval = callback.evals[-1]["eval_return"]
        best_value, best_step, best_state = callback.best  # type: ignore[misc]
        if config.keep == "final":
            best_value, best_step, best_state = final_eval, steps, actor_state(model)

        spec = MLPSpec(2, tuple(config.net_arch), 2, "relu", "tanh")
        actor = build_mlp(spec)
        actor.load_state_dict(best_state, strict=True)
        episodes, evals = callback.episodes, callback.evals
        final_ma = callback._ma40()
        stem = out / f"seed_{seed}"
        manifest = {
            "name": f"td3-seed-{seed}",
            "description": "TD3 actor (Aerospace 10(10):895 Sec. 3) trained with soarbench's brief protocol; "
                           "input [tau, w], output [pitch, roll] in [-1, 1]",
            "observation": observation_spec(TORQUE_SCALE),
            "action": action_spec(),
            "training": {
                "algorithm": "TD3 (stable-baselines3)", "seed": seed, "fidelity": config.fidelity,
                "config": config.to_dict(), "scenario": scenario.to_dict(),
                "scenario_digest": scenario.digest(),
                "steps": steps, "episodes": len(episodes), "wall_s": round(wall, 2),
                "stopped_by": callback.stopped_by, "final_ma40": final_ma,
                "kept": config.keep, "kept_step": best_step, "kept_eval_return": best_value,
                "final_eval_return": final_eval,
                "torch": torch.__version__, "stable_baselines3": _sb3_version(),
            },
            "training_curve": curve_summary(episodes, evals, config.stop_window),
        }
        save_network(actor, spec, stem, "td3-actor", manifest)
        record_circling_side(stem)  # the side strategy symmetry feeds it (soarbench.baselines.td3.circling)
        _write_csv(out / f"seed_{seed}_episodes.csv", episodes,
                   ["episode", "first_step", "last_step", "return_J_per_kg", "length_steps", "end_reason",
                    "counted", "ma40"])
        _write_csv(out / f"seed_{seed}_evals.csv", evals,
                   ["step", "eval_return", "end_reason", "learning_rate"])
        if report is not None:
            report(ProgressUpdate(seed, steps, config.max_steps, len(episodes), final_ma, best_value,
                                  done=True))
        return SeedResult(seed, steps, len(episodes), round(wall, 2), final_ma, float(best_value),
                          int(best_step),
                          float(final_eval), callback.stopped_by, str(stem.with_suffix(".json")),
                          round(steps / wall, 1) if wall > 0 else math.inf)
    finally:
        torch.set_num_threads(threads)


def _sb3_version() -> str:
    import stable_baselines3

    return stable_baselines3.__version__


def finished_seed(out_dir: str | Path, seed: int, config: TrainingConfig) -> SeedResult | None:
    """The result of seed ``seed`` already trained in ``out_dir`` with ``config``, or None (then it trains).

    A seed counts as finished when its actor loads (the weights are the bytes its manifest hashes), its
    manifest records this seed, this configuration, the training scenario's digest (which carries the model
    version, so an actor of an older plant is retrained) and its circling side, and both of its logs exist
    (the evaluation log is written last). Its result is read back from the manifest.
    """
    from soarbench.baselines.td3.policy import ActorPolicy, PolicyFileError
    from soarbench.env import training_scenario

    stem = Path(out_dir) / f"seed_{int(seed)}"
    if not all(stem.with_name(f"{stem.name}{end}").is_file() for end in (".json", "_episodes.csv", "_evals.csv")):
        return None
    try:
        manifest = ActorPolicy.load(stem.with_suffix(".json")).manifest
    except PolicyFileError:
        return None
    training = manifest.get("training") or {}
    if (training.get("seed") != seed or training.get("config") != config.to_dict()
            or training.get("scenario_digest") != training_scenario().digest() or "circling_side" not in manifest):
        return None
    steps, wall = int(training["steps"]), float(training["wall_s"])
    return SeedResult(seed, steps, int(training["episodes"]), wall, training.get("final_ma40"),
                      float(training["kept_eval_return"]), int(training["kept_step"]),
                      float(training["final_eval_return"]), str(training["stopped_by"]),
                      str(stem.with_suffix(".json")), round(steps / wall, 1) if wall > 0 else math.inf)


def train_td3(seeds: Sequence[int] = (0, 1, 2, 3, 4), fidelity: str = "sixdof", max_steps: int = 60_000,
              out_dir: str | Path = DEFAULT_OUT, jobs: int = 1,
              progress: Callable[[ProgressUpdate], None] | None = None,
              config: TrainingConfig | None = None, resume: bool = False) -> TrainingSummary:
    """Train one TD3 agent per seed with the brief protocol and write the policies, logs and ``chosen``.

    Args:
        seeds: the seeds (the paper trains five agents [P]).
        fidelity: "sixdof" [P] or "pointmass" [C].
        max_steps: step cap per seed (1 s agent steps) when the stop rule does not fire.
        out_dir: output folder (created).
        jobs: seeds trained at once; > 1 uses that many spawned processes.
        progress: called with :class:`ProgressUpdate` every ~1000 steps of each seed and at its end
            (in the calling process, also when ``jobs > 1``).
        config: every other setting; ``fidelity`` and ``max_steps`` override its fields.
        resume: keep every seed already finished in ``out_dir`` with this configuration
            (:func:`finished_seed`) instead of training it again; the others train. A run stopped part-way
            (killed, a session ended) is continued by the same command with ``resume=True``.

    Returns:
        The :class:`TrainingSummary` (also written as ``summary.json``).
    """
    seeds = [int(s) for s in seeds]
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise ValueError(f"seeds must be distinct non-negative integers, got {seeds}")
    if not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    config = replace(config or TrainingConfig(), fidelity=fidelity, max_steps=int(max_steps))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    results: list[SeedResult] = []
    kept = [r for r in (finished_seed(out, seed, config) for seed in seeds) if r is not None] if resume else []
    for result in kept:
        if progress is not None:
            progress(ProgressUpdate(result.seed, result.steps, config.max_steps, result.episodes, result.final_ma40,
                                    result.eval_return, done=True))
    results.extend(kept)
    to_train = [seed for seed in seeds if seed not in {r.seed for r in kept}]
    if len(to_train) <= 1 or jobs == 1:
        for seed in to_train:
            results.append(train_seed(seed, config, out, progress))
        results.sort(key=lambda r: seeds.index(r.seed))
    else:
        # spawned workers (fork would copy torch/CasADi state from this process), all killed at once by an
        # interrupt or the CLI's SIGTERM (soarbench.harness.executors.process_pool, as every pool of soarbench)
        with mp.get_context("spawn").Manager() as manager, process_pool(min(jobs, len(to_train))) as pool:
            updates = manager.Queue()
            pending = {pool.submit(train_seed, seed, config, out, updates) for seed in to_train}
            while pending:
                finished, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                drain(updates, progress)
                for future in finished:
                    results.append(future.result())
            drain(updates, progress)
        results.sort(key=lambda r: seeds.index(r.seed))
    # the paper's selection: the best mean over Table 2's four starts (soarbench.baselines.td3.select)
    best, means = select(out, seeds=[r.seed for r in results], fidelity=config.fidelity)
    chosen = out / "chosen.json"
    summary = TrainingSummary(config, tuple(results), best, str(chosen), str(out),
                              round(time.perf_counter() - started, 2), jobs,
                              {"rule": RULE, "means_J_per_kg": {str(seed): round(value["mean"], 2)
                                                                for seed, value in sorted(means.items())}})
    (out / "summary.json").write_text(json.dumps(summary.to_dict(), indent=2) + "\n")
    return summary




__all__ = [
    "DEFAULT_OUT", "LogLinearSchedule", "ProgressUpdate", "SeedResult", "TrainingConfig", "TrainingSummary",
    "curve_summary", "finished_seed", "moving_average", "plateau_reached", "train_seed", "train_td3",
]

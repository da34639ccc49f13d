"""The paper's "optimised TD3" (Aerospace 10(10):895, 2023, Sec. 4.1): correction module + strategy symmetry.

Both act around the *frozen* trained actor; neither changes a weight of it [P].

Correction module [P]: the constant torque scale k = 100 in tau = k (w_L - w_R) is replaced by
k(w), given by one of two small networks: ``strong`` for w >= w_th and ``weak`` for w < w_th,
w_th = 0.1 m/s [P]. How the networks are made (:func:`train_correction`):

1. *k sweep* [P]: the frozen actor flies the training thermal from many start positions (a polar grid
   of radii x bearings around the thermal centre, heading +x, h0 = 100 m, V0 = 8 m/s [C]), once for each
   of 20 values of k log-spaced over [10, 1000] [C] (the environment computes tau with that k);
   the total reward (J/kg) of each flight is recorded.
2. *best k per position* [P]: at each start the k with the largest total reward (ties within
   1e-6 J/kg: the one closest to 100 in log scale [C]). A start is *uninformative* and dropped when every k
   gives the same reward to within 1 J/kg [C] (far from the thermal, w and tau are ~0 whatever k is).
3. *w -> k pairs* [I]: the paper maps "initial position -> best k" to "w -> k"; here each start gives
   one pair (w0, best k), w0 the updraft at the start position, i.e. the w of the first observation
   the agent acts on. (The alternative, labelling every w seen along the best-k flight with that k,
   mixes the strong updraft near the centre into far starts' labels; it is not used.)
4. *fit* [C]: each branch is an MLP 1 -> [8] tanh -> 1 fitted by full-batch Adam to
   ``log10 k`` on the feature ``u = log10(max(w, 1e-6 m/s))``; its output is clipped to [1, 3]
   (k in [10, 1000], the swept range) and k = 10 ** output. A branch with fewer than 2 informative
   pairs is fitted to the constant k = 100 (the uncorrected agent) and says so in its manifest.

In flight the agent receives ``tau_c = k(w) (w_L - w_R)``, k evaluated at the current w.

Strategy symmetry [P]: the agent always receives the tau of the side it learnt best, ``-|tau|`` for an
actor that circles clockwise (tau < 0, the paper's) and ``+|tau|`` for one that circles counter-clockwise
(its manifest's ``circling_side``, measured by :mod:`soarbench.baselines.td3.circling` [C]); its roll command is
negated when the true tau lies on the other side; the pitch command is left as it is [P]. With both on,
the sign is that of the corrected tau (k(w) > 0, so the same as tau's).

Controllers: ``optimised-td3`` (both), ``td3-symmetry`` and ``td3-correction`` (each alone, ablations).
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from soarbench.baselines.td3.circling import CLOCKWISE, SIDES, circling_side
from soarbench.baselines.td3.controllers import DEFAULT_ACTOR, POLICY_DIR, TD3Controller, shipped_seeds
from soarbench.baselines.td3.policy import (
    ActorPolicy,
    LoadedNetwork,
    MLPSpec,
    PolicyFileError,
    build_mlp,
    load_network,
    save_network,
)
from soarbench.env import TORQUE_SCALE, ThermalSoaringEnv, ThermalSoaringVectorEnv, training_scenario
from soarbench.harness.executors import process_pool
from soarbench.scenarios import Scenario, StartState

W_THRESHOLD = 0.1  # m/s, strong/weak boundary [P]
K_RANGE = (10.0, 1000.0)  # swept and allowed k [C]
W_FLOOR = 1e-6  # m/s, floor of the log feature [C]
CORRECTION_DIR = POLICY_DIR / "correction"
DEFAULT_STRONG = CORRECTION_DIR / "strong.json"
DEFAULT_WEAK = CORRECTION_DIR / "weak.json"
DEFAULT_K_VALUES = tuple(float(k) for k in np.logspace(1.0, 3.0, 20))
# polar grid of starts around the thermal centre [C]: radii (m) x bearings (deg from +x towards +y)
# (dense around r = 105 m, where w = w_th = 0.1 m/s, so both branches see data near their boundary)
DEFAULT_RADII = (10.0, 15.0, 22.0, 30.0, 38.0, 45.0, 52.0, 60.0, 65.0, 70.0, 75.0, 80.0, 85.0, 90.0, 95.0,
                 100.0, 104.0, 106.0, 110.0, 115.0, 120.0, 125.0, 130.0, 137.0, 145.0, 152.0, 160.0, 170.0,
                 180.0, 190.0, 200.0, 225.0, 250.0, 300.0, 400.0, 500.0)
DEFAULT_BEARINGS = (0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0)
UNINFORMATIVE_SPREAD = 1.0  # J/kg [C]
CORRECTION_SPEC = MLPSpec(1, (8,), 1, "tanh", "none")


def feature(w: Any) -> np.ndarray:
    """The correction networks' input: log10(max(w, W_FLOOR)), w in m/s [C]."""
    return np.log10(np.maximum(np.asarray(w, dtype=np.float64), W_FLOOR))


class CorrectionNet:
    """One branch of the correction module, read from file: w (m/s) -> k (dimensionless)."""

    def __init__(self, network: LoadedNetwork) -> None:
        spec = network.spec
        if spec.input_dim != 1 or spec.output_dim != 1:
            raise PolicyFileError(f"{network.path}: a correction network maps w to k (1 -> 1), "
                                  f"got {spec.input_dim} -> {spec.output_dim}")
        transform = network.manifest.get("transform", {})
        if transform.get("input") != "log10(max(w, w_floor))" or transform.get("w_floor") != W_FLOOR \
                or transform.get("log10_k_range") != [math.log10(K_RANGE[0]), math.log10(K_RANGE[1])]:
            raise PolicyFileError(f"{network.path}: transform differs from this soarbench's "
                                  f"(log10 feature, floor {W_FLOOR}, k in {list(K_RANGE)})")
        self.network = network
        self.branch = str(network.manifest.get("branch"))
        self.sha256 = network.sha256

    @classmethod
    def load(cls, path: str | Path) -> CorrectionNet:
        return cls(load_network(path, kind="correction-k"))

    def __call__(self, w: Any) -> np.ndarray:
        w = np.asarray(w, dtype=np.float64)
        out = self.network(feature(w).reshape(-1, 1)).reshape(w.shape)
        return 10.0 ** np.clip(out, math.log10(K_RANGE[0]), math.log10(K_RANGE[1]))


class CorrectionModule:
    """k(w): ``strong(w)`` where w >= ``threshold`` (0.1 m/s [P]), ``weak(w)`` below."""

    def __init__(self, strong: CorrectionNet, weak: CorrectionNet, threshold: float = W_THRESHOLD) -> None:
        self.strong, self.weak, self.threshold = strong, weak, float(threshold)

    @classmethod
    def load(cls, strong: str | Path | None = None, weak: str | Path | None = None) -> CorrectionModule:
        return cls(CorrectionNet.load(strong or DEFAULT_STRONG), CorrectionNet.load(weak or DEFAULT_WEAK))

    def is_strong(self, w: Any) -> np.ndarray:
        """True where the strong branch applies (w >= threshold)."""
        return np.asarray(w, dtype=np.float64) >= self.threshold

    def k(self, w: Any) -> np.ndarray:
        """The torque scale for each updraft w (m/s); same shape as w."""
        w = np.asarray(w, dtype=np.float64)
        return np.where(self.is_strong(w), self.strong(w), self.weak(w))


def _fitted_around(seed: int) -> bool:
    """Whether ``correction/seed_<seed>/``'s two networks were fitted around that seed's shipped actor."""
    folder = CORRECTION_DIR / f"seed_{int(seed)}"
    if not (folder / "strong.json").is_file() or not (folder / "weak.json").is_file():
        return False
    actor = ActorPolicy.load(DEFAULT_ACTOR.with_name(f"seed_{int(seed)}.json")).sha256
    return all(CorrectionNet.load(folder / f"{branch}.json").network.manifest.get("training", {})
               .get("frozen_actor_sha256") == actor for branch in ("strong", "weak"))


class _AugmentedTD3(TD3Controller):
    """The frozen TD3 actor with the correction module and/or strategy symmetry around it."""

    use_correction = True
    use_symmetry = True

    @classmethod
    def population(cls) -> tuple[int, ...]:
        """The shipped seeds this variant can fly: with the correction module, the seeds whose own correction
        networks ship (``correction/seed_<N>/``, fitted around that seed's actor: their ``frozen_actor_sha256``)."""
        seeds = shipped_seeds()
        if not cls.use_correction:
            return seeds
        return tuple(seed for seed in seeds if _fitted_around(seed))

    @classmethod
    def for_seed(cls, seed: int) -> _AugmentedTD3:
        """Training seed ``seed``'s actor with its own correction networks (``correction/seed_<N>/``)."""
        folder = CORRECTION_DIR / f"seed_{int(seed)}"
        strong, weak = (folder / "strong.json", folder / "weak.json") if cls.use_correction else (None, None)
        controller = cls(policy=DEFAULT_ACTOR.with_name(f"seed_{int(seed)}.json"), strong=strong, weak=weak)
        controller.name = f"{cls.name}@{int(seed)}"
        return controller

    def __init__(self, policy: str | Path | None = None, strong: str | Path | None = None,
                 weak: str | Path | None = None) -> None:
        super().__init__(policy)
        self.correction = CorrectionModule.load(strong, weak) if self.use_correction else None
        # the side the actor learnt (soarbench.baselines.td3.circling, measured once and kept in its manifest)
        self.side = circling_side(self.actor.manifest, self.actor.network.path) if self.use_symmetry else None
        parts = [self.actor.sha256, f"correction={self.use_correction}", f"symmetry={self.use_symmetry}"]
        if self.correction is not None:
            parts += [self.correction.strong.sha256, self.correction.weak.sha256]
        if self.side not in (None, CLOCKWISE):  # the clockwise side is what symmetry always fed: same versions
            parts.append(f"side={self.side}")
        if self.correction is not None:  # the k sweep's flights trained the module: in-sample for it
            starts = (self.correction.strong.network.manifest.get("training") or {}).get("starts") or ()
            self.training_scenario_digests = (*self.training_scenario_digests, *sweep_digests(starts))
        # one hash of every file and switch that changes behaviour
        self.version = hashlib.sha256("|".join(parts).encode()).hexdigest()[:12]

    def torque(self, difference: Any, w: Any) -> np.ndarray:
        """tau fed to the correction stage: k(w) (w_L - w_R), or k = 100 without correction (m/s)."""
        difference = np.asarray(difference, dtype=np.float64)
        k = self.correction.k(w) if self.correction is not None else self.torque_scale
        return k * difference

    def _commands(self, difference: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        difference, w = np.broadcast_arrays(np.asarray(difference, dtype=np.float64),
                                            np.asarray(w, dtype=np.float64))
        tau = self.torque(difference, w)
        if not self.use_symmetry:
            return self.actor.policy_map(tau, w)
        learnt = SIDES[self.side]  # the sign of tau on the side the actor learnt
        theta, phi = self.actor.policy_map(learnt * np.abs(tau), w)
        # on the other side the agent flew the mirror image: mirror its roll back
        return theta, np.where(tau * learnt < 0, -phi, phi)


class OptimisedTD3(_AugmentedTD3):
    """``optimised-td3``: correction module and strategy symmetry [P]."""

    name = "optimised-td3"
    use_correction = True
    use_symmetry = True


class TD3Symmetry(_AugmentedTD3):
    """``td3-symmetry``: strategy symmetry only (ablation)."""

    name = "td3-symmetry"
    use_correction = False
    use_symmetry = True


class TD3Correction(_AugmentedTD3):
    """``td3-correction``: correction module only (ablation)."""

    name = "td3-correction"
    use_correction = True
    use_symmetry = False


# --------------------------------------------------------------------------------------------------
# making the correction networks


def polar_starts(radii: Sequence[float] = DEFAULT_RADII,
                 bearings_deg: Sequence[float] = DEFAULT_BEARINGS) -> list[tuple[float, float]]:
    """Start positions (x, y) in m at each radius and bearing around the thermal centre (the origin)."""
    return [(round(r * math.cos(math.radians(b)), 6), round(r * math.sin(math.radians(b)), 6))
            for r in radii for b in bearings_deg]


def fly_with_scale(actor: ActorPolicy, scenario: Scenario, k: float, fidelity: str) -> tuple[float, float]:
    """One flight of the frozen actor with torque scale k; returns (total reward J/kg, w0 m/s)."""
    env = ThermalSoaringEnv(scenario=scenario, fidelity=fidelity, torque_scale=k)
    obs, _ = env.reset(seed=0)
    w0 = float(obs[1])
    total = 0.0
    while True:
        action = actor.actions(obs[0], obs[1])  # the env's obs is already float32 [tau_k, w]
        obs, reward, terminated, truncated, _ = env.step(action)
        total += reward
        if terminated or truncated:
            return total, w0


def fly_scales(actor: ActorPolicy, scenario: Scenario, k_values: Sequence[float],
               fidelity: str) -> tuple[list[float], float]:
    """The frozen actor flies ``scenario`` once per k, all k at once in one vector environment.

    Same flights as :func:`fly_with_scale` (the vector env steps the same Plant Function), 5-10x
    faster. The vector env reports tau with k = 1, i.e. w_L - w_R in float32; the agent gets k times
    that (float32 keeps the relative precision of a small difference, so this equals k (w_L - w_R) to
    ~1e-7). Returns (total reward per k in J/kg, w0 in m/s).
    """
    k = np.asarray(k_values, dtype=np.float64)
    envs = ThermalSoaringVectorEnv(num_envs=len(k), scenario=scenario, fidelity=fidelity, torque_scale=1.0)
    obs, _ = envs.reset(seed=0)
    w0 = float(obs[0, 1])
    totals = np.zeros(len(k))
    flying = np.ones(len(k), dtype=bool)
    while flying.any():
        actions = actor.actions(k * obs[:, 0].astype(np.float64), obs[:, 1])
        obs, rewards, terminated, truncated, _ = envs.step(actions)
        totals += np.where(flying, rewards, 0.0)
        flying &= ~(terminated | truncated)  # the step after an end is an autoreset: ignored
    return totals.tolist(), w0


def sweep_scenario(x: float, y: float) -> Scenario:
    """The k sweep's flight from start (x, y) m: the training thermal, heading +x, h0 = 100 m, V0 = 8 m/s."""
    return replace(training_scenario(), name=f"k-sweep-{x:g}-{y:g}", start=StartState(x=x, y=y))


def sweep_digests(starts: Sequence[Sequence[float]]) -> tuple[str, ...]:
    """The scenario digests of the k sweep's flights from ``starts`` ((x, y) m each)."""
    return tuple(sweep_scenario(float(x), float(y)).digest() for x, y in starts)


def _sweep_start(args: tuple[str, tuple[float, float], tuple[float, ...], str]) -> dict[str, Any]:
    actor_path, (x, y), k_values, fidelity = args
    torch.set_num_threads(1)
    actor = _cached_actor(actor_path)
    scenario = sweep_scenario(x, y)
    rewards, w0 = fly_scales(actor, scenario, k_values, fidelity)
    return {"x": x, "y": y, "w0": w0, "rewards": rewards}


_ACTORS: dict[str, ActorPolicy] = {}


def _cached_actor(path: str) -> ActorPolicy:
    """Load once per process (the sweep calls this once per start)."""
    if path not in _ACTORS:
        _ACTORS[path] = ActorPolicy.load(path)
    return _ACTORS[path]


@dataclass(frozen=True)
class SweepPoint:
    """One start of the k sweep: its rewards per k (J/kg) and the pair it gives (if informative)."""

    x: float
    y: float
    w0: float  # m/s, updraft at the start
    rewards: tuple[float, ...]
    best_k: float
    informative: bool


def best_k(rewards: Sequence[float], k_values: Sequence[float]) -> tuple[float, bool]:
    """The k of the largest reward (ties within 1e-6 J/kg: closest to 100 in log) and informativeness."""
    r = np.asarray(rewards, dtype=float)
    k = np.asarray(k_values, dtype=float)
    informative = float(r.max() - r.min()) > UNINFORMATIVE_SPREAD
    tied = np.flatnonzero(r >= r.max() - 1e-6)
    pick = tied[np.argmin(np.abs(np.log10(k[tied]) - math.log10(TORQUE_SCALE)))]
    return float(k[pick]), informative


def sweep_k(actor_path: str | Path, starts: Sequence[tuple[float, float]], k_values: Sequence[float],
            fidelity: str = "sixdof", jobs: int = 1,
            progress: Callable[[int, int], None] | None = None) -> list[SweepPoint]:
    """Fly the frozen actor from every start with every k (step 1-2 of the module docstring)."""
    tasks = [(str(actor_path), (float(x), float(y)), tuple(float(k) for k in k_values), fidelity)
             for x, y in starts]
    raw: list[dict[str, Any]] = []
    if jobs <= 1:
        for i, task in enumerate(tasks):
            raw.append(_sweep_start(task))
            if progress:
                progress(i + 1, len(tasks))
    else:
        with process_pool(jobs) as pool:  # spawned; an interrupt or SIGTERM kills every worker at once
            for i, result in enumerate(pool.map(_sweep_start, tasks)):
                raw.append(result)
                if progress:
                    progress(i + 1, len(tasks))
    points = []
    for item in raw:
        k_best, informative = best_k(item["rewards"], k_values)
        points.append(SweepPoint(item["x"], item["y"], item["w0"], tuple(item["rewards"]), k_best,
                                 informative))
    return points


def fit_branch(w: Sequence[float], k: Sequence[float], seed: int = 0, iterations: int = 3000,
               learning_rate: float = 0.01) -> tuple[torch.nn.Module, dict[str, Any]]:
    """Fit one correction MLP to pairs (w, k): MSE on log10 k against log10(max(w, floor)) [C].

    Returns the module and a fit record (pairs, RMSE in log10 k, constant fallback flag).
    """
    w_arr, k_arr = np.asarray(w, dtype=float), np.asarray(k, dtype=float)
    with torch.random.fork_rng():  # a seeded initialisation that leaves the caller's generator alone
        torch.manual_seed(seed)
        module = build_mlp(CORRECTION_SPEC).train()
    constant = len(w_arr) < 2
    target = np.log10(k_arr) if not constant else np.array([math.log10(TORQUE_SCALE)])
    if constant:
        with torch.no_grad():  # k = 100 everywhere: zero output weights, bias log10(100)
            last = module.layers[-1]
            last.weight.zero_()
            last.bias.fill_(math.log10(TORQUE_SCALE))
        rmse = 0.0
    else:
        x = torch.as_tensor(feature(w_arr), dtype=torch.float32).reshape(-1, 1)
        y = torch.as_tensor(target, dtype=torch.float32).reshape(-1, 1)
        with torch.no_grad():
            module.layers[-1].bias.fill_(float(y.mean()))
        optimiser = torch.optim.Adam(module.parameters(), lr=learning_rate)
        for _ in range(iterations):
            optimiser.zero_grad()
            loss = torch.mean((module(x) - y) ** 2)
            loss.backward()
            optimiser.step()
        with torch.no_grad():
            rmse = float(torch.sqrt(torch.mean((module(x) - y) ** 2)))
    record = {"pairs": int(len(w_arr)), "rmse_log10_k": rmse, "constant_fallback": constant,
              "iterations": 0 if constant else iterations, "learning_rate": learning_rate, "seed": seed,
              **fit_quality(w_arr, target, module.eval())}
    return module.eval(), record


def fit_quality(w: np.ndarray, target: np.ndarray, module: torch.nn.Module) -> dict[str, float]:
    """How much of the labels' variance (log10 k) the fit explains, and how much any function of w could.

    ``r2``: 1 - SSE/SST of the fitted network. ``explainable_share``: 1 - (variance within groups of
    equal w)/SST: starts at the same updraft (the same radius of a round thermal, other bearings) can
    want different k, and no function of w can tell them apart, so this is the most any w -> k fit can
    reach. Both NaN with fewer than two pairs or labels without variance.
    """
    if len(w) < 2 or float(np.var(target)) == 0.0:
        return {"r2": math.nan, "explainable_share": math.nan}
    with torch.no_grad():
        fitted = module(torch.as_tensor(feature(w), dtype=torch.float32).reshape(-1, 1)).numpy().ravel()
    total = float(np.sum((target - target.mean()) ** 2))
    within = 0.0
    for value in np.unique(np.round(w, 9)):
        group = target[np.round(w, 9) == value]
        within += float(np.sum((group - group.mean()) ** 2))
    return {"r2": 1.0 - float(np.sum((target - fitted) ** 2)) / total, "explainable_share": 1.0 - within / total}


@dataclass(frozen=True)
class CorrectionSummary:
    """What :func:`train_correction` made."""

    strong_path: str
    weak_path: str
    starts: int
    informative: int
    strong_pairs: int
    weak_pairs: int
    wall_s: float
    sweep_csv: str

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def train_correction(policy: str | Path | None = None, out_dir: str | Path = CORRECTION_DIR,
                     fidelity: str = "sixdof", k_values: Sequence[float] = DEFAULT_K_VALUES,
                     starts: Sequence[tuple[float, float]] | None = None, seed: int = 0, jobs: int = 1,
                     progress: Callable[[int, int], None] | None = None) -> CorrectionSummary:
    """Reproduce the correction networks: k sweep, best k per start, (w0, k) pairs, two fits.

    Args:
        policy: the frozen actor (default the shipped ``chosen``).
        out_dir: where ``strong.*``, ``weak.*`` and ``sweep.csv`` go.
        fidelity: plant the sweep flies ("sixdof" [P]).
        k_values: the swept torque scales (default 20 log-spaced in [10, 1000] [C]).
        starts: start positions (x, y) in m (default :func:`polar_starts`).
        seed: the fits' initialisation seed.
        jobs: parallel processes for the sweep.
        progress: called with (starts done, starts total).
    """
    started = time.perf_counter()
    actor_path = Path(policy) if policy is not None else DEFAULT_ACTOR
    actor = ActorPolicy.load(actor_path)  # refuse a bad file before spending minutes
    starts = list(starts) if starts is not None else polar_starts()
    k_values = tuple(float(k) for k in k_values)
    if min(k_values) < K_RANGE[0] - 1e-9 or max(k_values) > K_RANGE[1] + 1e-9:
        raise ValueError(f"k values must lie in {list(K_RANGE)}")
    points = sweep_k(actor_path, starts, k_values, fidelity, jobs, progress)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sweep_csv = out / "sweep.csv"
    with sweep_csv.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["x_m", "y_m", "w0_m_per_s", "best_k", "informative",
                         *[f"reward_k{k:.4g}" for k in k_values]])
        for p in points:
            writer.writerow([p.x, p.y, f"{p.w0:.6g}", f"{p.best_k:.6g}", int(p.informative),
                             *[f"{r:.3f}" for r in p.rewards]])
    paths = {}
    counts = {}
    for branch in ("strong", "weak"):
        chosen = [p for p in points if p.informative and ((p.w0 >= W_THRESHOLD) == (branch == "strong"))]
        module, record = fit_branch([p.w0 for p in chosen], [p.best_k for p in chosen], seed=seed)
        counts[branch] = len(chosen)
        manifest = {
            "name": f"td3-correction-{branch}", "branch": branch, "w_threshold": W_THRESHOLD,
            "description": f"correction module {branch} branch (Aerospace 10(10):895 Sec. 4.1): updraft w -> "
                           f"torque scale k, for w {'>=' if branch == 'strong' else '<'} {W_THRESHOLD} m/s",
            "transform": {"input": "log10(max(w, w_floor))", "w_floor": W_FLOOR, "w_unit": "m/s",
                          "output": "k = 10 ** clip(y, log10_k_range)",
                          "log10_k_range": [math.log10(K_RANGE[0]), math.log10(K_RANGE[1])]},
            "training": {
                "frozen_actor": actor_path.name, "frozen_actor_sha256": actor.sha256, "fidelity": fidelity,
                "k_values": list(k_values), "starts": [list(s) for s in starts],
                "pairs_rule": "one pair per informative start: (w0 at the start, k of the best total "
                              "reward) [I]",
                "uninformative_spread_J_per_kg": UNINFORMATIVE_SPREAD,
                "pairs": [{"x": p.x, "y": p.y, "w0": p.w0, "k": p.best_k} for p in chosen],
                "fit": record, "torch": torch.__version__,
            },
        }
        paths[branch] = save_network(module, CORRECTION_SPEC, out / branch, "correction-k", manifest)
    summary = CorrectionSummary(str(paths["strong"]), str(paths["weak"]), len(points),
                                sum(p.informative for p in points), counts["strong"], counts["weak"],
                                round(time.perf_counter() - started, 2), str(sweep_csv))
    (out / "summary.json").write_text(json.dumps(summary.to_dict(), indent=2) + "\n")
    return summary


__all__ = [
    "CorrectionModule", "CorrectionNet", "CorrectionSummary", "OptimisedTD3", "TD3Correction", "TD3Symmetry",
    "W_THRESHOLD", "best_k", "fit_branch", "polar_starts", "sweep_k", "train_correction",
]

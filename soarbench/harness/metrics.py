"""Metrics: registered specs computed from a recorded trajectory, so a new or corrected metric needs no rerun.

Every metric is a float; NaN where it is undefined (e.g. time to centre without a thermal). Each is a
:class:`MetricSpec` (name, unit, version, a function of the stored trajectory and the scenario's air);
:func:`registered_metrics` lists the built-in ones (:data:`BUILTIN_METRICS`) and the plug-ins of the
entry-point group ``soarbench.metrics``. ``soarbench results STORE --recompute`` computes every
registered metric again from each stored trajectory (:func:`recompute_record`) and stores, beside
the metrics, the version of each metric it computed (``metrics_version`` in the store).

* ``energy_gain_J_per_kg``: E_end - E_0 with E = g h + V^2/2 (V airspeed) — the paper's "energy gain
  independent of mass" [P].
* ``altitude_gain_m``: h_end - h_0.
* ``mean_climb_rate_m_s``: altitude gain / flight duration.
* ``duration_s``: time flown until the episode ended.
* ``time_to_centre_s``: the first time at which the glider is within half a thermal radius of the
  nearest (drifting) thermal centre [C].
* ``captured``: 1 if over the last 30 s of the flight (all of it if shorter) the glider stayed within
  one thermal radius of the same thermal's centre and did not lose altitude, else 0 [C]. Radius: R of
  a bell/Gedeon thermal, Allen's outer radius r2 at the glider's altitude.
* ``control_effort_rad``: mean over steps of the command change |u_k - u_(k-1)| (Euclidean, rad).

Measured at flight time, not functions of the trajectory (:data:`FLIGHT_METRICS`; a recompute keeps them):

* ``decision_time_ms`` / ``decision_time_max_ms``: controller compute time per decision (wall clock).
* ``off_training_fidelity``: 1 if the episode flew a fidelity (plant) the controller does not declare
  in its ``trained_fidelities`` (``soarbench.controllers``), 0 if it flew one it declares, NaN if it
  declares none. The runner sets it from the controller.
* ``in_sample``: 1 if the episode's scenario digest is one the controller declares it was trained or
  selected on (``training_scenario_digests``, ``soarbench.controllers``), 0 if not, NaN if it declares none.
* ``time_budget_s``: the run's per-decision time budget (``--time-budget``) the episode flew under: a
  run parameter kept with the record, so a result is never read without the budget it was flown with.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import math
import threading
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from soarbench import plugins
from soarbench.atmosphere import Air, thermals_of

if TYPE_CHECKING:
    from soarbench.harness.records import EpisodeRecord

ENTRY_POINT_GROUP = "soarbench.metrics"
CAPTURE_WINDOW_S = 30.0
OFF_TRAINING_FIDELITY = "off_training_fidelity"
IN_SAMPLE = "in_sample"
TIME_BUDGET = "time_budget_s"
METRICS_VERSION_KEY = "metrics_version"  # the key of the versions beside the metrics in the store
# measured while flying (wall clock, the controller, the run's options): never from the trajectory
FLIGHT_METRICS = ("decision_time_ms", "decision_time_max_ms", OFF_TRAINING_FIDELITY, IN_SAMPLE, TIME_BUDGET)


class MetricPluginWarning(UserWarning):
    """A metric plug-in that cannot be used (it is skipped), or a metric that raised (it is NaN)."""


@dataclass(frozen=True)
class Episode:
    """What a metric function reads: the stored trajectory, the scenario's air and its description.

    ``trajectory`` maps column names (``t``, the plant's state names such as ``x``, ``y``, ``h``,
    ``airspeed``, then ``pitch_cmd``, ``roll_cmd``, ``tau``, ``w``, ``energy``, ``reward``) to floats
    at 1 s; ``scenario`` is ``Scenario.to_dict()`` ({} where unknown).
    """

    trajectory: Mapping[str, Sequence[float]]
    air: Air
    scenario: Mapping[str, Any] = field(default_factory=dict)

    def column(self, name: str) -> np.ndarray:
        """One trajectory column as float64 (``KeyError`` if it was not recorded)."""
        return _column(self, name)

    @functools.cached_property
    def thermal_distances(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(distance, radius), each (thermals, samples) in m, of the glider to each thermal; None without one."""
        t, h = self.column("t"), self.column("h")
        thermals = thermal_geometry(self.air, t, h)
        if not thermals:
            return None
        x, y = self.column("x"), self.column("y")
        distances = np.array([np.hypot(x - cx, y - cy) for cx, cy, _ in thermals])
        radii = np.array([radius for _, _, radius in thermals])
        return distances, radii


def _column(episode: Episode, name: str) -> np.ndarray:
    cache = episode.__dict__.setdefault("_columns", {})
    if name not in cache:
        cache[name] = np.asarray(episode.trajectory[name], dtype=float)
    return cache[name]


@dataclass(frozen=True)
class MetricSpec:
    """One metric: its name (with the unit in it, ``_m``, ``_s``, ``_J_per_kg``), unit, function and version.

    ``function(episode: Episode) -> float``; NaN where undefined. ``columns`` are the trajectory columns
    it reads: a stored trajectory without one of them (an older record, a reference's own columns)
    keeps the value stored with it. Raise ``version`` whenever the function's numbers change.
    """

    name: str
    unit: str
    function: Callable[[Episode], float]
    version: int = 1
    description: str = ""
    columns: tuple[str, ...] = ()


def thermal_geometry(air: Air, t: np.ndarray, h: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """For each thermal: (centre x, centre y, radius) at the given times and altitudes (m)."""
    return [(*thermal.centre(t), np.asarray(thermal.core_radius(h), dtype=float)) for thermal in thermals_of(air)]


def in_sample(training: Sequence[str] | None, scenario_digest: str) -> float:
    """The ``in_sample`` metric (module docstring) from the declared training scenario digests."""
    if training is None:
        return math.nan
    return 1.0 if scenario_digest in training else 0.0


def off_training_fidelity(trained: Sequence[str] | None, fidelity: str) -> float:
    """The ``off_training_fidelity`` metric (module docstring) from the declared fidelities."""
    if trained is None:
        return math.nan
    return 0.0 if fidelity in trained else 1.0


# ----------------------------------------------------------------------------- the built-in metrics


def energy_gain(episode: Episode) -> float:
    energy = episode.column("energy")
    return float(energy[-1] - energy[0])


def altitude_gain(episode: Episode) -> float:
    h = episode.column("h")
    return float(h[-1] - h[0])


def duration(episode: Episode) -> float:
    t = episode.column("t")
    return float(t[-1] - t[0])


def mean_climb_rate(episode: Episode) -> float:
    h, flown = episode.column("h"), duration(episode)
    return float((h[-1] - h[0]) / flown) if flown > 0 else math.nan


def time_to_centre(episode: Episode) -> float:
    geometry = episode.thermal_distances
    if geometry is None:
        return math.nan
    distances, radii = geometry
    near_centre = np.any(distances <= 0.5 * radii, axis=0)
    if not near_centre.any():
        return math.nan
    t = episode.column("t")
    return float(t[np.argmax(near_centre)] - t[0])


def captured(episode: Episode) -> float:
    geometry = episode.thermal_distances
    if geometry is None:
        return math.nan
    distances, radii = geometry
    t, h = episode.column("t"), episode.column("h")
    window = t >= t[-1] - CAPTURE_WINDOW_S
    inside_one = np.any(np.all(distances[:, window] <= radii[:, window], axis=1))
    return float(inside_one and h[-1] >= h[window][0])


def control_effort(episode: Episode) -> float:
    pitch_cmd = episode.column("pitch_cmd")[1:]
    roll_cmd = episode.column("roll_cmd")[1:]
    if pitch_cmd.size > 1:
        return float(np.mean(np.hypot(np.diff(pitch_cmd), np.diff(roll_cmd))))
    return 0.0


BUILTIN_METRICS: tuple[MetricSpec, ...] = (
    MetricSpec("energy_gain_J_per_kg", "J/kg", energy_gain, 1,
               "E_end - E_0, E = g h + V^2/2 (V airspeed): energy gain independent of mass [P]", ("energy",)),
    MetricSpec("altitude_gain_m", "m", altitude_gain, 1, "h_end - h_0", ("h",)),
    MetricSpec("mean_climb_rate_m_s", "m/s", mean_climb_rate, 1, "altitude gain / flight duration",
               ("t", "h")),
    MetricSpec("duration_s", "s", duration, 1, "time flown until the episode ended", ("t",)),
    MetricSpec("time_to_centre_s", "s", time_to_centre, 1,
               "first time within half a thermal radius of a (drifting) thermal centre [C]", ("t", "x", "y", "h")),
    MetricSpec("captured", "1", captured, 1,
               f"1 if the last {CAPTURE_WINDOW_S:g} s stayed within one radius of one thermal without losing"
               " height, else 0 [C]", ("t", "x", "y", "h")),
    MetricSpec("control_effort_rad", "rad", control_effort, 1,
               "mean command change |u_k - u_(k-1)| per step (Euclidean)", ("pitch_cmd", "roll_cmd")),
)

_PLUGINS: dict[tuple[str, str], MetricSpec | None] = {}  # (name, target) -> spec (None: refused), once per process
_LOCK = threading.Lock()


def _plugin_warning(message: str) -> None:
    # warn_explicit with a location that has no source line: the warning is one line
    warnings.warn_explicit(message, MetricPluginWarning, filename=ENTRY_POINT_GROUP, lineno=0)


def _load_plugin(name: str, target: str, taken: set[str]) -> MetricSpec | None:
    where = f"metric plug-in {name!r} ({target})"
    try:
        module_name, _, attribute = target.partition(":")
        obj: object = importlib.import_module(module_name)
        for part in attribute.split(".") if attribute else ():
            obj = getattr(obj, part)
    except Exception as error:  # noqa: BLE001 - the plug-in's own import, whatever it raises: one line
        reason = " ".join(f"{type(error).__name__}: {error}".split())
        _plugin_warning(f"{where} cannot be loaded ({reason}); it is not computed")
        return None
    if not isinstance(obj, MetricSpec):
        _plugin_warning(f"{where} must name a soarbench.harness.metrics.MetricSpec, got {obj!r:.80};"
                        " it is not computed")
        return None
    if obj.name != name:
        _plugin_warning(f"{where}: the spec's name is {obj.name!r}; it must be the entry point's name;"
                        " it is not computed")
        return None
    if name in taken:
        _plugin_warning(f"{where}: {name!r} is a built-in or flight-time metric and cannot be replaced;"
                        " the plug-in is not computed")
        return None
    return obj


def registered_metrics() -> dict[str, MetricSpec]:
    """Every metric computed from a trajectory: the built-in ones, then the plug-ins (sorted by name).

    A plug-in (entry point ``name = "module:ATTRIBUTE"`` in ``soarbench.metrics``, ``ATTRIBUTE`` a
    :class:`MetricSpec` called ``name``) that cannot be imported, is not a spec or takes a built-in's
    name is skipped with one :class:`MetricPluginWarning` line, once per process.
    """
    specs = {spec.name: spec for spec in BUILTIN_METRICS}
    taken = {*specs, *FLIGHT_METRICS, METRICS_VERSION_KEY}
    entries = plugins.entry_points(ENTRY_POINT_GROUP)
    with _LOCK:
        for ep in entries:
            if (ep.name, ep.value) not in _PLUGINS:
                _PLUGINS[(ep.name, ep.value)] = _load_plugin(ep.name, ep.value, taken)
            spec = _PLUGINS[(ep.name, ep.value)]
            if spec is not None and spec.name not in specs:
                specs[spec.name] = spec
    return specs


# ------------------------------------------------------------------------------------ computing


@dataclass(frozen=True)
class MetricValues:
    """The registered metrics of one episode: values, the version of each computed, and what failed."""

    values: dict[str, float]
    versions: dict[str, int]
    failures: list[str]  # one line per metric that raised ("name: Error: message"); those are NaN
    skipped: tuple[str, ...] = ()  # metrics whose columns the trajectory lacks (not computed)


def evaluate_metrics(air: Air, trajectory: Mapping[str, Sequence[float]],
                     scenario: Mapping[str, Any] | None = None, *,
                     specs: Mapping[str, MetricSpec] | None = None,
                     skip_missing_columns: bool = False) -> MetricValues:
    """Every registered metric (or ``specs``) of one trajectory; one that raises is NaN, never an error.

    ``skip_missing_columns``: a metric whose ``columns`` the trajectory lacks is not computed (a
    recompute keeps its stored value) instead of failing.
    """
    episode = Episode(trajectory, air, scenario or {})
    values: dict[str, float] = {}
    versions: dict[str, int] = {}
    failures: list[str] = []
    skipped: list[str] = []
    for name, spec in (registered_metrics() if specs is None else specs).items():
        if skip_missing_columns and any(column not in trajectory for column in spec.columns):
            skipped.append(name)
            continue
        try:
            value = float(spec.function(episode))
        except Exception as error:  # noqa: BLE001 - a metric's fault is that metric's NaN, never the run's
            value = math.nan
            failures.append(f"{name}: " + " ".join(f"{type(error).__name__}: {error}".split()))
        values[name] = value
        versions[name] = spec.version
    return MetricValues(values, versions, failures, tuple(skipped))


def failure_note(failures: Sequence[str]) -> str:
    """The one-line note of metrics that raised (for a record's message)."""
    return "metric failed, stored as NaN: " + "; ".join(failures)


def decision_time_metrics(decision_times_s: Sequence[float]) -> dict[str, float]:
    """``decision_time_ms`` and ``decision_time_max_ms`` (flight-time measurements) from the times in s."""
    times = np.asarray(decision_times_s, dtype=float)
    return {"decision_time_ms": float(times.mean() * 1e3) if times.size else math.nan,
            "decision_time_max_ms": float(times.max() * 1e3) if times.size else math.nan}


def compute_metrics(air: Air, trajectory: dict[str, Sequence[float]],
                    decision_times_s: Sequence[float], scenario: Mapping[str, Any] | None = None) -> dict[str, float]:
    """All metrics of one episode (module docstring) from its trajectory columns and decision times.

    A registered metric that raises is NaN here, with a :class:`MetricPluginWarning` naming it.
    """
    result = evaluate_metrics(air, trajectory, scenario)
    for line in result.failures:
        warnings.warn(f"metric {line}; stored as NaN", MetricPluginWarning, stacklevel=2)
    return {**result.values, **decision_time_metrics(decision_times_s)}


def has_trajectory(record: EpisodeRecord) -> bool:
    """Whether ``record`` holds a flown trajectory (a solver failure, steady circling and a flight that
    never started hold none: their metrics are not from a trajectory and are never recomputed)."""
    columns = record.trajectory
    return bool(columns) and "t" in columns and len(columns["t"]) > 0


def recompute_record(record: EpisodeRecord) -> tuple[EpisodeRecord, list[str]] | None:
    """``record`` with every registered metric computed again from its stored trajectory, and the failures.

    None for a record without a trajectory (:func:`has_trajectory`): it is left as it is. Metrics that
    are not registered (flight-time measurements, a reference's solver numbers) keep their stored
    values, and so does a metric whose columns the trajectory lacks. The air is the record's scenario
    (``Scenario.from_dict``) with the record's seed, as it was flown.
    """
    from soarbench.scenarios import Scenario

    if not has_trajectory(record):
        return None
    scenario = Scenario.from_dict(record.scenario).with_seed(record.seed)
    result = evaluate_metrics(scenario.air, record.trajectory, record.scenario, skip_missing_columns=True)
    missing = [name for name in result.skipped if name not in record.metrics]
    metrics = {**record.metrics, **result.values, **dict.fromkeys(missing, math.nan)}
    versions = {**record.metrics_version, **result.versions}
    return dataclasses.replace(record, metrics=metrics, metrics_version=versions), result.failures

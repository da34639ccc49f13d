"""The report's figures: matplotlib ``Figure`` objects on the Agg canvas, saved as reproducible PNGs.

No pyplot: every figure is a ``matplotlib.figure.Figure`` of its own (no global state, nothing left
open between figures), drawn under one fixed set of rc parameters (:data:`RC`) so that a user's
``matplotlibrc`` cannot change the bytes, and saved by :func:`save_png` without the "Software" text
chunk (PNG from Agg carries no date), so the same records give byte-identical files.

Figures (the paper's numbers refer to Aerospace 10(10):895, 2023):

* :func:`scenario_figure` — top view of the trajectories over the updraft contours, with altitude
  and energy gain against time (the paper's Figures 5, 6, 10, 11, 12, 14); each optimal-control
  reference has its own dark colour and dash (:func:`reference_style`), the same in every figure;
* :func:`timeseries_figure` — altitude, airspeed and energy gain against time, for scenarios without
  a thermal (Dryden turbulence: the paper's Figure 15);
* :func:`policy_map_figure` — commanded theta and phi over (tau, w) for a controller that is a
  function of the paper's observation (its Figures 7 and 13);
* :func:`profile_figure` — performance profiles of the normalised score S (Agarwal et al. 2021).
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.lines
import numpy as np

# The Agg canvas directly, not matplotlib.use("Agg"): selecting a backend would change the global
# state of a user's session (a notebook's inline backend), and nothing here needs pyplot.
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from soarbench.harness.records import EpisodeRecord, Status
from soarbench.report import analysis as an

DPI = 100
# Fixed drawing parameters: the bytes of a PNG must not depend on a user's matplotlibrc.
RC: dict[Any, Any] = {  # rcParams; matplotlib types their keys as a Literal of every name
    "font.family": "DejaVu Sans",  # ships with matplotlib: the same glyphs on every machine
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 9.0,
    "legend.fontsize": 7.5,
    "figure.dpi": DPI,
    "savefig.dpi": DPI,
    "savefig.bbox": None,
    "text.usetex": False,
    # Names come from user plug-ins: "$" must print as "$", not start mathtext (which can also raise).
    "text.parse_math": False,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "image.cmap": "viridis",
    "path.simplify": True,
    "agg.path.chunksize": 0,
}
# Colours of the non-reference controllers, in the report's controller order (tab10 without grey).
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#bcbd22",
           "#17becf")
# Line styles cycled with the colours: 9 colours x 5 styles (coprime) give 45 distinct pairs, and
# neighbours in the controller order differ in both, so more than ten controllers stay apart. The
# references have dark colours of their own (below), dotted grey is wings-level's.
LINESTYLES: tuple[Any, ...] = ("-", (0, (6, 2)), "-.", (0, (1, 1.2)), (0, (6, 1.5, 1, 1.5, 1, 1.5)))
# The optimal-control references, in the declared order (optimal-interface, optimal-airframe,
# steady-circling): (colour name, colour, dash name, dash) [C]. Colours outside PALETTE, so a reference is
# never mistaken for a controller; distinct dashes, so they stay apart in greyscale too.
REFERENCE_STYLES: tuple[tuple[str, str, str, Any], ...] = (
    ("black", "black", "dashed", (0, (5, 2))),
    ("maroon", "#800000", "dash-dotted", (0, (8, 2, 1.5, 2))),
    ("navy", "#000080", "long-dashed", (0, (12, 3))),
)
GRID_POINTS = 81  # per axis of the updraft contour grid
INSET_RATIO = 6.0  # an inset for the thermal core where the view is this many core radii across or more
LEGEND_COLUMNS = 4


def controller_style(index: int) -> tuple[str, Any]:
    """(colour, line style) of the ``index``-th non-reference controller in the report's order."""
    return PALETTE[index % len(PALETTE)], LINESTYLES[index % len(LINESTYLES)]


def save_png(figure: Figure, path: Path) -> None:
    """Write ``figure`` as PNG with no metadata text (no "Software"; Agg writes no date)."""
    buffer = io.BytesIO()
    with matplotlib.rc_context(RC):
        FigureCanvasAgg(figure)
        figure.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})
    path.write_bytes(buffer.getvalue())


def draw(builder: Callable[[], Figure], path: Path) -> None:
    """Build a figure under :data:`RC` and save it; the figure is dropped afterwards."""
    with matplotlib.rc_context(RC):
        figure = builder()
        save_png(figure, path)
    figure.clear()


def legend_text(text: str) -> str:
    """A label matplotlib shows as given: a leading "_" would hide the entry from the legend."""
    return f" {text}" if text.startswith("_") else text


@dataclass(frozen=True)
class Trace:
    """One flight to draw: its label, record, and whether it is an optimal-control reference."""

    label: str
    record: EpisodeRecord
    reference: bool
    colour: str
    linestyle: Any = "-"


def _reference_index(name: str) -> int:
    names = an.REFERENCE_NAMES
    return names.index(name) if name in names else 0


def reference_style(name: str) -> dict[str, Any]:
    """The line of reference ``name``: its own colour and dash (:data:`REFERENCE_STYLES`) in every figure."""
    _, colour, _, dash = REFERENCE_STYLES[_reference_index(name) % len(REFERENCE_STYLES)]
    return {"color": colour, "linestyle": dash, "linewidth": 1.4}


def reference_legend(names: Sequence[str]) -> str:
    """Caption text for the references drawn: "optimal-interface black dashed, ..."; "" for none."""
    parts = []
    for name in names:
        colour, _, dash, _ = REFERENCE_STYLES[_reference_index(name) % len(REFERENCE_STYLES)]
        parts.append(f"{name} {colour} {dash}")
    return ", ".join(parts)


def trace_style(trace: Trace) -> dict[str, Any]:
    if trace.reference:
        return reference_style(trace.record.controller)
    if trace.record.controller == an.REFERENCE_CONTROLLER:
        return {"color": "0.45", "linestyle": ":", "linewidth": 1.3}
    return {"color": trace.colour, "linestyle": trace.linestyle, "linewidth": 1.2}


# ----------------------------------------------------------------------------------- updraft


def air_from_dict(scenario: dict):
    """Rebuild the scenario's :class:`soarbench.atmosphere.Air` from its ``Scenario.to_dict()``.

    Each component is ``component_class(kind)(**fields)`` (a built-in kind or a plug-in's); JSON lists
    become tuples (frozen fields). Raises ``ValueError`` naming the component when one cannot be rebuilt.
    """
    from soarbench.atmosphere import Air, component_class

    components = []
    for index, data in enumerate(scenario.get("air", []) or []):
        kind = data.get("kind") if isinstance(data, dict) else None
        try:
            cls = component_class(kind)  # type: ignore[arg-type]
        except (KeyError, TypeError):
            raise ValueError(f"air[{index}]: unknown component {data!r:.60}") from None
        fields = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items() if k != "kind"}
        try:
            components.append(cls(**fields))
        except (TypeError, ValueError) as error:
            raise ValueError(f"air[{index}] ({data['kind']}): {error}") from None
    return Air(tuple(components))


def updraft_grid(scenario: dict, north: np.ndarray, east: np.ndarray, altitude: float,
                 t: float = 0.0) -> np.ndarray:
    """Updraft w (m/s, up positive) on the grid ``north`` x ``east`` (m) at ``altitude`` (m), time ``t``.

    Evaluates the scenario's own wind Function (``Air.wind_function()``), mapped over the grid, so the
    contours are the field the glider flew in. Returns an array of shape (len(north), len(east)).
    """
    air = air_from_dict(scenario)
    north_grid, east_grid = np.meshgrid(north, east, indexing="ij")
    points = np.vstack([north_grid.ravel(), east_grid.ravel(), np.full(north_grid.size, altitude)])
    if air.n_parameters == 0:
        return np.zeros(north_grid.shape)
    mapped = air.wind_function().map(points.shape[1])
    params = np.tile(air.parameter_vector()[:, None], (1, points.shape[1]))
    wind = np.asarray(mapped(points, np.full((1, points.shape[1]), t), params), dtype=float)
    return wind[2].reshape(north_grid.shape)


def _thermal_centres(scenario: dict) -> list[tuple[float, float]]:
    centres = []
    for component in scenario.get("air", []) or []:
        if isinstance(component, dict) and an.is_thermal_kind(component.get("kind")):
            try:
                centres.append((float(component.get("x", 0.0)), float(component.get("y", 0.0))))
            except (TypeError, ValueError):
                continue
    return centres


def _extent(traces: Sequence[Trace], scenario: dict) -> tuple[float, float, float, float]:
    """(north min, north max, east min, east max) in m, square, around the flights and thermals."""
    norths, easts = [], []
    for trace in traces:
        x, y = an.column(trace.record, "x"), an.column(trace.record, "y")
        if x is not None and y is not None:
            norths += [float(np.nanmin(x)), float(np.nanmax(x))]
            easts += [float(np.nanmin(y)), float(np.nanmax(y))]
    for cx, cy in _thermal_centres(scenario):
        norths.append(cx)
        easts.append(cy)
    start_x, start_y = an.start_of(scenario)
    if math.isfinite(start_x) and math.isfinite(start_y):
        norths.append(start_x)
        easts.append(start_y)
    if not norths:
        norths, easts = [-100.0, 100.0], [-100.0, 100.0]
    centre_n, centre_e = (min(norths) + max(norths)) / 2, (min(easts) + max(easts)) / 2
    half = max(max(norths) - min(norths), max(easts) - min(easts), 100.0) / 2 * 1.12
    return centre_n - half, centre_n + half, centre_e - half, centre_e + half


# ------------------------------------------------------------------------------------ figures


def _time_axes(ax: Any, traces: Sequence[Trace], quantity: Callable[[EpisodeRecord], np.ndarray | None],
               ylabel: str) -> None:
    for trace in traces:
        t, values = an.column(trace.record, "t"), quantity(trace.record)
        if t is None or values is None or len(values) != len(t):
            continue
        ax.plot(t, values, **trace_style(trace))
    ax.set_ylabel(ylabel)


def _altitude(record: EpisodeRecord) -> np.ndarray | None:
    return an.column(record, "h")


def _energy_gain(record: EpisodeRecord) -> np.ndarray | None:
    energy = an.column(record, "energy")
    return None if energy is None else energy - energy[0]


def _mark_ends(ax: Any, trace: Trace) -> None:
    x, y = an.column(trace.record, "x"), an.column(trace.record, "y")
    if x is None or y is None:
        return
    colour = trace_style(trace)["color"]
    ax.plot([y[0]], [x[0]], marker="o", markersize=4, color=colour, linestyle="none")
    # the end: a cross where a limit ended the flight, a diamond where the controller failed
    marker = {Status.TERMINATED: "x", Status.CONTROLLER_ERROR: "D"}.get(trace.record.status, "s")
    ax.plot([y[-1]], [x[-1]], marker=marker, markersize=6 if marker == "x" else 3.5, color=colour,
            linestyle="none")


def thermal_cores(scenario: dict, altitude: float, t: float = 0.0) -> list[tuple[float, float, float]]:
    """(north, east, core radius) in m of every thermal of ``scenario`` at ``altitude`` and time ``t``,
    asked of the thermal itself (:class:`soarbench.atmosphere.base.Thermal`); [] where the air cannot be rebuilt."""
    from soarbench.atmosphere.base import Thermal

    try:
        air = air_from_dict(scenario)
    except ValueError:
        return []
    cores = []
    for component in air.components:
        if isinstance(component, Thermal):
            north, east = component.centre(t)
            cores.append((float(north), float(east), float(component.core_radius(altitude))))
    return cores


def _legend_below(figure: Figure, traces: Sequence[Trace], top_inches: float, body_inches: float,
                  bottom_inches: float) -> tuple[float, float]:
    """Make room for the legend under the axes: set the figure's height and return the axes' (bottom,
    top) as figure fractions. The legend sits outside the data, so it never hides a flight."""
    rows = math.ceil(len(traces) / LEGEND_COLUMNS) if traces else 0
    legend_inches = 0.15 + 0.19 * rows if rows else 0.0
    height = top_inches + body_inches + bottom_inches + legend_inches
    figure.set_size_inches(figure.get_size_inches()[0], height)
    return (bottom_inches + legend_inches) / height, 1.0 - top_inches / height


def _draw_legend(figure: Figure, traces: Sequence[Trace]) -> None:
    if not traces:
        return
    handles = [matplotlib.lines.Line2D([], [], **trace_style(trace)) for trace in traces]
    figure.legend(handles, [legend_text(trace.label) for trace in traces], loc="lower center",
                  bbox_to_anchor=(0.5, 0.005), ncol=min(LEGEND_COLUMNS, len(traces)), framealpha=0.85,
                  handlelength=3.0)


def _inset_corner(ax: Any, traces: Sequence[Trace], size: float) -> tuple[float, float]:
    """Lower-left corner (axes fraction) of the inset: the corner that covers the fewest flight points."""
    corners = ((1.0 - size - 0.02, 0.02), (0.02, 0.02), (1.0 - size - 0.02, 1.0 - size - 0.02),
               (0.02, 1.0 - size - 0.02))
    (e_min, e_max), (n_min, n_max) = ax.get_xlim(), ax.get_ylim()
    points = []
    for trace in traces:
        x, y = an.column(trace.record, "x"), an.column(trace.record, "y")
        if x is not None and y is not None:
            points.append(np.column_stack([(y - e_min) / (e_max - e_min), (x - n_min) / (n_max - n_min)]))
    cloud = np.concatenate(points) if points else np.empty((0, 2))

    def covered(corner: tuple[float, float]) -> int:
        inside = ((cloud[:, 0] >= corner[0]) & (cloud[:, 0] <= corner[0] + size)
                  & (cloud[:, 1] >= corner[1]) & (cloud[:, 1] <= corner[1] + size))
        return int(np.count_nonzero(inside))

    return min(corners, key=covered)  # min keeps the first of equals: deterministic


def _updraft_panel(ax: Any, scenario: dict, n_min: float, n_max: float, e_min: float, e_max: float,
                   altitude: float) -> Any:
    """Filled updraft contours at ``altitude`` and t = 0 on the given window; the contour set or None."""
    north = np.linspace(n_min, n_max, GRID_POINTS)
    east = np.linspace(e_min, e_max, GRID_POINTS)
    try:
        updraft = updraft_grid(scenario, north, east, altitude)
    except ValueError as error:
        ax.text(0.02, 0.02, f"no contours: {error}", transform=ax.transAxes, fontsize=7)
        return None
    if float(updraft.max() - updraft.min()) <= 1e-9:
        return None
    # round contour levels (0.5, 1, 2 m/s steps...), so the colour bar reads at a glance
    levels = MaxNLocator(nbins=12).tick_values(float(updraft.min()), float(updraft.max()))
    return ax.contourf(east, north, updraft, levels=levels, cmap="Blues", alpha=0.75)


def scenario_figure(title: str, scenario: dict, traces: Sequence[Trace]) -> Figure:
    """Top view over the updraft contours (left) and altitude / energy gain against time (right).

    Top view: east (y) to the right and north (x) up, so a clockwise circle on the page is clockwise
    seen from above; zoomed to the flights' extent (with the start and the thermal centres); where that
    view is :data:`INSET_RATIO` core radii across or more, an inset shows the first thermal's core
    (± 2.5 radii) with the flights in it. The updraft is evaluated at the start altitude and t = 0 s.
    Start: dot; end: square (horizon), cross (a limit ended the flight) or diamond (controller error).
    Every controller has its own colour and line style; the legend is under the axes, outside the data.
    """
    # fixed margins, not constrained layout: the layout solver would cost more than the drawing itself
    figure = Figure(figsize=(10.0, 4.6), dpi=DPI)
    bottom, top_edge = _legend_below(figure, traces, top_inches=0.32, body_inches=3.82, bottom_inches=0.46)
    grid = figure.add_gridspec(2, 2, width_ratios=(1.05, 1.0), left=0.07, right=0.98, bottom=bottom,
                               top=top_edge, wspace=0.28, hspace=0.12)
    top = figure.add_subplot(grid[:, 0])
    altitude_ax = figure.add_subplot(grid[0, 1])
    energy_ax = figure.add_subplot(grid[1, 1], sharex=altitude_ax)
    n_min, n_max, e_min, e_max = _extent(traces, scenario)
    start_h = float((scenario.get("start") or {}).get("h", 100.0))
    filled = _updraft_panel(top, scenario, n_min, n_max, e_min, e_max, start_h)
    if filled is not None:
        colourbar = figure.colorbar(filled, ax=top, shrink=0.8)
        colourbar.set_label("updraft w at t = 0 (m/s)")
    cores = thermal_cores(scenario, start_h)
    for cx, cy in _thermal_centres(scenario):
        top.plot([cy], [cx], marker="+", markersize=10, color="black", linestyle="none")
    for trace in traces:
        x, y = an.column(trace.record, "x"), an.column(trace.record, "y")
        if x is None or y is None:
            continue
        top.plot(y, x, **trace_style(trace))
        _mark_ends(top, trace)
    top.set_xlim(e_min, e_max)
    top.set_ylim(n_min, n_max)
    top.set_aspect("equal")
    top.set_xlabel("east y (m)")
    top.set_ylabel("north x (m)")
    top.set_title(title)
    if cores and (n_max - n_min) >= INSET_RATIO * cores[0][2] > 0:
        core_n, core_e, radius = cores[0]
        size = 0.36
        corner = _inset_corner(top, traces, size)
        inset = top.inset_axes((corner[0], corner[1], size, size))
        half = 2.5 * radius
        _updraft_panel(inset, scenario, core_n - half, core_n + half, core_e - half, core_e + half, start_h)
        angle = np.linspace(0.0, 2.0 * math.pi, 121)
        inset.plot(core_e + radius * np.sin(angle), core_n + radius * np.cos(angle), color="black",
                   linewidth=0.7, linestyle=":")
        inset.plot([core_e], [core_n], marker="+", markersize=8, color="black", linestyle="none")
        for trace in traces:
            x, y = an.column(trace.record, "x"), an.column(trace.record, "y")
            if x is not None and y is not None:
                inset.plot(y, x, **trace_style(trace))
        inset.set_xlim(core_e - half, core_e + half)
        inset.set_ylim(core_n - half, core_n + half)
        inset.set_aspect("equal")
        inset.tick_params(labelsize=6)
        inset.set_title(f"core, r = {radius:.0f} m (dotted)", fontsize=7)
        inset.grid(False)
        top.indicate_inset_zoom(inset, edgecolor="0.3")
    _draw_legend(figure, traces)
    _time_axes(altitude_ax, traces, _altitude, "altitude h (m)")
    _time_axes(energy_ax, traces, _energy_gain, "energy gain (J/kg)")
    energy_ax.set_xlabel("time (s)")
    return figure


def timeseries_figure(title: str, traces: Sequence[Trace]) -> Figure:
    """Altitude, airspeed and energy gain against time (the paper's Figure 15 for Dryden turbulence);
    the legend under the axes, outside the data."""
    figure = Figure(figsize=(10.0, 6.0), dpi=DPI)
    bottom, top_edge = _legend_below(figure, traces, top_inches=0.3, body_inches=5.22, bottom_inches=0.48)
    axes = figure.subplots(3, 1, sharex=True,
                           gridspec_kw={"left": 0.08, "right": 0.98, "bottom": bottom, "top": top_edge,
                                        "hspace": 0.1})
    _time_axes(axes[0], traces, _altitude, "altitude h (m)")
    _time_axes(axes[1], traces, an.airspeed_series, "airspeed V (m/s)")
    _time_axes(axes[2], traces, _energy_gain, "energy gain (J/kg)")
    axes[2].set_xlabel("time (s)")
    axes[0].set_title(title)
    _draw_legend(figure, traces)
    return figure


def evaluate_policy_map(controller: Any, tau: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(theta, phi) in rad of ``controller.policy_map`` on the grid ``tau`` x ``w``.

    Tries the whole grid at once (arrays in, arrays out); when that raises or gives the wrong shape,
    calls it once per point (a scalar-only map). Raises ``ValueError`` when neither works.
    """
    tau_grid, w_grid = np.meshgrid(tau, w, indexing="xy")
    try:
        theta, phi = controller.policy_map(tau_grid, w_grid)
        theta, phi = np.asarray(theta, dtype=float), np.asarray(phi, dtype=float)
        if theta.shape == tau_grid.shape and phi.shape == tau_grid.shape:
            return theta, phi
    except Exception:  # noqa: BLE001 - any failure of the vectorised call falls back to scalars
        pass
    theta = np.empty(tau_grid.shape)
    phi = np.empty(tau_grid.shape)
    try:
        for index in np.ndindex(tau_grid.shape):
            value = controller.policy_map(float(tau_grid[index]), float(w_grid[index]))
            theta[index], phi[index] = (float(v) for v in value)
    except Exception as error:  # a plug-in's own failure: reported in the report, not raised
        raise ValueError(f"policy_map failed: {type(error).__name__}: {error}") from None
    return theta, phi


def policy_map_figure(title: str, tau: np.ndarray, w: np.ndarray, theta: np.ndarray,
                      phi: np.ndarray) -> Figure:
    """Commanded pitch theta and roll phi (deg) over the observation (tau, w) (paper Figs. 7, 13)."""
    figure = Figure(figsize=(10.0, 3.8), dpi=DPI)
    axes = figure.subplots(1, 2, sharey=True,
                           gridspec_kw={"left": 0.07, "right": 0.97, "bottom": 0.13, "top": 0.91,
                                        "wspace": 0.15})
    panels = ((axes[0], theta, "pitch command θ (deg)"), (axes[1], phi, "roll command φ (deg)"))
    for ax, values, name in panels:
        degrees = np.degrees(values)
        if ax is axes[0]:
            mesh = ax.pcolormesh(tau, w, degrees, shading="nearest", cmap="viridis")
        else:
            # diverging map centred on wings level: red banks right (clockwise), blue left
            limit = max(float(np.nanmax(np.abs(degrees))), 1e-6)
            mesh = ax.pcolormesh(tau, w, degrees, shading="nearest", cmap="coolwarm", vmin=-limit, vmax=limit)
        figure.colorbar(mesh, ax=ax).set_label(name)
        ax.set_xlabel("τ = k (w_L − w_R)")
        ax.set_title(f"{title}: {name.split(' (')[0]}")
    axes[0].set_ylabel("updraft w (m/s)")
    return figure


def profile_figure(curves: Sequence[tuple[str, np.ndarray, dict[str, Any]]],
                   thresholds: np.ndarray,
                   bands: Sequence[tuple[np.ndarray, np.ndarray] | None] = ()) -> Figure:
    """Performance profiles: fraction of runs with S > tau against tau, one curve per controller, over
    the range of ``thresholds`` only (the caller states what lies outside); ``bands`` (one per curve,
    or None) are drawn as shaded confidence bands in the curve's colour."""
    figure = Figure(figsize=(9.0, 4.2), dpi=DPI)
    figure.subplots_adjust(left=0.08, right=0.7, bottom=0.12, top=0.92)
    ax = figure.add_subplot()
    for index, (label, fractions, style) in enumerate(curves):
        band = bands[index] if index < len(bands) else None
        if band is not None and np.any(band[1] > band[0]):
            ax.fill_between(thresholds, band[0], band[1], step="post", color=style.get("color", "C0"),
                            alpha=0.15, linewidth=0.0)
        ax.step(thresholds, fractions, where="post", label=legend_text(label), **style)
    for tau, text in ((0.0, an.REFERENCE_CONTROLLER), (1.0, an.OPTIMAL_CONTROLLER)):
        ax.axvline(tau, color="0.6", linewidth=0.8)
        ax.text(tau, 1.02, text, ha="center", va="bottom", fontsize=7, color="0.35")
    ax.set_ylim(-0.02, 1.1)
    ax.set_xlim(float(thresholds[0]), float(thresholds[-1]))
    ax.set_xlabel("normalised score threshold τ")
    ax.set_ylabel("fraction of runs with S > τ")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), framealpha=0.85)  # outside: curves fill the axes
    return figure


@dataclass(frozen=True)
class LearningCurve:
    """One training seed's episodes: the environment step at each episode's end, its return (J/kg) and
    the trainer's 40-episode moving average of the counted episodes (NaN before it has 40)."""

    seed: int
    steps: np.ndarray
    returns: np.ndarray
    moving_average: np.ndarray


def learning_curve_figure(title: str, curves: Sequence[LearningCurve]) -> Figure:
    """Episode return against environment steps, one colour and line style per seed: every episode
    thin and faint, the moving average bold. The legend under the axes, outside the data."""
    figure = Figure(figsize=(10.0, 4.0), dpi=DPI)
    rows = math.ceil(len(curves) / LEGEND_COLUMNS) if curves else 0
    legend_inches = 0.15 + 0.19 * rows if rows else 0.0
    height = 0.35 + 3.1 + 0.5 + legend_inches
    figure.set_size_inches(10.0, height)
    figure.subplots_adjust(left=0.08, right=0.98, bottom=(0.5 + legend_inches) / height, top=1 - 0.35 / height)
    ax = figure.add_subplot()
    handles, labels = [], []
    for index, curve in enumerate(curves):
        colour, linestyle = controller_style(index)
        ax.plot(curve.steps, curve.returns, color=colour, linewidth=0.6, alpha=0.35)
        (line,) = ax.plot(curve.steps, curve.moving_average, color=colour, linestyle=linestyle, linewidth=1.6)
        handles.append(line)
        labels.append(f"seed {curve.seed}")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode return (J/kg)")
    ax.set_title(title)
    if handles:
        figure.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, 0.005),
                      ncol=min(LEGEND_COLUMNS, len(handles)), framealpha=0.85, handlelength=3.0)
    return figure

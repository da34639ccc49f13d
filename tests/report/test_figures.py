"""The report's figures: top views zoomed to the flights with the thermal
core inset, a colour *and* line style per controller, legends outside the data, clipped profiles."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_hex

from soarbench.report import figures as fg
from tests.report import fixtures as fx

BELL = (fx.BellThermal(w_max=8.0, radius=50.0),)


def _traces(scene, n, mode):
    start = (scene.start.x, scene.start.y)
    traces = []
    for i in range(n):
        record = fx.record("mine", scene, f"controller-{i:02d}", fx.flight(start, mode, climb=0.1 * i))
        traces.append(fg.Trace(f"controller-{i:02d}", record, False, *fg.controller_style(i)))
    return traces


def _drawn(figure):
    with matplotlib.rc_context(fg.RC):
        FigureCanvasAgg(figure).draw()
    return figure.canvas.get_renderer()


def _overlaps(a, b):
    return not (a.x1 <= b.x0 or b.x1 <= a.x0 or a.y1 <= b.y0 or b.y1 <= a.y0)


def test_more_than_ten_controllers_each_have_their_own_colour_and_line_style():
    styles = [fg.controller_style(i) for i in range(40)]
    assert len({(colour, str(style)) for colour, style in styles}) == 40
    # neighbours differ in both, so two curves next to each other never share a colour or a dash
    assert all(a[0] != b[0] and a[1] != b[1] for a, b in zip(styles, styles[1:], strict=False))
    scene = fx.scenario("many", BELL, -50.0, -50.0)
    figure = fg.scenario_figure("many", scene.to_dict(), _traces(scene, 12, "circle"))
    renderer = _drawn(figure)
    top = figure.axes[0]
    dashes = {(to_hex(line.get_color()), str(line._unscaled_dash_pattern)) for line in top.get_lines()
              if len(line.get_xdata()) > 2}
    assert len(dashes) == 12
    # the legend: one, under the axes, overlapping no data area
    assert all(ax.get_legend() is None for ax in figure.axes)
    (legend,) = figure.legends
    assert len(legend.get_texts()) == 12
    box = legend.get_window_extent(renderer)
    assert not [ax for ax in figure.axes if _overlaps(box, ax.get_window_extent(renderer))]
    assert box.y0 >= 0 and box.x0 >= 0 and box.x1 <= figure.bbox.x1


def test_top_view_zooms_to_the_flights_and_insets_the_thermal_core_when_they_range_far():
    near = fx.scenario("near", BELL, -50.0, -50.0)
    figure = fg.scenario_figure("near", near.to_dict(), _traces(near, 2, "circle"))
    top = figure.axes[0]
    span = np.ptp(top.get_xlim())
    # spirals within ~70 m of the centre: the view is a few hundred metres, not kilometres
    assert span < 200.0
    assert not top.child_axes  # everything is near the core: no inset
    x_limits, y_limits = top.get_xlim(), top.get_ylim()
    assert x_limits[0] < 0.0 < x_limits[1] and y_limits[0] < 0.0 < y_limits[1]  # the thermal is in view

    far = fx.scenario("far", BELL, -500.0, -50.0)
    traces = _traces(far, 2, "away")
    figure = fg.scenario_figure("far", far.to_dict(), traces)
    top = figure.axes[0]
    # zoomed to the flights and the thermal's centre (0, 0), with a small margin
    north = np.r_[fx.flight((-500.0, -50.0), "away")["x"], 0.0]
    assert np.ptp(top.get_ylim()) <= 1.15 * np.ptp(north)
    (inset,) = top.child_axes
    # the inset shows the core: the thermal's centre, a few core radii across
    assert inset.get_xlim()[0] < 0.0 < inset.get_xlim()[1] and inset.get_ylim()[0] < 0.0 < inset.get_ylim()[1]
    assert np.ptp(inset.get_xlim()) == 5 * 50.0
    assert any(len(line.get_xdata()) > 100 for line in inset.get_lines())  # the core's circle is drawn


def test_timeseries_legend_is_outside_the_data():
    scene = fx.scenario("dryden", (fx.DrydenTurbulence(intensity="moderate"),))
    figure = fg.timeseries_figure("dryden", _traces(scene, 11, "away"))
    renderer = _drawn(figure)
    (legend,) = figure.legends
    box = legend.get_window_extent(renderer)
    assert not [ax for ax in figure.axes if _overlaps(box, ax.get_window_extent(renderer))]


def test_profile_band_is_stratified_and_zero_width_with_one_seed():
    from soarbench.report import stats as st

    thresholds = np.linspace(-1.0, 1.2, 23)
    rng = st.keyed_rng("test")
    low, high = st.performance_profile_band([[0.1, 0.5, 0.9], [0.2, 0.4, 0.3]], thresholds, rng, n_resamples=500)
    point = st.performance_profile([0.1, 0.5, 0.9, 0.2, 0.4, 0.3], thresholds)
    assert np.all(low <= point + 1e-12) and np.all(point <= high + 1e-12) and np.any(high > low)
    low, high = st.performance_profile_band([[0.1], [0.7]], thresholds, rng, n_resamples=100)
    assert np.array_equal(low, high)  # one run per scenario: nothing to resample
    assert st.performance_profile_band([[np.nan]], thresholds, rng) is None


@pytest.mark.slow
def test_report_profiles_are_clipped_stated_and_banded(tmp_path):
    import dataclasses

    from soarbench.report import write_report
    from tests.report.test_leaderboard import _ranked_records

    # "mid" loses badly on one seed of one scenario: S far below -1, and its seeds differ there
    records = [dataclasses.replace(r, metrics={**r.metrics, "energy_gain_J_per_kg": -20000.0})
               if r.controller == "mid" and r.scenario_name == "lb-a" and r.fidelity == "sixdof" and r.seed == 0
               else r
               for r in _ranked_records()]
    captured = {}
    original = fg.profile_figure

    def spy(curves, thresholds, bands=()):
        captured.update(thresholds=thresholds, bands=bands, curves=curves)
        return original(curves, thresholds, bands)

    fg.profile_figure = spy
    try:
        write_report(records, tmp_path, load_controllers=False)
    finally:
        fg.profile_figure = original
    assert captured["thresholds"][0] == -1.0 and captured["thresholds"][-1] == 1.2
    assert len(captured["bands"]) == len(captured["curves"])
    assert any(band is not None and np.any(band[1] > band[0]) for band in captured["bands"])  # two seeds
    page = (tmp_path / "index.html").read_text(encoding="utf-8")
    # the references fly the same flight on every seed of these deterministic scenarios: counted once
    from soarbench.report.analysis import distinct_flights

    n_runs = sum(1 for r in distinct_flights(records)[0] if r.controller != "lonely")
    assert f"1 of {n_runs} runs have S &lt; -1.0" in page
    assert "Clipped: τ is shown over [-1.0, 1.2]" in page
    figure = original(captured["curves"], captured["thresholds"], captured["bands"])
    assert figure.axes[0].get_xlim() == (-1.0, 1.2)
    assert figure.axes[0].collections  # the shaded bands


@pytest.mark.slow
def test_learning_curves_of_the_training_seeds(rendered, tmp_path):
    import shutil

    from soarbench.report import write_report
    from soarbench.report.build import read_learning_curves, shipped_learning_curves
    from tests.report.test_report import _html_tables, _read

    out, files = rendered
    page, markdown = _read(out)
    tables = dict(_html_tables(page))
    header, *rows = tables["learning-seeds"]
    # the fixture logs: three 80-step episodes, then 100-step ones
    assert [row[:3] for row in rows] == [["0", "50", str(3 * 80 + 47 * 100)], ["1", "64", str(3 * 80 + 61 * 100)]]
    curves, problems, _ = read_learning_curves(fx.LEARNING_CURVES)
    assert not problems and [c.seed for c in curves] == [0, 1]
    final = curves[1].moving_average[np.isfinite(curves[1].moving_average)][-1]
    assert rows[1][3] == f"{final:.1f}"
    assert any(p.name.startswith("learning-") for p in files.figures)
    assert "## Learning curves" in markdown
    # a broken log is reported, the others still drawn; False draws none
    folder = tmp_path / "logs"
    shutil.copytree(fx.LEARNING_CURVES, folder)
    (folder / "seed_7_episodes.csv").write_text("episode,return\n1,2\n", encoding="utf-8")
    report = write_report([], tmp_path / "broken", load_controllers=False, learning_curves=folder)
    assert any("seed_7_episodes.csv: no column last_step" in line for line in report.problems)
    assert len(dict(_html_tables(_read(tmp_path / "broken")[0]))["learning-seeds"]) == 3
    write_report([], tmp_path / "none", load_controllers=False, learning_curves=False)
    assert 'id="learning"' not in _read(tmp_path / "none")[0]
    # by default, the shipped seeds, where the baselines are installed, and only for records that hold a
    # controller of the shipped TD3 actor: a user's own run without one has no curves
    shipped = shipped_learning_curves()
    if shipped is not None:
        assert sorted(shipped.glob("seed_*_episodes.csv"))
        with_td3 = [r for r in fx.paper_records() if r.suite == "paper-t2"]
        write_report(with_td3, tmp_path / "shipped", load_controllers=False)
        assert 'id="learning-seeds"' in _read(tmp_path / "shipped")[0]
        without = [r for r in with_td3 if "td3" not in r.controller]
        write_report(without, tmp_path / "no-td3", load_controllers=False)
        assert 'id="learning"' not in _read(tmp_path / "no-td3")[0]


def test_learning_curve_legend_is_outside_the_data():
    from soarbench.report.build import read_learning_curves

    curves, _, _ = read_learning_curves(fx.LEARNING_CURVES)
    figure = fg.learning_curve_figure("td3", curves)
    renderer = _drawn(figure)
    (legend,) = figure.legends
    assert not _overlaps(legend.get_window_extent(renderer), figure.axes[0].get_window_extent(renderer))

"""The figures read as issue 18 asks: Fig. 3's whole error range on linear axes with a zoom on
the rest of the run, an inset marking the torque peak that no curve runs through, the
estimates relative to their true values, and one colour per controller in every comparison."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import avservo

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

from avservo import plot  # noqa: E402
from avservo.plot.estimates import _math_name  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    matplotlib.pyplot.close("all")


@pytest.fixture(scope="module")
def chain() -> avservo.SimResult:
    sc = avservo.scenario("ur5-triangle")
    sc.duration = 4.0
    return avservo.simulate(sc)


def _errors(res):
    """(position error, velocity error) as (T, k) arrays, every point and coordinate."""
    x, xd = np.asarray(res.x), np.asarray(res.x_d)
    e = (x - xd).reshape(len(res.t), -1)
    xdot = np.asarray(res.xdot).reshape(len(res.t), -1)
    if getattr(res, "xd_d", None) is not None:
        xd_d = np.asarray(res.xd_d).reshape(len(res.t), -1)
    else:
        xd_d = np.gradient(xd, res.t, axis=0).reshape(len(res.t), -1)
    return e, xdot - xd_d


def _axes_y(ax, y):
    """Axes fraction of data values y (at t = t0) on ax's y axis (linear or symlog)."""
    to_axes = ax.transScale + ax.transLimits
    return np.array([to_axes.transform((0.0, float(v)))[1] for v in np.atleast_1d(y)])


def _late_curves_avoid(ax, ins, t, y):
    """No curve of y (T, k), over the inset's time span, lies within the inset's height (with a
    margin for its tick labels below and its title above)."""
    fig = ax.figure
    fig.canvas.draw()  # the layout places the axes
    box = ins.get_position().transformed(fig.transFigure).transformed(ax.transAxes.inverted())
    t_lo, t_hi = ax.get_xlim()
    sel = (t >= t_lo + box.x0 * (t_hi - t_lo)) & (t <= t_lo + box.x1 * (t_hi - t_lo))
    frac = _axes_y(ax, [y[sel].min(), y[sel].max()])
    return frac.max() < box.y0 - 0.03 or frac.min() > box.y1 + 0.03


@pytest.mark.parametrize("which", ["paper", "chain"])
def test_fig3_is_linear_with_the_whole_range_and_a_zoom(paper_result, chain, which):
    res = paper_result if which == "paper" else chain
    fig = plot.errors(res)
    pos, vel = [ax for ax in fig.axes if ax.has_data()]
    t = np.asarray(res.t)
    for ax, y in zip((pos, vel), _errors(res), strict=True):
        assert ax.get_yscale() == "linear"
        lo, hi = ax.get_ylim()
        assert lo <= y.min() and hi >= y.max()  # the -40.9 px start is on the axis
        (ins,) = ax.child_axes
        band = ins.get_ylim()[1] / 1.15
        late = t >= t[0] + 0.5 * (t[-1] - t[0])
        assert band >= np.abs(y[late]).max()
        assert np.isclose(ins.get_ylim()[0], -ins.get_ylim()[1])
        t0 = ins.get_xlim()[0]
        assert np.abs(y[t >= t0]).max() <= band  # the zoom starts where the error stays inside
        assert t0 <= t[0] + 0.1 * (t[-1] - t[0])  # ... and early, not hiding the approach
        assert _late_curves_avoid(ax, ins, t, y)
    if which == "paper":
        assert pos.get_ylim()[0] <= -40.9


@pytest.mark.parametrize("which", ["paper", "chain"])
def test_torque_inset_marks_the_peak_off_the_curves(paper_result, chain, which):
    res = paper_result if which == "paper" else chain
    ax = plot.torques(res).axes[0]
    (ins,) = ax.child_axes
    u, t = np.asarray(res.u), np.asarray(res.t)
    k, j = np.unravel_index(int(np.abs(u).argmax()), u.shape)
    marks = [ln for ln in ins.get_lines() if len(ln.get_xdata()) == 1]
    assert any(
        np.isclose(ln.get_ydata()[0], u[k, j]) and np.isclose(ln.get_xdata()[0], 1e3 * t[k]) for ln in marks
    )
    assert ins.get_xlabel() == "" and "ms" in ins.get_title() and "N m" in ins.get_title()
    window = ins.get_xlim()[1] / 1e3
    assert _late_curves_avoid(ax, ins, t[t > window], u[t > window])


def test_parameters_are_relative_to_the_truth(paper_result):
    res = paper_result
    fig = plot.parameters(res)
    axes = [ax for ax in fig.axes if ax.has_data()]
    assert [ax.get_title(loc="left") for ax in axes] == [
        r"kinematics $\hat\theta_k$: 6 parameters",
        r"depth $\hat\theta_z$: 3 parameters",
        r"dynamics $\hat\theta_d$: 10 parameters",
    ]
    w, h = fig.get_size_inches() * 150
    assert w <= 1500 and h <= 1300  # was 1425 x 1882 px at the default dpi
    for ax, key in zip(axes, ("theta_k", "theta_z", "theta_d"), strict=True):
        ratio = np.asarray(getattr(res, key)) / res.truth[key]
        drawn = [ln.get_ydata() for ln in ax.get_lines() if len(ln.get_ydata()) == len(res.t)]
        assert len(drawn) == ratio.shape[1]
        for i in range(ratio.shape[1]):
            assert any(np.allclose(d, ratio[:, i]) for d in drawn)
        assert any(np.allclose(ln.get_ydata(), 1.0) and ln.get_linestyle() == "--" for ln in ax.get_lines())
        legend = " ".join(tx.get_text() for tx in ax.get_legend().get_texts())
        for name in res.parameter_names[key]:
            assert _math_name(name) in legend


def test_one_colour_per_controller_in_every_comparison_figure():
    sc = avservo.paper_scenario()
    sc.duration = 0.3
    sc.sampling = avservo.Sampling(control_rate_hz=2000)
    seen = {}
    for order in (["paper", "ibvs", "computed_torque"], ["computed_torque", "no_adaptation", "paper"]):
        cmp = avservo.compare(sc, order)
        # compare_errors labels its lines by controller; compare_paths has a panel per
        # controller, titled with its name in its colour, its paths drawn in that colour
        for ln in plot.compare_errors(cmp).axes[0].get_lines():
            name = ln.get_label()
            if name in order:
                colour = matplotlib.colors.to_hex(ln.get_color())
                assert seen.setdefault(name, colour) == colour, (name, "compare_errors", order)
        panels = [ax for ax in plot.compare_paths(cmp).axes if ax.has_data()]
        assert [ax.get_title() for ax in panels] == order
        for ax, name in zip(panels, order, strict=True):
            colour = matplotlib.colors.to_hex(ax.title.get_color())
            assert seen.setdefault(name, colour) == colour, (name, "compare_paths", order)
            drawn = {
                matplotlib.colors.to_hex(ln.get_color()) for ln in ax.get_lines() if len(ln.get_xdata()) > 1
            }
            assert colour in drawn
    assert set(seen) == {"paper", "ibvs", "computed_torque", "no_adaptation"}
    assert len(set(seen.values())) == len(seen)
    assert seen["paper"] == matplotlib.colors.to_hex(plot.CONTROLLER_COLOURS["paper"])
    spare = plot.SPARE_COLOURS
    assert plot.controller_colours(["mine", "paper", "other"]) == {
        "mine": spare[0],
        "paper": plot.CONTROLLER_COLOURS["paper"],
        "other": spare[1],
    }


def test_the_palettes_avoid_red_green():
    """Every colour of the comparisons comes from the colour-blind-safe palette, one per
    controller, and the sweep's heat map is not red-green."""
    assert set(plot.CONTROLLER_COLOURS.values()) <= set(plot.PALETTE)
    assert len(set(plot.CONTROLLER_COLOURS.values())) == len(plot.CONTROLLER_COLOURS)
    assert not [f.name for f in Path(plot.__file__).parent.glob("*.py") if "RdYlGn" in f.read_text()]


@pytest.mark.parametrize("which", ["paper", "chain"])
def test_prediction_draws_the_errors_with_their_start_and_end(paper_result, chain, which):
    """Three panels (dynamics per joint, depth and image Jacobian per point) drawn from the
    result's prediction, each legend ending with its start and end values, no panel taller than
    the figure allows."""
    res = paper_result if which == "paper" else chain
    pred = res.prediction()
    fig = plot.prediction(res)
    axes = [ax for ax in fig.axes if ax.has_data()]
    assert len(axes) == 3
    w, h = fig.get_size_inches() * 150
    assert w <= 1500 and h <= 1300
    n, m = pred.dynamics_error.shape[1], pred.depth_error.shape[1]
    for ax, y, scale, unit, key in zip(
        axes,
        (pred.dynamics_error, pred.depth_error, pred.jacobian_error),
        (1.0, 1.0, 100.0),
        ("N m", "m", "%"),
        ("dynamics_Nm", "depth_m", "jacobian"),
        strict=True,
    ):
        drawn = [ln.get_ydata() for ln in ax.get_lines() if len(ln.get_ydata()) == len(res.t)]
        assert len(drawn) == y.shape[1] == (n if unit == "N m" else m)
        for i in range(y.shape[1]):
            assert np.allclose(drawn[i], scale * y[:, i])
        assert f"({unit}" in ax.get_ylabel()
        note = ax.get_legend().get_title().get_text()
        assert f"{pred.start[key] * scale:.3g} / {pred.end[key] * scale:.3g} {unit}" in note
    assert axes[-1].get_xlabel() == "time $t$ (s)"


def test_prediction_of_a_controller_without_estimates_says_so():
    sc = avservo.paper_scenario()
    sc.duration = 0.2
    sc.sampling = avservo.Sampling()
    fig = plot.prediction(avservo.simulate(sc, controller="ibvs"))
    assert not any(ax.has_data() for ax in fig.axes)
    assert "no estimates" in fig.axes[0].texts[0].get_text()


# --- every figure function on every preset: text on the canvas, every legend entry drawn ------------


def _off_canvas(fig) -> list[str]:
    """What of the figure's text lies outside the canvas: the tight bounding box (matplotlib's,
    the one ``bbox_inches="tight"`` would crop to) of each axes, each figure legend and the
    figure's own texts, against the figure's box, in pixels (1 px of slack)."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    parts = [
        (f"axes {ax.get_title() or ax.get_title(loc='left') or i!r}", ax.get_tightbbox(r))
        for i, ax in enumerate(fig.axes)
    ]
    parts += [(f"figure legend {i}", leg.get_window_extent(r)) for i, leg in enumerate(fig.legends)]
    parts += [(f"figure text {t.get_text()!r}", t.get_window_extent(r)) for t in fig.texts if t.get_text()]
    parts.append(("the figure's tight box", fig.get_tightbbox(r).transformed(fig.dpi_scale_trans)))
    bad = []
    for what, bb in parts:
        if bb is None:
            continue
        if bb.x0 < -1 or bb.y0 < -1 or bb.x1 > W + 1 or bb.y1 > H + 1:
            bad.append(
                f"{what}: ({bb.x0:.0f}, {bb.y0:.0f}) to ({bb.x1:.0f}, {bb.y1:.0f}), canvas {W:.0f} x {H:.0f}"
            )
    return bad


def _drawn(handle) -> bool:
    """A legend handle that shows something: a line or a marker, a filled or edged patch."""
    from matplotlib.collections import Collection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    if not handle.get_visible() or handle.get_alpha() == 0:
        return False
    if isinstance(handle, Line2D):
        line = handle.get_linestyle() not in ("None", "none", " ", "") and handle.get_linewidth() > 0
        marker = handle.get_marker() not in (None, "None", "none", " ", "")
        return line or marker
    if isinstance(handle, Patch):
        face = matplotlib.colors.to_rgba(handle.get_facecolor())[3] > 0
        edge = matplotlib.colors.to_rgba(handle.get_edgecolor())[3] > 0 and handle.get_linewidth() > 0
        return face or edge or bool(handle.get_hatch())
    if isinstance(handle, Collection):
        return len(handle.get_paths()) > 0
    return True


def _handle_less(fig) -> list[str]:
    """The legend entries of the figure whose handle draws nothing."""
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None] + list(fig.legends)
    bad = []
    for leg in legends:
        for handle, text in zip(leg.legend_handles, leg.get_texts(), strict=True):
            if not _drawn(handle):
                bad.append(text.get_text())
    return bad


def _readable(fig, what):
    off, empty = _off_canvas(fig), _handle_less(fig)
    assert not off, f"{what}: text off the canvas: {off}"
    assert not empty, f"{what}: legend entries with no visible handle: {empty}"


PRESETS = avservo.scenarios()


@pytest.fixture(scope="module")
def preset_runs():
    out = {}
    for name in PRESETS:
        sc = avservo.scenario(name)
        sc.duration = 0.6
        out[name] = avservo.simulate(sc)
    return out


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("figure", [*plot.FIGURES, "image_errors"])
def test_every_figure_of_every_preset_is_readable(preset_runs, name, figure):
    draw = plot.FIGURES[figure] if figure in plot.FIGURES else getattr(plot, figure)
    _readable(draw(preset_runs[name]), f"{figure} on {name}")


@pytest.mark.parametrize("name", PRESETS)
def test_the_comparison_figures_of_every_preset_are_readable(name):
    sc = avservo.scenario(name)
    sc.duration = 0.4
    if sc.sampling is None:
        sc.sampling = avservo.Sampling()
    cmp = avservo.compare(sc)
    for draw in (plot.compare_paths, plot.compare_errors):
        _readable(draw(cmp), f"{draw.__name__} on {name}")


def _sweep_table():
    """A 3 x 3 grid over the camera distance and the link lengths (up to 20 %, 2 runs a cell with
    +-20 % in the masses): some runs diverge."""
    sc = avservo.paper_scenario()
    sc.duration = 1.0
    vary = {
        "camera.distance": avservo.Grid([-0.2, 0.0, 0.2], mode="relative"),
        "robot.link_lengths": avservo.Grid([-0.2, 0.0, 0.1], mode="relative"),
        "robot.masses": avservo.Uniform(-0.2, 0.2),
    }
    return avservo.sweep(sc, vary, samples=2, seed=1, converged_px=5.0, progress=False)


def test_the_sweep_figures_are_readable():
    table = _sweep_table()
    _readable(plot.sweep_errors(table), "sweep_errors")
    _readable(plot.sweep_convergence(table, "camera.distance"), "sweep_convergence on a grid")
    _readable(plot.sweep_convergence(table, "robot.masses"), "sweep_convergence, binned")
    _readable(plot.sweep_heatmap(table, "camera.distance", "robot.link_lengths"), "sweep_heatmap")
    err = plot.sweep_heatmap(table, "camera.distance", "robot.link_lengths", "tail_peak_error_px", "median")
    _readable(err, "sweep_heatmap of an error")


def test_the_readability_checks_fail_on_a_label_off_the_canvas_and_a_handle_less_entry():
    """The two checks above can fail: a y label pushed off the canvas, a legend entry with no
    handle (what the figures used for notes)."""
    fig, ax = matplotlib.pyplot.subplots(figsize=(6.0, 4.0))  # no layout engine to undo the push
    plot.depth(avservo.simulate(_short_paper()), ax=ax)
    ax.yaxis.set_label_coords(-3.0, 0.5)
    assert any("True and estimated depth" in s for s in _off_canvas(fig))
    ax.yaxis.set_label_coords(-0.1, 0.5)
    assert not _off_canvas(fig)
    ax.plot([], [], " ", label="a note")
    ax.legend()
    assert _handle_less(fig) == ["a note"]


def _short_paper():
    sc = avservo.paper_scenario()
    sc.duration = 0.3
    return sc


class _Run:
    """A run with an image path only: what compare_paths reads of a SimResult."""

    def __init__(self, t, x, x_d):
        self.t, self.x, self.x_d = t, x, x_d
        self.image_error = np.linalg.norm(x - x_d, axis=2).max(axis=1)

    def __len__(self):
        return len(self.t)


def test_compare_paths_keeps_the_view_on_the_well_behaved_paths_and_calls_out_the_outlier():
    """One controller's +-150 px swings do not set the axes: the view is the well-behaved
    paths', and the outlier's panel has an arrow to where it leaves, with how far it goes."""
    from types import SimpleNamespace

    sc = avservo.paper_scenario()
    sc.duration = 2.0
    good = avservo.simulate(sc)
    t, x, xd = np.asarray(good.t), np.asarray(good.x), np.asarray(good.x_d)
    swing = x.copy()
    swing[:, 0, 0] += 150.0 * np.sin(2 * np.pi * t) * np.minimum(t, 1.0)
    cmp = SimpleNamespace(results={"paper": good, "wild": _Run(t, swing, xd)})
    fig = plot.compare_paths(cmp)
    panels = [ax for ax in fig.axes if ax.has_data()]
    assert [ax.get_title() for ax in panels] == ["paper", "wild"]
    lo, hi = sorted(panels[0].get_xlim())
    assert lo <= min(x[..., 0].min(), xd[..., 0].min()) and hi >= max(x[..., 0].max(), xd[..., 0].max())
    assert hi - lo < 1.2 * (max(x[..., 0].max(), xd[..., 0].max()) - min(x[..., 0].min(), xd[..., 0].min()))
    (note,) = [tx for tx in panels[1].texts if "leaves this view" in tx.get_text()]
    assert f"u = {swing[..., 0].min():.0f} to {swing[..., 0].max():.0f} px" in note.get_text()
    ex, ey = note.xy  # the arrow's head: on the edge of the view, where the path first leaves it
    assert np.isclose(ex, lo) or np.isclose(ex, hi)
    assert not [tx for tx in panels[0].texts if "leaves this view" in tx.get_text()]
    _readable(fig, "compare_paths with an outlier")

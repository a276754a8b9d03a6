"""The figures read as issue 18 asks: Fig. 3's whole error range on linear axes with a zoom on
the rest of the run, an inset marking the torque peak that no curve runs through, the
estimates relative to their true values, and one colour per controller in every comparison."""

from __future__ import annotations

import numpy as np
import pytest

import avservo

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

from avservo import plot  # noqa: E402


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
            assert name in legend


def test_one_colour_per_controller_in_every_comparison_figure():
    sc = avservo.paper_scenario()
    sc.duration = 0.3
    sc.sampling = avservo.Sampling(control_rate_hz=2000)
    seen = {}
    for order in (["paper", "ibvs", "computed_torque"], ["computed_torque", "no_adaptation", "paper"]):
        cmp = avservo.compare(sc, order)
        for draw in (plot.compare_paths, plot.compare_errors):
            ax = draw(cmp).axes[0]
            for ln in ax.get_lines():
                name = ln.get_label()
                if name in order:
                    colour = matplotlib.colors.to_hex(ln.get_color())
                    assert seen.setdefault(name, colour) == colour, (name, draw.__name__, order)
    assert set(seen) == {"paper", "ibvs", "computed_torque", "no_adaptation"}
    assert len(set(seen.values())) == len(seen)
    assert seen["paper"] == matplotlib.colors.to_hex(plot.CONTROLLER_COLOURS["paper"])
    assert plot.controller_colours(["mine", "paper", "other"]) == {"mine": "C7", "paper": "C0", "other": "C8"}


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
        note = ax.get_legend().get_texts()[-1].get_text()
        assert f"{pred.start[key] * scale:.3g} / {pred.end[key] * scale:.3g} {unit}" in note
    assert axes[-1].get_xlabel() == "time t (s)"


def test_prediction_of_a_controller_without_estimates_says_so():
    sc = avservo.paper_scenario()
    sc.duration = 0.2
    sc.sampling = avservo.Sampling()
    fig = plot.prediction(avservo.simulate(sc, controller="ibvs"))
    assert not any(ax.has_data() for ax in fig.axes)
    assert "no estimates" in fig.axes[0].texts[0].get_text()

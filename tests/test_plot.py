"""Figures of avservo.plot, drawn from real runs of the paper scenario."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

import avservo

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

from matplotlib.figure import Figure  # noqa: E402

from avservo import plot  # noqa: E402

SINGLE = ("image_path", "depth", "torques")
MULTI = ("errors", "parameters", "lyapunov")


@pytest.fixture
def res(paper_result) -> avservo.SimResult:
    """The full 20 s paper run (conftest.py, one per session)."""
    return paper_result


@pytest.fixture(scope="module")
def short() -> avservo.SimResult:
    sc = avservo.paper_scenario()
    sc.duration = 1.0
    return avservo.simulate(sc)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    matplotlib.pyplot.close("all")


def _title(fig: Figure) -> str:
    sup = fig._suptitle.get_text() if fig._suptitle is not None else ""
    return sup or " ".join(ax.get_title() for ax in fig.axes)


def _check_figure(fig: Figure, title: str | None = None) -> None:
    assert isinstance(fig, Figure)
    axes = [ax for ax in fig.axes if ax.has_data()]
    assert axes, "no axes with data"
    if title is not None:
        assert title in _title(fig)
    else:
        assert _title(fig).strip()
    for ax in axes:
        assert ax.get_ylabel().strip(), f"axes {ax.get_title()!r} has no y label"
        assert "(" in ax.get_ylabel(), f"y label {ax.get_ylabel()!r} has no unit"
        legend = ax.get_legend()
        assert legend is not None and legend.get_texts(), f"axes {ax.get_title()!r} has no legend"
    # The bottom axes names time / u with a unit.
    assert "(" in axes[-1].get_xlabel()


@pytest.mark.parametrize("name", SINGLE + MULTI)
def test_every_figure_is_labelled(res, name):
    _check_figure(getattr(plot, name)(res))


def test_titles_of_the_paper_figures(res):
    _check_figure(plot.image_path(res), "Desired vs. actual path")
    _check_figure(plot.errors(res), "Position and velocity errors")


def test_image_path_is_like_a_camera_image(res):
    fig = plot.image_path(res)
    ax = fig.axes[0]
    assert ax.yaxis_inverted()
    assert ax.get_aspect() == 1.0
    assert "u" in ax.get_xlabel() and "px" in ax.get_xlabel()
    assert "v" in ax.get_ylabel() and "px" in ax.get_ylabel()
    # Desired path, actual path and both start markers are drawn from the data.
    lines = ax.get_lines()
    assert any(np.allclose(ln.get_xdata(), res.x[:, 0]) for ln in lines if len(ln.get_xdata()) > 1)
    assert any(np.allclose(ln.get_ydata(), res.x_d[:, 1]) for ln in lines if len(ln.get_ydata()) > 1)
    starts = [ln for ln in lines if len(ln.get_xdata()) == 1]
    assert any(np.allclose([ln.get_xdata()[0], ln.get_ydata()[0]], res.x[0]) for ln in starts)


def test_errors_plots_both_components(res):
    fig = plot.errors(res)
    pos, vel = [ax for ax in fig.axes if ax.has_data()]
    assert "px" in pos.get_ylabel() and "px/s" in vel.get_ylabel()
    e = res.x - res.x_d
    drawn = [ln.get_ydata() for ln in pos.get_lines() if len(ln.get_ydata()) == len(res.t)]
    assert any(np.allclose(d, e[:, 0]) for d in drawn)
    assert any(np.allclose(d, e[:, 1]) for d in drawn)
    # The initial velocity error dwarfs the rest, so that axis is symlog and says so.
    assert vel.get_yscale() == "symlog" and "symlog" in vel.get_ylabel()


def test_torques_symlog_shows_the_peak(res):
    ax = plot.torques(res).axes[0]
    assert ax.get_yscale() == "symlog" and "symlog" in ax.get_ylabel()
    assert "N m" in ax.get_ylabel()
    peak = res.summary()["peak_torque_Nm"]
    lo, hi = ax.get_ylim()
    assert max(abs(lo), abs(hi)) >= peak


def test_parameters_truth_dashed_same_colour(res):
    fig = plot.parameters(res)
    axes = [ax for ax in fig.axes if ax.has_data()]
    n_solid = n_dashed = 0
    for ax in axes:
        solid = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-"]
        dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
        assert len(solid) == len(dashed)
        assert [ln.get_color() for ln in solid] == [ln.get_color() for ln in dashed]
        n_solid += len(solid)
        n_dashed += len(dashed)
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert any("true" in s for s in labels)
    assert n_solid == n_dashed == 10 + 6 + 3
    legend_text = " ".join(t.get_text() for ax in axes for t in ax.get_legend().get_texts())
    for names in res.parameter_names.values():
        for name in names:
            assert name in legend_text


def test_lyapunov_shows_the_decrease_on_log_axis(res):
    fig = plot.lyapunov(res)
    top, bottom = [ax for ax in fig.axes if ax.has_data()]
    assert bottom.get_yscale() == "log"
    labels = " ".join(t.get_text() for t in bottom.get_legend().get_texts())
    assert "V(0) - V(t)" in labels and "V(t) - V(t_{end})" in labels


def test_draws_into_given_axes_and_figure(short):
    plt = matplotlib.pyplot
    fig, ax = plt.subplots()
    assert plot.depth(short, ax=ax) is fig
    assert ax.get_title()
    fig2 = plt.figure()
    assert plot.errors(short, fig=fig2) is fig2


def test_save_all_writes_png(short, tmp_path):
    out = tmp_path / "figs"
    paths = plot.save_all(short, out, dpi=60)
    assert set(paths) == {"fig2_image_path", "fig3_errors", "depth", "torques", "parameters", "lyapunov"}
    for name, path in paths.items():
        assert path.parent == out and path.name == f"{name}.png"
        data = path.read_bytes()
        assert len(data) > 1000 and data[:8] == b"\x89PNG\r\n\x1a\n"
    assert not matplotlib.pyplot.get_fignums(), "save_all left figures open"


@pytest.mark.parametrize("fmt, magic", [("svg", b"<?xml"), ("pdf", b"%PDF")])
def test_save_all_vector_formats(short, tmp_path, fmt, magic):
    paths = plot.save_all(short, tmp_path, fmt=fmt)
    assert all(p.suffix == f".{fmt}" and p.read_bytes().startswith(magic) for p in paths.values())


def test_save_all_rejects_unknown_format(short, tmp_path):
    with pytest.raises(ValueError, match="format"):
        plot.save_all(short, tmp_path, fmt="docx")


def test_import_avservo_does_not_import_matplotlib():
    code = "import sys, avservo, avservo.plot; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_missing_matplotlib_says_how_to_install(short):
    code = (
        "import sys; sys.modules['matplotlib'] = None\n"
        "import avservo\n"
        "sc = avservo.paper_scenario(); sc.duration = 0.01\n"
        "try:\n"
        "    avservo.plot.depth(avservo.simulate(sc))\n"
        "except ImportError as e:\n"
        "    print(e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "pip install avservo[plot]" in out.stdout and "pip install matplotlib" in out.stdout


@pytest.mark.parametrize("preset, expected", [(None, "agg"), ("svg", "svg")])
def test_backend_choice_headless(preset, expected):
    """Agg is chosen on a headless machine only when no backend was chosen before."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MPLBACKEND")}
    if preset:
        env["MPLBACKEND"] = preset
    code = "import avservo.plot as p; print(p._pyplot().get_backend().lower())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == expected

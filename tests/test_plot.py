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
from avservo.plot.sweep_table import _wilson  # noqa: E402

SINGLE = ("image_path", "depth", "torques")
MULTI = ("errors", "parameters", "lyapunov", "prediction")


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
    import matplotlib.pyplot as plt

    plt.close("all")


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
    assert any(np.allclose(ln.get_xdata(), res.x[:, 0, 0]) for ln in lines if len(ln.get_xdata()) > 1)
    assert any(np.allclose(ln.get_ydata(), res.x_d[:, 0, 1]) for ln in lines if len(ln.get_ydata()) > 1)
    starts = [ln for ln in lines if len(ln.get_xdata()) == 1]
    assert any(np.allclose([ln.get_xdata()[0], ln.get_ydata()[0]], res.x[0, 0]) for ln in starts)


def test_errors_plots_both_components(res):
    fig = plot.errors(res)
    pos, vel = [ax for ax in fig.axes if ax.has_data()]
    assert "px" in pos.get_ylabel() and "px/s" in vel.get_ylabel()
    e = (res.x - res.x_d)[:, 0]
    drawn = [ln.get_ydata() for ln in pos.get_lines() if len(ln.get_ydata()) == len(res.t)]
    assert any(np.allclose(d, e[:, 0]) for d in drawn)
    assert any(np.allclose(d, e[:, 1]) for d in drawn)
    # The initial velocity error dwarfs the rest: a linear axis with a zoom on the rest of the run.
    assert vel.get_yscale() == "linear" and len(vel.child_axes) == 1


def test_torques_symlog_shows_the_peak(res):
    ax = plot.torques(res).axes[0]
    assert ax.get_yscale() == "symlog" and "symlog" in ax.get_ylabel()
    assert "N m" in ax.get_ylabel()
    peak = res.summary()["peak_torque_Nm"]
    lo, hi = ax.get_ylim()
    assert max(abs(lo), abs(hi)) >= peak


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
    assert set(paths) == {
        "fig2_image_path", "fig3_errors", "depth", "torques", "parameters", "lyapunov", "prediction"
    }  # fmt: skip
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


def test_save_all_names_what_it_refuses(short, tmp_path):
    """The argument by name and the form it expects: not an AttributeError from a figure, nor
    a FileExistsError from the file system."""
    for kw, name in (
        ({"res": "res", "out_dir": tmp_path}, "res"),
        ({"res": short, "out_dir": 3}, "out_dir"),
        ({"res": short, "out_dir": tmp_path, "fmt": 2}, "fmt"),
        ({"res": short, "out_dir": tmp_path, "dpi": 0}, "dpi"),
    ):
        with pytest.raises(avservo.ConfigError) as err:
            plot.save_all(**kw)
        assert err.value.field == name
    taken = tmp_path / "a_file.png"
    taken.write_bytes(b"")
    with pytest.raises(avservo.ConfigError, match="not an existing file") as err:
        plot.save_all(short, taken)
    assert err.value.field == "out_dir" and not matplotlib.pyplot.get_fignums()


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


# ------------------------------------------------------------------------------ sweep figures


def _sweep_base(duration: float = 0.4) -> avservo.Scenario:
    sc = avservo.paper_scenario()
    sc.duration = duration
    return sc


@pytest.fixture(scope="module")
def random_table():
    """+-20 % in every link length and the camera distance: some runs diverge, some converge."""
    pytest.importorskip("pandas")
    vary = {"robot.link_lengths": avservo.Uniform(-0.2, 0.2), "camera.distance": avservo.Uniform(-0.2, 0.2)}
    t = avservo.sweep(_sweep_base(), vary, samples=60, seed=3, converged_px=5.0, progress=False)
    assert 0 < t["diverged"].sum() < len(t) and 0 < t["converged"].sum() < len(t)
    return t


@pytest.fixture(scope="module")
def grid_table():
    pytest.importorskip("pandas")
    vary = {
        "camera.distance": avservo.Grid([-0.2, 0.0, 0.2], mode="relative"),
        "robot.link_lengths": avservo.Grid([-0.2, 0.0, 0.1, 0.2], mode="relative"),
        "robot.masses": avservo.Uniform(-0.2, 0.2),
    }
    t = avservo.sweep(_sweep_base(), vary, samples=3, seed=1, converged_px=5.0, progress=False)
    assert 0 < t["diverged"].sum() < len(t)
    return t


def _as_dict(table) -> dict:
    return {c: table[c].to_numpy() for c in table.columns}


def _legend_text(ax) -> str:
    """The legend's entries and its title (where the figures put their notes)."""
    leg = ax.get_legend()
    return " ".join([leg.get_title().get_text(), *(t.get_text() for t in leg.get_texts())])


def _png(fig, tmp_path, name: str) -> None:
    path = tmp_path / f"{name}.png"
    fig.savefig(path, dpi=60)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("as_dict", [False, True])
def test_sweep_errors_histogram(random_table, as_dict, tmp_path):
    table = _as_dict(random_table) if as_dict else random_table
    fig = plot.sweep_errors(table)
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    assert ax.get_xscale() == "log"
    assert "(px" in ax.get_xlabel() and "(count)" in ax.get_ylabel()
    div = random_table["diverged"].to_numpy()
    completed = random_table["tail_peak_error_px"].to_numpy()[~div]
    heights = [p.get_height() for p in ax.patches]
    assert sum(heights) == len(completed)  # every completed run, and only those
    n, n_div = len(random_table), int(div.sum())
    assert f"{n} runs" in ax.get_title() and f"{n_div} diverged" in ax.get_title()
    legend = _legend_text(ax)
    assert f"{n_div} diverged runs" in legend and f"{len(completed)} completed runs" in legend
    assert f"median {np.median(completed):.3g} px" in legend
    below = int(np.sum(completed < 1.0))
    assert f"{below} runs below" in legend
    assert any(np.allclose(ln.get_xdata(), 1.0) for ln in ax.get_lines())  # the threshold line
    _png(fig, tmp_path, "errors")


def test_sweep_errors_other_columns_and_all_diverged(random_table):
    ax = plot.sweep_errors(random_table, "peak_torque_Nm").axes[0]
    assert "N m" in ax.get_xlabel() and "threshold" not in _legend_text(ax)
    assert sum(p.get_height() for p in ax.patches) == (~random_table["diverged"]).sum()
    only_div = random_table[random_table["diverged"]]
    ax = plot.sweep_errors(only_div).axes[0]
    assert not ax.patches[:-1] and f"{len(only_div)} diverged" in ax.get_title()
    with pytest.raises(ValueError, match="no column 'nope'"):
        plot.sweep_errors(random_table, "nope")
    with pytest.raises(TypeError, match="sweep table"):
        plot.sweep_errors([1, 2, 3])


def _series(ax) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    out = {}
    for c in ax.containers:
        line = c.lines[0]
        out[c.get_label().split(":")[0]] = (np.asarray(line.get_xdata()), np.asarray(line.get_ydata()))
    return out


@pytest.mark.parametrize("as_dict", [False, True])
def test_sweep_convergence_binned_by_relative_error(random_table, as_dict, tmp_path):
    table = _as_dict(random_table) if as_dict else random_table
    by = ["robot.link_lengths", "camera.distance"]
    fig = plot.sweep_convergence(table, by, bins=4)
    ax = fig.axes[0]
    assert "(%)" in ax.get_xlabel() and "(%)" in ax.get_ylabel() and ax.get_title()
    assert "nominal (paper_scenario())" in ax.get_xlabel() and "camera.distance = 2" in ax.get_xlabel()
    # Recompute: the largest |relative error| over the 4 quantities, quantile bins.
    nominal = np.array([0.5, 0.5, 0.5, 2.0])
    cols = ["robot.link_lengths[0]", "robot.link_lengths[1]", "robot.link_lengths[2]", "camera.distance"]
    size = 100 * np.abs(random_table[cols].to_numpy() / nominal - 1).max(axis=1)
    assert size.max() <= 20.0
    edges = np.quantile(size, np.linspace(0, 1, 5))
    idx = np.clip(np.digitize(size, edges[1:-1]), 0, 3)
    conv = random_table["converged"].to_numpy()
    div = random_table["diverged"].to_numpy()
    series = _series(ax)
    x, y = series["converged"]
    assert np.allclose(x, [(edges[i] + edges[i + 1]) / 2 for i in range(4)])
    assert np.allclose(y, [100 * conv[idx == i].mean() for i in range(4)])
    assert np.allclose(series["diverged"][1], [100 * div[idx == i].mean() for i in range(4)])
    assert "15 runs per point" in _legend_text(ax)  # quantile bins: 60 runs in 4 equal bins
    assert not [t for t in ax.texts if t.get_text().startswith("n=")]
    assert "Wilson" in _legend_text(ax)
    _png(fig, tmp_path, "convergence")


def test_sweep_convergence_error_bars_are_binomial(random_table):
    ax = plot.sweep_convergence(random_table, "camera.distance", bins=3, binning="width").axes[0]
    for c in ax.containers:
        y = c.lines[0].get_ydata()
        segs = [s for s in c.lines[2][-1].get_segments()]  # the vertical bars
        lo = np.array([s[:, 1].min() for s in segs])
        hi = np.array([s[:, 1].max() for s in segs])
        assert np.all(lo <= y + 1e-9) and np.all(y <= hi + 1e-9)
        assert np.all(lo >= 0) and np.all(hi <= 100)
        assert np.all(hi - lo > 5)  # about 20 runs per bin: wide intervals
    counts = [int(t.get_text()[2:]) for t in ax.texts if t.get_text().startswith("n=")]
    assert sum(counts) == len(random_table) and len(counts) == 3  # equal widths: unequal counts
    lo, hi = _wilson(np.array([0, 5, 10]), np.array([10, 10, 10]))
    assert lo[0] == 0 and hi[2] == 1
    assert lo[1] == pytest.approx(0.2366, abs=1e-4) and hi[1] == pytest.approx(0.7634, abs=1e-4)
    assert hi[0] == pytest.approx(0.2775, abs=1e-4)


def test_sweep_convergence_nominal_from_base_or_given(random_table):
    base = _sweep_base()
    base.camera.distance = 4.0  # a different nominal changes the deviations
    a = _series(plot.sweep_convergence(random_table, "camera.distance", base=base).axes[0])
    b = _series(plot.sweep_convergence(random_table, "camera.distance", nominal=4.0).axes[0])
    c = _series(plot.sweep_convergence(random_table, "camera.distance").axes[0])
    assert np.array_equal(a["converged"][0], b["converged"][0])
    assert a["converged"][0].min() > 40  # 1.6..2.4 m is 40..60 % from 4 m
    assert c["converged"][0].max() < 20
    ax = plot.sweep_convergence(random_table, "camera.distance", nominal=4.0).axes[0]
    assert "nominal (given): camera.distance = 4" in ax.get_xlabel()
    with pytest.raises(ValueError, match="no column for 'robot.com'"):
        plot.sweep_convergence(random_table, "robot.com")


def test_sweep_convergence_on_a_grid(grid_table):
    ax = plot.sweep_convergence(grid_table, "camera.distance").axes[0]
    x, y = _series(ax)["converged"]
    assert x.tolist() == [-20.0, 0.0, 20.0]
    g = grid_table["grid:camera.distance"]
    want = [100 * grid_table["converged"][g == v].mean() for v in (-0.2, 0.0, 0.2)]
    assert np.allclose(y, want)
    assert [t.get_text() for t in ax.get_xticklabels()] == ["-20 %", "+0 %", "+20 %"]
    assert ax.get_xlabel() == "relative error of camera.distance (%)"


@pytest.mark.parametrize("as_dict", [False, True])
def test_sweep_heatmap_convergence_rate(grid_table, as_dict, tmp_path):
    table = _as_dict(grid_table) if as_dict else grid_table
    fig = plot.sweep_heatmap(table, "camera.distance", "robot.link_lengths")
    ax = fig.axes[0]
    image = ax.images[0].get_array()
    assert image.shape == (4, 3)  # rows: y (link lengths), columns: x (camera distance)
    for j, ly in enumerate([-0.2, 0.0, 0.1, 0.2]):
        for i, dx in enumerate([-0.2, 0.0, 0.2]):
            m = (grid_table["grid:camera.distance"] == dx) & (grid_table["grid:robot.link_lengths"] == ly)
            assert m.sum() == 3
            assert image[j, i] == pytest.approx(100 * grid_table["converged"][m].mean())
    cbar = ax.images[0].colorbar
    assert cbar is not None and cbar.ax.get_ylabel() == "converged runs (%)"
    assert ax.get_xlabel() == "relative error of camera.distance (%)"
    assert ax.get_ylabel() == "relative error of robot.link_lengths (%)"
    assert [t.get_text() for t in ax.get_yticklabels()] == ["-20 %", "+0 %", "+10 %", "+20 %"]
    cells = [t.get_text() for t in ax.texts]
    assert len(cells) == 12 and all(t.endswith("/3") for t in cells)
    assert "Convergence rate" in ax.get_title() and "36 runs, 3 per cell" in ax.get_title()
    _png(fig, tmp_path, "heatmap")


def test_sweep_heatmap_other_values(grid_table):
    ax = plot.sweep_heatmap(
        grid_table, "grid:camera.distance", "robot.link_lengths", value="tail_peak_error_px", agg="median"
    ).axes[0]
    image = ax.images[0].get_array()
    gx, gy = grid_table["grid:camera.distance"], grid_table["grid:robot.link_lengths"]
    ok = ~grid_table["diverged"]
    for j, ly in enumerate([-0.2, 0.0, 0.1, 0.2]):
        for i, dx in enumerate([-0.2, 0.0, 0.2]):
            vals = grid_table["tail_peak_error_px"][(gx == dx) & (gy == ly) & ok]
            if len(vals):
                assert image[j, i] == pytest.approx(np.median(vals))
            else:
                assert np.ma.is_masked(image[j, i])
    assert "median of the tail peak image error" in ax.images[0].colorbar.ax.get_ylabel()
    assert "(px" in ax.images[0].colorbar.ax.get_ylabel()
    counts = plot.sweep_heatmap(grid_table, "camera.distance", "robot.link_lengths", "steps", "count")
    assert np.all(counts.axes[0].images[0].get_array() == 3)
    mx = plot.sweep_heatmap(grid_table, "camera.distance", "robot.link_lengths", "peak_torque_Nm", np.max)
    assert "N m" in mx.axes[0].images[0].colorbar.ax.get_ylabel()
    div = plot.sweep_heatmap(grid_table, "camera.distance", "robot.link_lengths", "diverged")
    assert div.axes[0].images[0].colorbar.ax.get_ylabel() == "diverged runs (%)"


def test_sweep_heatmap_needs_a_grid(random_table, grid_table):
    with pytest.raises(ValueError, match="needs a grid over 'camera.distance'"):
        plot.sweep_heatmap(random_table, "camera.distance", "robot.link_lengths")
    with pytest.raises(ValueError, match="agg"):
        plot.sweep_heatmap(grid_table, "camera.distance", "robot.link_lengths", agg="mode")


def test_sweep_example_script_runs_quick(tmp_path):
    """docs/sweep_example.py with tiny sample counts writes the three figures."""
    script = os.path.join(os.path.dirname(__file__), os.pardir, "docs", "sweep_example.py")
    out = subprocess.run(
        [sys.executable, script, "--quick", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    assert out.returncode == 0, out.stderr
    for name in ("sweep_errors", "sweep_convergence", "sweep_heatmap"):
        assert (tmp_path / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "converged" in out.stdout


# ------------------------------------------------------- one set of figures for every result


@pytest.fixture(scope="module")
def chain_short():
    sc = avservo.scenario("ur5-triangle")
    sc.duration = 0.3
    return avservo.simulate(sc)


def test_save_all_writes_the_same_figures_for_a_chain_run(short, chain_short, tmp_path):
    paper = plot.save_all(short, tmp_path / "paper", dpi=40)
    chain = plot.save_all(chain_short, tmp_path / "chain", dpi=40)
    assert list(paper) == list(chain) == list(plot.FIGURES)
    assert {p.name for p in (tmp_path / "chain").iterdir()} == {f"{n}.png" for n in plot.FIGURES}
    for p in chain.values():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not matplotlib.pyplot.get_fignums()


@pytest.mark.parametrize("name", SINGLE + MULTI)
def test_every_figure_draws_every_point_of_a_chain_run(chain_short, name):
    fig = getattr(plot, name)(chain_short)
    _check_figure(fig)


def test_chain_figures_are_the_figures_of_save_all(chain_short, short):
    x = chain_short.x
    lines = plot.image_path(chain_short).axes[0].get_lines()
    for i in range(x.shape[1]):
        assert any(np.array_equal(ln.get_xdata(), x[:, i, 0]) for ln in lines)
    pos = plot.errors(chain_short).axes[0]
    e = x - chain_short.x_d
    drawn = [ln.get_ydata() for ln in pos.get_lines() if len(ln.get_ydata()) == len(chain_short.t)]
    assert len(drawn) == 2 * x.shape[1]
    assert any(np.allclose(d, e[:, 2, 1]) for d in drawn)
    ax = plot.torques(chain_short).axes[0]
    peak = float(np.abs(chain_short.u).max())
    assert any("peak" in t.get_text() and f"{peak:.4g}" in t.get_text() for t in ax.get_legend().get_texts())
    assert "(46)" in _title(plot.lyapunov(chain_short))
    assert "(26)" in _title(plot.lyapunov(short))
    depth_lines = [ln for ln in plot.depth(chain_short).axes[0].get_lines() if len(ln.get_xdata()) > 1]
    assert len(depth_lines) == 2 * x.shape[1]
    assert plot.plot_chain_image is plot.image_path and plot.CHAIN_FIGURES is plot.FIGURES


def test_the_wilson_interval_holds_the_proportion_at_its_ends():
    """A bin where every run converged (k = n) or none did: the interval still contains k / n,
    so the error bars are never negative (sweep_convergence drew a 100 % bin as an error)."""
    n = np.arange(1, 400)
    for k in (n, np.zeros_like(n), n // 3):
        lo, hi = _wilson(k, n)
        p = k / n
        assert np.all(lo <= p) and np.all(p <= hi) and np.all(lo >= 0) and np.all(hi <= 1)
    lo, hi = _wilson(np.array([5]), np.array([10]))
    assert 0.2 < lo[0] < 0.5 < hi[0] < 0.8

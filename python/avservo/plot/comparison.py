"""The figures of a comparison of controllers (:func:`avservo.compare`): every controller's image
path in its own panel (:func:`compare_paths`) and their image errors against time
(:func:`compare_errors`), each controller in its colour of :data:`CONTROLLER_COLOURS`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from .style import PALETTE, _arr, _finish_time_axis, _legend, _new_axes, _new_figure

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

# --- comparisons (avservo.compare) ---------------------------------------------------------------


#: The colour of each controller in every comparison figure (:func:`compare_paths`,
#: :func:`compare_errors`), whatever the order or the set of controllers compared: colours of
#: :data:`PALETTE`, safe for colour-blind readers. Other controllers (baseline objects under
#: their own names) take the colours of :data:`SPARE_COLOURS` in order.
CONTROLLER_COLOURS = {
    "paper": PALETTE[0],  # blue
    "no_adaptation": PALETTE[1],  # orange
    "fixed_depth": PALETTE[5],  # sky blue: the paper's law, one estimate held
    "ibvs": PALETTE[3],  # vermillion
    "ibvs_estimated_depth": PALETTE[4],  # reddish purple
    "ibvs_fixed_depth": PALETTE[7],  # wine
    "ibvs_pd_gravity": PALETTE[2],  # bluish green
    "computed_torque": PALETTE[6],  # black
}

#: The colours of the controllers not in :data:`CONTROLLER_COLOURS` (in order, repeating):
#: Paul Tol's grey, indigo, teal and sand.
SPARE_COLOURS = ("#999999", "#332288", "#44AA99", "#DDCC77")

#: The marker of each controller in :func:`compare_errors`, drawn at staggered times so that
#: curves that coincide (fixed_depth on the paper's) each stay visible.
CONTROLLER_MARKERS = {
    "paper": "o",
    "no_adaptation": "v",
    "fixed_depth": "s",
    "ibvs": "^",
    "ibvs_estimated_depth": "D",
    "ibvs_fixed_depth": "P",
    "ibvs_pd_gravity": "X",
    "computed_torque": "*",
}
_SPARE_MARKERS = ("h", "p", "<", ">")


def controller_colours(names: list[str]) -> dict[str, str]:
    """name -> colour for the controllers of one comparison: :data:`CONTROLLER_COLOURS` for the
    named ones, :data:`SPARE_COLOURS` in order (repeating) for the others."""
    return _per_controller(names, CONTROLLER_COLOURS, SPARE_COLOURS)


def _per_controller(names: list[str], known: Mapping[str, str], spare: tuple[str, ...]) -> dict[str, str]:
    out: dict[str, str] = {}
    k = 0
    for name in names:
        if name in known:
            out[name] = known[name]
        else:
            out[name] = spare[k % len(spare)]
            k += 1
    return out


#: The paper's law with adaptation switched off: drawn dashed, so that a variant whose run
#: coincides with the paper's (the depth estimate barely moving) does not hide it.
_VARIANTS = ("no_adaptation", "fixed_depth")


def _compare_runs(cmp: Any) -> list[tuple[str, Any, float | None]]:
    """(name, SimResult or partial, time of divergence or None) for each run of a Comparison."""
    out = []
    for name, r in cmp.results.items():
        diverged = not hasattr(r, "image_error")
        res = getattr(r, "partial", None) if diverged else r
        if res is not None and len(res):
            out.append((name, res, float(getattr(r, "t", np.nan)) if diverged else None))
    return out


def _run_label(name: str, t_div: float | None) -> str:
    if t_div is None:
        return name
    return f"{name} (diverged at {t_div:.3g} s)" if math.isfinite(t_div) else f"{name} (diverged)"


def _box(p: np.ndarray) -> np.ndarray:
    """[u_min, v_min, u_max, v_max] of the finite points p (..., 2)."""
    q = p.reshape(-1, 2)
    q = q[np.all(np.isfinite(q), axis=1)]
    if not len(q):
        return np.array([np.nan, np.nan, np.nan, np.nan])
    return np.concatenate([q.min(axis=0), q.max(axis=0)])


def _union(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.concatenate([np.fmin(a[:2], b[:2]), np.fmax(a[2:], b[2:])])


def _path_view(xd: np.ndarray, x0: np.ndarray, paths: list[np.ndarray]) -> tuple[np.ndarray, list[bool]]:
    """The view of :func:`compare_paths`, set by the well-behaved paths, and which paths leave it.

    The reference is the box of the desired paths and the starts; a path is an outlier when it
    leaves that box widened by half its larger side on any edge. The view is the reference box
    joined with the boxes of the other paths, padded by 4 % of its larger side."""
    ref = _union(_box(xd), _box(x0))
    span = max(float(ref[2] - ref[0]), float(ref[3] - ref[1]), 1e-9)
    wide = ref + np.array([-0.5, -0.5, 0.5, 0.5]) * span
    out, view = [], ref.copy()
    for p in paths:
        b = _box(p)
        bad = bool(np.any(b[:2] < wide[:2]) or np.any(b[2:] > wide[2:]))
        out.append(bad)
        if not bad:
            view = _union(view, b)
    pad = 0.04 * max(float(view[2] - view[0]), float(view[3] - view[1]), 1e-9)
    return view + np.array([-pad, -pad, pad, pad]), out


def _call_out(ax: Axes, x: np.ndarray, view: np.ndarray, colour: str) -> None:
    """A path x (T, m, 2) that leaves the view: an arrow to where it first leaves, and a note
    with how far it goes (the view stays set by the others)."""
    inside = (x >= view[:2]) & (x <= view[2:])  # (T, m, 2)
    out = ~np.all(inside, axis=2)  # (T, m): point i outside at row k
    rows = np.nonzero(np.any(out, axis=1))[0]
    k = int(rows[0]) if rows.size else len(x) - 1
    i = int(np.argmax(out[k]))
    edge = np.clip(x[k, i], view[:2], view[2:])
    b = _box(x)
    ax.annotate(
        f"leaves this view:\nu = {b[0]:.0f} to {b[2]:.0f} px,\nv = {b[1]:.0f} to {b[3]:.0f} px",
        xy=(float(edge[0]), float(edge[1])),
        xytext=(0.5, 0.5),
        textcoords="axes fraction",
        ha="center",
        va="center",
        fontsize="x-small",
        color=colour,
        bbox={"boxstyle": "round", "fc": "white", "ec": colour, "alpha": 0.9},
        arrowprops={"arrowstyle": "->", "color": colour, "lw": 1.2},
        zorder=6,
    )


def compare_paths(cmp: Any, fig: Figure | None = None) -> Figure:
    """The image paths of every controller of an :func:`avservo.compare` over the desired path
    (px, v pointing down as in a camera image): one panel per controller (small multiples,
    same axes), so that paths that coincide (a variant on the paper's) each stay visible. With
    several feature points (a chain scenario) every point's path is drawn.

    The view is set by the well-behaved paths (:func:`_path_view`); a path that leaves it is
    clipped, and an arrow marks where it leaves, with how far it goes. Each controller has its
    colour of :data:`CONTROLLER_COLOURS`, the same in :func:`compare_errors`."""
    runs = _compare_runs(cmp)
    if not runs:
        fig = _new_figure(fig, (6.0, 4.0))
        ax = fig.subplots()
        ax.text(0.5, 0.5, "no run to draw", ha="center", va="center", transform=ax.transAxes)
        fig.suptitle("Image paths of the compared controllers")
        return fig
    xd = _arr(runs[0][1], "x_d")
    x0 = _arr(runs[0][1], "x")[0]
    m = xd.shape[1]
    paths = [_arr(res, "x") for _, res, _ in runs]
    view, outliers = _path_view(xd, x0, paths)
    ncols = min(len(runs), 3)
    nrows = -(-len(runs) // ncols)
    aspect = min(max(float((view[3] - view[1]) / (view[2] - view[0])), 0.4), 2.5)
    fig = _new_figure(fig, (3.3 * ncols + 0.6, (3.0 * aspect + 0.8) * nrows + 1.0))
    axes = fig.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False).ravel()
    colours = controller_colours([name for name, _, _ in runs])
    desired = "desired path $x_d(t)$" if m == 1 else "desired paths $x_{d,i}(t)$"
    for ax, (name, _res, t_div), x, outlier in zip(axes, runs, paths, outliers, strict=False):
        for i in range(m):
            first = i == 0
            ax.plot(xd[:, i, 0], xd[:, i, 1], color="0.75", lw=5, solid_capstyle="round", zorder=1,
                    label=desired if first else None)  # fmt: skip
            ax.plot(x[:, i, 0], x[:, i, 1], color=colours[name], lw=1.0, zorder=3,
                    label="actual path (the panel's colour)" if first else None)  # fmt: skip
        ax.plot(x0[:, 0], x0[:, 1], "o", mfc="none", mec="k", ms=7, ls="none", zorder=5,
                label="start $x(0)$" if m == 1 else "starts $x_i(0)$")  # fmt: skip
        if outlier:
            _call_out(ax, x, view, colours[name])
        ax.set_title(_run_label(name, t_div), fontsize="medium", color=colours[name])
        ax.grid(True, alpha=0.3)
        ax.set_aspect("equal", adjustable="box")
    for ax in axes[len(runs) :]:
        ax.axis("off")
    ax0 = axes[0]
    ax0.set_xlim(view[0], view[2])
    ax0.set_ylim(view[3], view[1])  # v down, as in a camera image (the panels share the axes)
    for k, ax in enumerate(axes[: len(runs)]):
        c = k % ncols
        if k + ncols >= len(runs):  # no panel below: this one carries the u axis
            ax.set_xlabel("image $u$ (px)")
            ax.xaxis.set_tick_params(labelbottom=True)
        if c == 0:
            ax.set_ylabel("image $v$ (px, down)")
    fig.legend(*ax0.get_legend_handles_labels(), loc="outside lower center", ncols=3, fontsize="small",
               frameon=False)  # fmt: skip
    pts = "" if m == 1 else f", {m} feature points"
    t = _arr(runs[0][1], "t")
    span = f", $t$ = {t[0]:g} to {t[-1]:g} s" if len(t) else ""
    fig.suptitle(f"Image paths of the compared controllers{pts}{span}")
    return fig


def _window_rms(t: np.ndarray, e: np.ndarray, width: float) -> np.ndarray:
    """The RMS of e over a centred window of ``width`` seconds at every row (NaNs ignored)."""
    if len(t) < 3 or width <= 0:
        return e.copy()
    dt = float(np.median(np.diff(t)))
    k = max(int(round(width / max(dt, 1e-300))), 1)
    if k < 2:
        return e.copy()
    sq = np.where(np.isfinite(e), e * e, 0.0)
    ok = np.isfinite(e).astype(float)
    ker = np.ones(k)
    num = np.convolve(sq, ker, mode="same")
    den = np.convolve(ok, ker, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, np.sqrt(num / np.maximum(den, 1)), np.nan)


def compare_errors(cmp: Any, ax: Axes | None = None) -> Figure:
    """|x - x_d| (px, log scale) against time for every controller of an :func:`avservo.compare`;
    with several feature points, the worst point's error at each instant (as in the table).

    Each sample is drawn thin and faint; over it, the RMS over a sliding window (1 % of the run,
    at least 5 samples) in a bold line that carries the controller's marker at staggered times,
    so that curves that coincide (fixed_depth on the paper's) each stay visible. Each
    controller has its colour of :data:`CONTROLLER_COLOURS`, as in :func:`compare_paths`, and
    its marker of :data:`CONTROLLER_MARKERS`; the paper's variants are dashed. A zero error (not
    on a log axis) is left out. The legend sits to the right of the axes."""
    fig, ax = _new_axes(ax, (9.5, 4.8))
    m = 1
    runs = _compare_runs(cmp)
    names = [name for name, _, _ in runs]
    colours = controller_colours(names)
    markers = _per_controller(names, CONTROLLER_MARKERS, _SPARE_MARKERS)
    width = 0.0
    for k, (name, res, t_div) in enumerate(runs):
        t = _arr(res, "t")
        err = np.linalg.norm(_arr(res, "x") - _arr(res, "x_d"), axis=2)
        m = err.shape[1]
        e = err.max(axis=1) if m else np.zeros(len(err))
        e = np.where(e > 0, e, np.nan)
        width = max(0.01 * float(t[-1] - t[0]), 5 * float(np.median(np.diff(t)))) if len(t) > 1 else 0.0
        ls = "--" if name in _VARIANTS else "-"
        ax.semilogy(t, e, lw=0.5, ls="-", color=colours[name], alpha=0.3, zorder=2)
        step = max(len(t) // 12, 1)
        ax.semilogy(t, _window_rms(t, e, width), lw=1.6, ls=ls, color=colours[name], zorder=3,
                    marker=markers[name], ms=6, mfc="white", mew=1.3,
                    markevery=(int(step * (k + 0.5) / max(len(runs), 1)), step),
                    label=_run_label(name, t_div))  # fmt: skip
    band = getattr(cmp, "settle_px", 1.0)
    ax.axhline(band, color="0.3", ls=":", lw=1.2, label=f"settling band {band:g} px", zorder=1)
    _finish_time_axis(ax, _arr(runs[0][1], "t") if runs else np.zeros(0))
    what = "$|x - x_d|$" if m == 1 else r"$\max_i\,|x_i - x_{d,i}|$"
    ax.set_ylabel(f"image error {what} (px, log)")
    ax.set_title("Image error of the compared controllers" + ("" if m == 1 else " (worst point)"))
    ax.grid(True, which="both", alpha=0.3)
    notes = [f"bold: RMS over {width:.2g} s windows", "faint: every sample"] if runs else []
    _legend(ax, notes, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    return fig

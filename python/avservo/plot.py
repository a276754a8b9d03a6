"""Figures of a simulation run (matplotlib).

Every function takes the :class:`avservo.SimResult` of any scenario (the paper's run is m = 1) and
returns the matplotlib ``Figure`` it drew on; ``ax=`` draws into an existing axes, ``fig=`` into
an existing figure (cleared first), instead of a new pyplot figure.

- :func:`image_path`: the paper's Fig. 2, desired vs. actual path of every point in the image.
- :func:`errors`: the paper's Fig. 3, image position and velocity errors against time.
- :func:`image_errors`: |x_i - x_d,i| of every point, log scale.
- :func:`depth`: true and estimated depth of every feature point.
- :func:`torques`: joint torques.
- :func:`parameters`: the adaptive estimates with their true values.
- :func:`lyapunov`: the Lyapunov-like function (26).
- :func:`prediction`: what the estimates predict wrongly (dynamics, depth, image Jacobian).
- :func:`save_all`: the figures of :data:`FIGURES` (the same names for every result), written
  to a directory. The former chain functions (``plot_chain_image``, ..., ``chain_figures``) are
  aliases of these.

Figures of a sweep (the table of :func:`avservo.sweep`, a pandas DataFrame or a dict of arrays):

- :func:`sweep_errors`: the distribution of an error over the runs (log-x histogram), the
  diverged runs counted separately.
- :func:`sweep_convergence`: the fraction of runs that converge (and that diverge) against the
  size of the uncertainty, with binomial error bars.
- :func:`sweep_heatmap`: a value (by default the convergence rate) over a 2-parameter grid.

matplotlib is an optional dependency (``pip install avservo[plot]``). It is imported on the
first call of a function of this module, never by ``import avservo``; on a headless Linux
machine with no backend chosen (no ``MPLBACKEND``, no ``matplotlib.use``) the non-interactive
``Agg`` backend is selected.

The torques, whose peak at t = 0 is orders of magnitude above their steady values, are drawn
on a *symlog* axis: linear within +-T (shaded), logarithmic beyond, where T is the largest
magnitude over the second half of the run (at least 1e-4 of the peak) rounded up to 1, 2 or
5 x 10^k; this happens only when the peak exceeds that magnitude 20-fold, the axis label states
T, and a linear inset shows the initial transient with the peak marked. The errors of Fig. 3
stay on linear axes that show the whole range, with a zoomed inset of the rest of the run.
The estimates are drawn relative to their true values, coinciding curves under one legend
entry. In the comparison figures each controller has one colour (:data:`CONTROLLER_COLOURS`)
and one panel of :func:`compare_paths`. Every colour comes from :data:`PALETTE` (Okabe-Ito,
safe for colour-blind readers); a legend entry always has a visible handle, and notes that
belong to no curve go into the legend's title.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "CONTROLLER_COLOURS",
    "CONTROLLER_MARKERS",
    "FIGURES",
    "PALETTE",
    "SPARE_COLOURS",
    "controller_colours",
    "depth",
    "errors",
    "compare_errors",
    "compare_paths",
    "image_path",
    "lyapunov",
    "parameters",
    "prediction",
    "save_all",
    "sweep_convergence",
    "sweep_errors",
    "sweep_heatmap",
    "torques",
]

_INSTALL_HINT = (
    "avservo.plot needs matplotlib, which is not installed: "
    "pip install avservo[plot]  (or: pip install matplotlib)"
)


def _pyplot() -> Any:
    """matplotlib.pyplot, choosing Agg on a headless machine if no backend was chosen."""
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - exercised only without matplotlib
        raise ImportError(_INSTALL_HINT) from exc
    chosen = getattr(matplotlib.rcParams, "_get_backend_or_none", lambda: "unknown")()
    headless = (
        not os.environ.get("DISPLAY")
        and not os.environ.get("WAYLAND_DISPLAY")
        and sys.platform not in ("darwin", "win32")
    )
    if chosen is None and headless:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# ----------------------------------------------------------------------------------- helpers

#: The colours of every figure: Okabe and Ito's palette for colour-blind readers (B. Wong,
#: "Points of view: Color blindness", Nature Methods 8, 441, 2011), whose colours stay distinct
#: under protanopia, deuteranopia and tritanopia; yellow, too light on white, is left out.
#: Curve i of a figure (a point, a joint) is drawn in ``PALETTE[i % len(PALETTE)]``.
PALETTE = (
    "#0072B2",  # blue
    "#E69F00",  # orange
    "#009E73",  # bluish green
    "#D55E00",  # vermillion
    "#CC79A7",  # reddish purple
    "#56B4E9",  # sky blue
    "#000000",  # black
    "#882255",  # wine (Paul Tol's): an eighth colour, for figures with more curves
)


def _colour(i: int) -> str:
    """The colour of curve i of a figure (:data:`PALETTE`, cycling)."""
    return PALETTE[i % len(PALETTE)]


def _legend(ax: Axes, notes: list[str] | tuple[str, ...] = (), **kw: Any) -> Any:
    """The legend of ``ax``: its labelled artists, every entry with a handle; ``notes`` (lines of
    text that belong to no curve: a count, a final value, how to read the bars) go into the
    legend's title, above the entries, instead of entries with an empty handle."""
    if notes:
        kw.setdefault("title", "\n".join(notes))
        kw.setdefault("title_fontsize", kw.get("fontsize", "small"))
        kw.setdefault("alignment", "left")
    return ax.legend(**kw)


def _wrapped(text: str, width: int) -> str:
    """``text`` wrapped at ``width`` characters, a mathtext span ``$...$`` kept on one line: for
    titles and labels that would otherwise run past the edge of the figure."""
    import re
    import textwrap

    if len(text) <= width:
        return text
    glued = re.sub(r"\$[^$]*\$", lambda m: m.group(0).replace(" ", "\x00"), text)
    lines = textwrap.wrap(glued, width, break_long_words=False, break_on_hyphens=False)
    return "\n".join(lines).replace("\x00", " ")


def _new_axes(ax: Axes | None, figsize: tuple[float, float]) -> tuple[Figure, Axes]:
    if ax is not None:
        return ax.figure, ax
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=figsize, layout="constrained")
    return fig, ax


def _new_figure(fig: Figure | None, figsize: tuple[float, float]) -> Figure:
    if fig is not None:
        fig.clear()
        return fig
    plt = _pyplot()
    return plt.figure(figsize=figsize, layout="constrained")


def _arr(res: Any, name: str) -> np.ndarray:
    return np.asarray(getattr(res, name), dtype=float)


def _nice_ceil(x: float) -> float:
    """The smallest of 1, 2, 5 x 10^k that is >= x (x > 0)."""
    k = math.floor(math.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0):
        v = m * 10.0**k
        if v >= x * (1 - 1e-12):
            return v
    return 10.0 ** (k + 1)  # pragma: no cover


def _steady_scale(t: np.ndarray, y: np.ndarray) -> float:
    """Largest |y| over the second half of the run (the "steady" part), > 0 when y is not 0."""
    if len(t) == 0:
        return 0.0
    late = t >= t[0] + 0.5 * (t[-1] - t[0])
    vals = np.abs(y[late]) if np.any(late) else np.abs(y)
    vals = vals[np.isfinite(vals)]
    return float(vals.max()) if vals.size else 0.0


def _maybe_symlog(ax: Axes, t: np.ndarray, y: np.ndarray, unit: str, what: str) -> float | None:
    """Symlog y if the peak exceeds the steady magnitude by more than 20x; label says how.

    Major ticks: 0, +-T (the edges of the linear band, shaded) and the decades beyond T.
    Returns T, or None if the axis stays linear.
    """
    from matplotlib.ticker import FuncFormatter, SymmetricalLogLocator

    finite = y[np.isfinite(y)]
    peak = float(np.abs(finite).max()) if finite.size else 0.0
    steady = max(_steady_scale(t, y), 1e-4 * peak)
    if not (peak > 0 and peak > 20 * steady):
        ax.set_ylabel(f"{what} ({unit})")
        return None
    thr = _nice_ceil(steady)
    ax.set_yscale("symlog", linthresh=thr, linscale=1.0)
    ax.axhspan(-thr, thr, color="0.93", zorder=0, lw=0)
    lo, hi = float(finite.min()), float(finite.max())
    ticks = [0.0, thr, -thr]
    k = math.floor(math.log10(thr)) + 1
    while 10.0**k <= 1.0001 * max(abs(lo), abs(hi)) * 10:
        d = 10.0**k
        if d > 2.5 * thr:
            if hi > 0.3 * d:
                ticks.append(d)
            if lo < -0.3 * d:
                ticks.append(-d)
        k += 1
    ylim = ax.get_ylim()
    ax.set_yticks(sorted(ticks))
    ax.set_ylim(ylim)
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    ax.yaxis.set_minor_locator(SymmetricalLogLocator(linthresh=thr, base=10, subs=np.arange(2, 10)))
    ax.set_ylabel(f"{what} ({unit})\nsymlog: linear within \u00b1{thr:g} (shaded)")
    return thr


def _zoom_inset(ax: Axes, t: np.ndarray, y: np.ndarray, unit: str = "") -> Axes | None:
    """An inset of ``ax`` (linear, like ``ax``) zooming on the late part of the curves y (T, k).

    Drawn when the peak |y| exceeds the largest |y| over the second half of the run (see
    :func:`_steady_scale`) more than 20-fold. Its band T is that magnitude rounded up to 1, 2 or
    5 x 10^k, widened in those steps (up to 1/20 of the peak) while |y| settles within +-T only
    after the first tenth of the run; its time axis starts where |y| stays within +-T up to the
    end, its y axis spans +-1.15 T. It takes the half of
    the axes (upper or lower) away from the zero line, where the late curves lie, and starts to
    the right of the initial transient; a rectangle on ``ax`` marks the zoomed region. Returns
    the inset, or None.
    """
    finite = y[np.isfinite(y)]
    peak = float(np.abs(finite).max()) if finite.size else 0.0
    steady = max(_steady_scale(t, y), 1e-4 * peak)
    if len(t) < 3 or not (peak > 0 and peak > 20 * steady):
        return None
    a = np.nanmax(np.abs(y), axis=1)

    def settled_from(band: float) -> int:
        outside = np.nonzero(a > band)[0]
        return min(int(outside[-1]) + 1 if outside.size else 0, len(t) - 2)

    # the band: the steady magnitude rounded up, widened (1, 2, 5 x 10^k) while the curves
    # reach it only after the first tenth of the run, up to 1/20 of the peak
    thr = _nice_ceil(steady)
    k0 = settled_from(thr)
    while t[k0] > t[0] + 0.1 * (t[-1] - t[0]) and _nice_ceil(thr * 1.01) <= peak / 20:
        thr = _nice_ceil(thr * 1.01)
        k0 = settled_from(thr)
    t0, t1 = float(t[k0]), float(t[-1])
    lo, hi = ax.get_ylim()
    zero = (0.0 - lo) / (hi - lo) if hi > lo else 0.5
    start = (t0 - float(t[0])) / max(float(t[-1] - t[0]), 1e-300)
    x = min(max(0.3, start + 0.08), 0.55)
    h = 0.42
    y0 = 0.08 if zero > 0.5 else 0.92 - h
    ins = ax.inset_axes((x, y0, 0.97 - x, h))
    sel = slice(k0, None)
    for line in ax.get_lines():
        data = np.asarray(line.get_ydata(), dtype=float)
        if len(data) == len(t):
            ins.plot(t[sel], data[sel], ls=line.get_linestyle(), color=line.get_color(), lw=0.8)
    ins.axhline(0.0, color="0.4", lw=0.6)
    ins.set_xlim(t0, t1)
    ins.set_ylim(-1.15 * thr, 1.15 * thr)
    ins.set_title(
        f"zoom: $t$ = {t0:.3g} to {t1:.3g} s, within \u00b1{thr:g} {unit}".rstrip(), fontsize="x-small", pad=2
    )
    ins.tick_params(labelsize="x-small")
    if unit:
        ins.set_ylabel(f"({unit})", fontsize="x-small", labelpad=1)
    ins.grid(True, alpha=0.3)
    from matplotlib.patches import Rectangle

    # the zoomed region; no connector lines, which would cross the curves
    ax.add_patch(Rectangle((t0, -1.15 * thr), t1 - t0, 2.3 * thr, fill=False, ec="0.35", lw=0.8, ls="--"))
    return ins


def _finish_time_axis(ax: Axes, t: np.ndarray) -> None:
    ax.set_xlabel("time $t$ (s)")
    if len(t):
        ax.set_xlim(float(t[0]), float(t[-1]))
    ax.grid(True, alpha=0.3)


# ------------------------------------------------------------------- one result, m points
#
# Every figure below draws m feature points (the paper's run being m = 1) from either result
# class through these adapters; point i is drawn in colour _colour(i) when there are several.


def _desired_velocity(res: Any) -> tuple[np.ndarray, bool]:
    """x_d-dot as (T, m, 2), and whether it was recorded (else finite differences of x_d)."""
    if getattr(res, "xd_d", None) is not None:
        return _arr(res, "xd_d"), True
    xd = _arr(res, "x_d")
    t = _arr(res, "t")
    if len(t) < 2:
        return np.zeros_like(xd), False
    return np.gradient(xd, t, axis=0), False


def _v(res: Any) -> np.ndarray:
    """The recorded Lyapunov function V (26)/(46)."""
    return np.asarray(res.lyapunov, dtype=float)


def _is_paper(res: Any) -> bool:
    """The paper's Section III run (its V is (26)); a chain run's is (46)."""
    return getattr(res.scenario, "is_chain", True) is False


def _names(res: Any) -> dict[str, list[str]]:
    return res.parameter_names


def _point_label(i: int) -> str:
    return f"point {i}"


def _closed(p: np.ndarray) -> np.ndarray:
    """The polygon through the rows of p (k, 2), closed when it has 3 or more corners."""
    return np.vstack([p, p[:1]]) if len(p) >= 3 else p


def _direction_arrows(ax: Axes, t: np.ndarray, xd: np.ndarray, color: str) -> None:
    """Arrowheads on a desired path (T, 2), at 15 % and 65 % of its first second."""
    if len(t) <= 2:
        return
    for frac in (0.15, 0.65):
        k = int(np.searchsorted(t, t[0] + frac * min(1.0, t[-1] - t[0])))
        k = min(max(k, 1), len(t) - 1)
        ax.annotate(
            "",
            xy=(xd[k, 0], xd[k, 1]),
            xytext=(xd[k - 1, 0], xd[k - 1, 1]),
            arrowprops={
                "arrowstyle": "-|>",
                "color": color,
                "lw": 0,
                "mutation_scale": 16,
                "shrinkA": 0,
                "shrinkB": 0,
            },
        )


def image_path(res: Any, ax: Axes | None = None) -> Figure:
    """The paper's Fig. 2: desired vs. actual path of every feature point in the image (px).

    One point (the paper's run): the desired path as a wide light band with arrows, the actual
    path on top, both starts marked. Several points: each point's desired path (a wide light
    band) and actual path (thin, on top) in its own colour, start markers, and the shape the
    points form at t = 0 (thin grey), at the end (thin black) and the desired one at the end
    (a wide light grey band under it).
    The image v axis points down, as in a camera image; both axes have the same scale.
    """
    fig, ax = _new_axes(ax, (6.4, 6.0))
    x = _arr(res, "x")
    xd = _arr(res, "x_d")
    t = _arr(res, "t")
    m = x.shape[1]
    if m == 1:
        a, d = x[:, 0], xd[:, 0]
        # Desired: a wide light band (dashes would fill in where the path repeats); actual on top.
        ax.plot(d[:, 0], d[:, 1], "-", color=_colour(0), lw=4.0, alpha=0.4, solid_capstyle="round",
                label="desired $x_d(t)$ (arrows: direction)")  # fmt: skip
        ax.plot(a[:, 0], a[:, 1], "-", color=_colour(3), lw=1.0, label="actual $x(t)$")
        if len(t):
            ax.plot(d[0, 0], d[0, 1], "s", color=_colour(0), ms=7, mfc="none", mew=1.6,
                    label=f"desired start $x_d(0)$ = ({d[0, 0]:.1f}, {d[0, 1]:.1f})")  # fmt: skip
            ax.plot(a[0, 0], a[0, 1], "o", color=_colour(3), ms=7, mfc="none", mew=1.6,
                    label=f"actual start $x(0)$ = ({a[0, 0]:.1f}, {a[0, 1]:.1f})")  # fmt: skip
        _direction_arrows(ax, t, d, "navy")
    else:
        # as for one point: each desired path a wide light band in the point's colour, the
        # actual path thin on top (a dashed desired path would hide under it)
        for i in range(m):
            c = _colour(i)
            ax.plot(xd[:, i, 0], xd[:, i, 1], "-", color=c, lw=4.0, alpha=0.35, solid_capstyle="round")
            ax.plot(x[:, i, 0], x[:, i, 1], "-", color=c, lw=1.0, label=_point_label(i))
            if len(t):
                ax.plot(x[0, i, 0], x[0, i, 1], "o", color=c, ms=7, mfc="none", mew=1.5)
                ax.plot(xd[0, i, 0], xd[0, i, 1], "s", color=c, ms=6, mfc="none", mew=1.2)
        ax.plot([], [], "-", color="0.5", lw=4.0, alpha=0.35, label="desired path (wide band)")
        ax.plot([], [], "-", color="0.3", lw=1.0, label="actual path")
        if len(t):
            ax.plot([], [], "o", color="0.3", mfc="none", label="actual start $x_i(0)$")
            ax.plot([], [], "s", color="0.3", mfc="none", label="desired start $x_{d,i}(0)$")
            s0, s1, sd = _closed(x[0]), _closed(x[-1]), _closed(xd[-1])
            ax.plot(s0[:, 0], s0[:, 1], "-", color="0.55", lw=0.8, label="shape at $t = 0$")
            ax.plot(sd[:, 0], sd[:, 1], "-", color="0.6", lw=3.0, alpha=0.5, label="desired shape at the end")
            ax.plot(s1[:, 0], s1[:, 1], "-", color="k", lw=0.8, label=f"shape at $t$ = {t[-1]:g} s")
    ax.set_aspect("equal", adjustable="box")
    ax.invert_yaxis()
    ax.set_xlabel("image coordinate $u$ (px)")
    ax.set_ylabel("image coordinate $v$ (px, pointing down)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncols=2, fontsize="small", frameon=False)
    span = f" ($t$ = {t[0]:g} to {t[-1]:g} s)" if len(t) else ""
    if m == 1:
        ax.set_title(f"Desired vs. actual path{span}")
    else:
        name = getattr(getattr(res, "scenario", None), "name", "") or ""
        ax.set_title(
            (f"{name}\n" if name else "")
            + _wrapped(f"desired vs. actual paths of {m} feature points{span}", 64)
        )
    return fig


def errors(res: Any, fig: Figure | None = None) -> Figure:
    """The paper's Fig. 3: position errors x_i - x_d,i (px) and velocity errors xdot_i -
    xd_d,i (px/s) of every point (u solid, v dashed when there are several points).

    Both axes are linear and show the whole range, the initial error included. When the peak
    exceeds the late magnitude more than 20-fold, an inset zooms on the rest of the run (from
    the time the error stays within the band +-T of :func:`_zoom_inset`), placed in the half of
    the axes the curves leave empty, and a rectangle marks the zoomed region. A result without
    the desired image velocity (a chain run) has it from finite differences of x_d, as the
    panel's title says.
    """
    fig = _new_figure(fig, (9.0, 6.4))
    t = _arr(res, "t")
    e = _arr(res, "x") - _arr(res, "x_d")
    xd_d, recorded = _desired_velocity(res)
    ev = _arr(res, "xdot") - xd_d
    m = e.shape[1]
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for ax, err, sym, unit, what in (
        (ax1, e, "", "px", "position error"),
        (ax2, ev, r"\dot", "px/s", "velocity error"),
    ):
        comps = (rf"{sym} u - {sym} u_d", rf"{sym} v - {sym} v_d") if sym else ("u - u_d", "v - v_d")
        for i in range(m):
            if m == 1:
                styles = ((_colour(0), "-", f"${comps[0]}$"), (_colour(1), "-", f"${comps[1]}$"))
            else:
                styles = ((_colour(i), "-", f"{_point_label(i)}: ${comps[0]}$"),
                          (_colour(i), "--", f"{_point_label(i)}: ${comps[1]}$"))  # fmt: skip
            for j, (color, ls, label) in enumerate(styles):
                ax.plot(t, err[:, i, j], ls, color=color, lw=1.0, label=label)
        ax.axhline(0.0, color="0.4", lw=0.6)
        ax.set_ylabel(f"{what} ({unit})")
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize="small", frameon=False)
        _finish_time_axis(ax, t)
        _zoom_inset(ax, t, err.reshape(len(t), -1), unit)
    ax1.set_xlabel("")
    ax1.set_title("image position error $x - x_d$", fontsize="medium")
    note = "" if recorded else r" ($\dot x_d$ by finite differences of $x_d$)"
    ax2.set_title(r"image velocity error $\dot x - \dot x_d$" + note, fontsize="medium")
    fig.suptitle("Position and velocity errors")
    return fig


def image_errors(res: Any, ax: Axes | None = None) -> Figure:
    """Image error |x_i - x_d,i| (px) of every point against time, log scale."""
    fig, ax = _new_axes(ax, (8.0, 4.4))
    t = _arr(res, "t")
    e = np.linalg.norm(_arr(res, "x") - _arr(res, "x_d"), axis=2)
    for i in range(e.shape[1]):
        final = f", final {e[-1, i]:.3g} px" if len(t) else ""
        ax.plot(t, np.where(e[:, i] > 0, e[:, i], np.nan), color=_colour(i), lw=1.2,
                label=f"{_point_label(i)}{final}")  # fmt: skip
    if np.any(e > 0):
        ax.set_yscale("log")
    ax.set_ylabel("image error $|x_i - x_{d,i}|$ (px, log)")
    _finish_time_axis(ax, t)
    ax.legend(loc="best", fontsize="small")
    ax.set_title("Image error of every feature point")
    return fig


def depth(res: Any, ax: Axes | None = None) -> Figure:
    """True depth z_i (solid) and estimated depth z_hat_i (dashed) of every point (m)."""
    fig, ax = _new_axes(ax, (8.0, 4.2))
    t = _arr(res, "t")
    z = _arr(res, "z")
    zh = _arr(res, "z_hat")
    m = z.shape[1]
    for i in range(m):
        if m == 1:
            c, cz = _colour(3), _colour(0)
            lt, le = "true depth $z$", r"estimated depth $\hat z$"
        else:
            c = cz = _colour(i)
            lt, le = f"{_point_label(i)}: true $z_{i}$", rf"{_point_label(i)}: estimated $\hat z_{i}$"
        ax.plot(t, z[:, i], "-", color=cz, lw=1.4, label=lt)
        ax.plot(t, zh[:, i], "--", color=c, lw=1.4, label=le)
    ax.set_ylabel("depth of the feature point (m)" if m == 1 else "depth of the feature points (m)")
    _finish_time_axis(ax, t)
    ax.legend(loc="best", fontsize="small", ncols=1 if m == 1 else 2)
    ax.set_title("True and estimated depth" if m == 1 else "True and estimated depths")
    return fig


def torques(res: Any, ax: Axes | None = None) -> Figure:
    """Joint torques u_1..u_n (N m) against time, symlog when the initial peak dominates, the
    peak |u_j| marked."""
    fig, ax = _new_axes(ax, (8.0, 4.6))
    t = _arr(res, "t")
    u = _arr(res, "u")
    n = u.shape[1] if u.ndim == 2 else 0
    for i in range(n):
        ax.plot(t, u[:, i], color=_colour(i), lw=1.0, label=f"$u_{{{i + 1}}}$")
    ax.axhline(0.0, color="0.4", lw=0.6)
    thr = _maybe_symlog(ax, t, u, "N m", "joint torque")
    if u.size:
        k, j = np.unravel_index(int(np.nanargmax(np.abs(u))), u.shape)
        ax.plot(t[k], u[k, j], "x", color="k", ms=7, clip_on=False,
                label=f"peak $|u_{{{j + 1}}}|$ = {abs(u[k, j]):.4g} N m at $t$ = {t[k]:.3g} s")  # fmt: skip
    _finish_time_axis(ax, t)
    ax.legend(loc="upper right", fontsize="small", ncols=1 if n <= 3 else 2)
    if u.size and len(t) > 2:
        a = np.nanmax(np.abs(u), axis=1)
        band = thr if thr is not None else _nice_ceil(max(_steady_scale(t, a), 1e-4 * float(a.max()), 1e-300))
        _torque_inset(ax, t, u, band)
    ax.set_title("Joint torques")
    return fig


def _torque_inset(ax: Axes, t: np.ndarray, u: np.ndarray, thr: float) -> Axes | None:
    """Inset, linear y: the initial transient, until 5x the time |u| first falls within +-thr
    (at least 20 samples, at most a quarter of the run), with the peak marked; drawn when the
    peak |u| lies in that window. It sits on the left, above or below the curves after the
    window, whichever leaves more room, so that neither its ticks nor its title lie on a curve;
    its units are in its title."""
    a = np.nanmax(np.abs(u), axis=1)
    below = np.nonzero(a <= thr)[0]
    k_cross = int(below[0]) if below.size else len(t) - 1
    span = t[-1] - t[0]
    t_end = t[0] + min(max(5 * (t[k_cross] - t[0]), 20 * (t[1] - t[0])), 0.25 * span)
    sel = t <= t_end
    k, j = np.unravel_index(int(np.nanargmax(np.abs(u))), u.shape)
    if not sel[k] or np.all(sel):
        return None
    # where the curves after the window lie, in axes fractions (symlog or linear alike)
    to_axes = ax.transScale + ax.transLimits
    late = u[~sel]
    hi = float(to_axes.transform((float(t[0]), float(np.nanmax(late))))[1])
    lo = float(to_axes.transform((float(t[0]), float(np.nanmin(late))))[1])
    above = 1.0 - hi >= lo
    room = (1.0 - hi) if above else lo
    h = min(0.33, room - 0.17)
    if h < 0.12:
        return None
    y0 = hi + 0.08 if above else lo - 0.1 - h
    scale, unit = (1e3, "ms") if t_end - t[0] < 1.0 else (1.0, "s")
    ins = ax.inset_axes((0.1, y0, 0.42, h))
    for i in range(u.shape[1]):
        ins.plot((t[sel] - t[0]) * scale, u[sel, i], ".-", color=_colour(i), lw=0.9, ms=3)
    ins.plot((t[k] - t[0]) * scale, u[k, j], "x", color="k", ms=6, clip_on=False)
    ins.axhline(0.0, color="0.4", lw=0.6)
    ins.set_xlim(0, (t_end - t[0]) * scale)
    ins.set_title(
        f"first {(t_end - t[0]) * scale:.3g} {unit}, linear: t ({unit}), u (N m); dots: samples",
        fontsize="x-small",
        pad=2,
    )
    ins.tick_params(labelsize="x-small", pad=1)
    ins.grid(True, alpha=0.3)
    return ins


def _parameter_groups(res: Any) -> list[tuple[str, str]]:
    """(key, panel title) for each panel of :func:`parameters`: one per estimated vector, in
    the order kinematics, depth, dynamics. Vectors without parameters (a baseline's) get no
    panel, and a vector without true values (a chain's theta_d may have none) neither."""
    truth = getattr(res, "truth", {}) or {}
    titles = {
        "theta_k": r"kinematics $\hat\theta_k$",
        "theta_z": r"depth $\hat\theta_z$",
        "theta_d": r"dynamics $\hat\theta_d$",
    }
    groups = []
    for key, title in titles.items():
        n = _arr(res, key).shape[1]
        if n and np.asarray(truth.get(key, []), dtype=float).size == n:
            groups.append((key, f"{title}: {n} parameters"))
    return groups


def parameters(res: Any, fig: Figure | None = None, labelled: int = 10) -> Figure:
    """The adaptive estimates against time, relative to their true values (1 = exact): one
    panel per vector (kinematics theta_k, depth theta_z, dynamics theta_d), so that parameters
    of any unit and size share an axis.

    In each panel the ``labelled`` parameters that the adaptation moved most are coloured and
    named (from the result's parameter names, with their final ratio), the others thin grey
    with one legend entry; parameters whose true value is 0 cannot be normalised and are
    counted in the legend. The legend sits to the right of the panel. Estimates need not
    converge to the truth (no persistent excitation); only the image error is guaranteed to.
    """
    groups = _parameter_groups(res)
    fig = _new_figure(fig, (9.5, 2.3 * max(len(groups), 1) + 0.9))
    if not groups:
        ax = fig.subplots()
        ax.text(
            0.5, 0.5, "this controller has no estimates", ha="center", va="center", transform=ax.transAxes
        )
        fig.suptitle("Parameter estimates")
        return fig
    axes = fig.subplots(len(groups), 1, sharex=True, squeeze=False)[:, 0]
    t = _arr(res, "t")
    names = _names(res)
    truth = getattr(res, "truth", {}) or {}
    for ax, (key, title) in zip(axes, groups, strict=True):
        est = _arr(res, key)
        true = np.asarray(truth[key], dtype=float)
        labels = list(names.get(key, [])) or [f"{key}[{i}]" for i in range(est.shape[1])]
        _normalised_estimates(ax, t, est, true, labels, key, labelled)
        ax.set_title(title, fontsize="medium", loc="left")
        _finish_time_axis(ax, t)
    for ax in axes[:-1]:
        ax.set_xlabel("")
    fig.suptitle("Parameter estimates relative to their true values (1 = exact)")
    return fig


_GREEK = frozenset(
    "alpha beta gamma delta epsilon zeta eta theta iota kappa lambda mu nu xi pi rho sigma tau "
    "upsilon phi chi psi omega".split()
)


def _math_name(name: str) -> str:
    r"""A parameter name in mathtext: ``"I_t2 + m2 c2^2"`` -> ``$I_{t2} + m_{2}\,c_{2}^{2}$``,
    ``"alpha_x l2"`` -> ``$\alpha_{x}\,l_{2}$``. Names that are not products and sums of such
    symbols (a chain's ``joint2.mc_x + 0.5 joint3.m``: identifiers of the model) are returned
    as they are."""
    import re

    out: list[str] = []
    for tok in name.split():
        if tok in ("+", "-"):
            out.append(tok)
            continue
        if re.fullmatch(r"\d+(\.\d+)?", tok):
            out.append((r"\," if out and out[-1] not in ("+", "-") else "") + tok)
            continue
        body, _, power = tok.partition("^")
        if power and not power.isdigit():
            return name
        if "_" in body:
            base, sub = body.split("_", 1)
        else:
            m = re.fullmatch(r"([A-Za-z]+?)(\d+)", body)
            base, sub = (m.group(1), m.group(2)) if m else (body, "")
        if not re.fullmatch(r"[A-Za-z]+", base) or not re.fullmatch(r"[A-Za-z0-9]*", sub):
            return name
        sym = "\\" + base if base in _GREEK else base if len(base) == 1 else r"\mathrm{" + base + "}"
        sym += f"_{{{sub}}}" if sub else ""
        sym += f"^{{{power}}}" if power else ""
        out.append((r"\," if out and out[-1] not in ("+", "-") else "") + sym)
    return "$" + " ".join(out) + "$" if out else name


def _normalised_estimates(
    ax: Axes, t: np.ndarray, est: np.ndarray, truth: np.ndarray, names: list[str], what: str, labelled: int
) -> None:
    """est / truth for every parameter with a nonzero true value, names in mathtext
    (:func:`_math_name`).

    Curves that coincide over the run (to 1e-3 of the panel's range) share one colour and one
    legend entry naming them all; the curves that stay within +-0.1 of 0 (estimates that
    hardly left their initial 0) are drawn thin grey under one entry; of the other groups, the
    ``labelled`` that the adaptation moved most (relative to their true values) are coloured
    and named with their final ratio, the rest thin grey under one entry."""
    ok = np.abs(truth) > 1e-12 * max(float(np.abs(truth).max()) if truth.size else 0.0, 1e-300)
    idx = np.nonzero(ok)[0]
    skipped = int(truth.size - idx.size)
    notes = []
    if len(t) and idx.size:
        ratio = est[:, idx] / truth[idx]
        label_of = [_math_name(names[j]) if j < len(names) else f"{what}[{j}]" for j in idx.tolist()]
        finite = ratio[np.isfinite(ratio)]
        scale = max(float(np.ptp(finite)) if finite.size else 0.0, 1.0)
        near_zero = np.all(np.abs(ratio) < 0.1, axis=0)
        # groups of coinciding curves, in the order of how far the adaptation moved them
        dev = np.abs(ratio - ratio[:1]).max(axis=0)
        groups: list[list[int]] = []
        for k in np.argsort(-dev, kind="stable").tolist():
            if near_zero[k]:
                continue
            for g in groups:
                if np.allclose(ratio[:, k], ratio[:, g[0]], rtol=0.0, atol=1e-3 * scale, equal_nan=True):
                    g.append(k)
                    break
            else:
                groups.append([k])
        zeros = np.nonzero(near_zero)[0].tolist()
        others = [k for g in groups[labelled:] for k in g]
        for k in zeros + others:
            ax.plot(t, ratio[:, k], color="0.65", lw=0.6, zorder=1)
        if zeros:
            plain = ", ".join(names[int(idx[k])] if int(idx[k]) < len(names) else "" for k in zeros)
            listed = (
                ": " + ", ".join(label_of[k] for k in zeros) if len(zeros) <= 6 and len(plain) <= 80 else ""
            )
            ax.plot(
                [], [], color="0.65", lw=0.6, label=_wrapped(f"{len(zeros)} within ±0.1 of 0{listed}", 60)
            )
        if others:
            ax.plot([], [], color="0.65", lw=0.6, label=f"{len(others)} other {what}")
        for c, g in enumerate(groups[:labelled]):
            colour, ls = _colour(c), "-" if c < len(PALETTE) else "--"
            for k in g:
                ax.plot(t, ratio[:, k], color=colour, ls=ls, lw=1.3, zorder=3)
            joined = " = ".join(label_of[k] for k in g)
            ax.plot(
                [], [], color=colour, ls=ls, lw=1.3, label=_wrapped(f"{joined}  ({ratio[-1, g[0]]:.3g})", 60)
            )
        ax.axhline(1.0, color="k", ls="--", lw=0.9, zorder=2, label="true value (= 1)")
    if skipped:
        notes.append(f"{skipped} with true value 0 not drawn")
    ax.set_ylabel("estimate / true value (-)")
    if len(t) and idx.size and float(np.nanmax(np.abs(est[:, idx] / truth[idx]))) > 10:
        # parameters with tiny true values (a wrist's inertia) reach ratios of 1e3: linear near
        # 1, logarithmic beyond, so that the others stay readable
        from matplotlib.ticker import FuncFormatter

        ax.set_yscale("symlog", linthresh=2.0, linscale=1.5)
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
        ax.set_ylabel("estimate / true value (-)\nsymlog: linear within \u00b12")
    ax.grid(True, alpha=0.3)
    _legend(ax, notes, loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize="x-small", frameon=False)


def _v_and_its_decrease(ax1: Axes, ax2: Axes, t: np.ndarray, v: np.ndarray, relative: bool) -> None:
    """V(t) - V(0) on ``ax1`` (linear: the change of V at its own scale, not a fall towards 0
    from an axis cut just below V), V(0) in its title, with a note on the largest one-step
    increase (also relative to V(0) if ``relative``), and on ``ax2``, log scale, V(0) - V(t)
    (dissipated so far) and V(t) - V(t_end) (still to dissipate), non-positive values not
    drawn. Shared by (26) and (46)."""
    notes = []
    if len(v):
        ax1.plot(t, v - v[0], color=_colour(0), lw=1.4, label="$V(t) - V(0)$")
        ax1.axhline(0.0, color="0.4", lw=0.6)
        v0, dv = float(v[0]), float(v[-1] - v[0])
        rel = f" ({100 * dv / abs(v0):+.2g} %)" if v0 != 0 else ""
        ax1.set_title(
            f"change of $V$ since $t = 0$: $V(0)$ = {v0:.5g}, by the end {dv:+.4g}{rel}", fontsize="medium"
        )
    if len(v) > 1:
        worst = float(np.nanmax(np.diff(v)))
        if worst > 0:
            note = f"largest one-step increase: {worst:.2g}"
            if relative:
                note += f" ({worst / max(abs(float(v[0])), 1e-300):.1e} of $V(0)$)"
        else:
            note = "$V$ never increases from one step to the next"
        notes.append(note)
    ax1.set_ylabel("$V(t) - V(0)$ (arb. units)")
    ax1.ticklabel_format(axis="y", useOffset=False)
    _legend(ax1, notes, loc="upper right", fontsize="small")
    _finish_time_axis(ax1, t)
    ax1.set_xlabel("")
    if len(v):
        dissipated = v[0] - v
        remaining = v - v[-1]
        with np.errstate(invalid="ignore"):
            ax2.plot(
                t,
                np.where(dissipated > 0, dissipated, np.nan),
                color=_colour(2),
                lw=1.4,
                label="$V(0) - V(t)$: dissipated so far",
            )
            ax2.plot(
                t,
                np.where(remaining > 0, remaining, np.nan),
                color=_colour(1),
                lw=1.4,
                label="$V(t) - V(t_{end})$: still to dissipate",
            )
        if np.any(dissipated > 0) or np.any(remaining > 0):
            ax2.set_yscale("log")
    ax2.set_ylabel("decrease of $V$ (arb. units, log)")
    ax2.legend(loc="best", fontsize="small")
    _finish_time_axis(ax2, t)


def lyapunov(res: Any, fig: Figure | None = None) -> Figure:
    """The Lyapunov-like function V(t) of eq. (26) (the paper's run) or (46) (a chain run), and
    how it decreases.

    Top: V(t) - V(0) on a linear axis (V(0) in the title), with its largest one-step increase
    (for a chain run also relative to V(0)).
    Bottom, on a log axis: V(0) - V(t), what has been dissipated since t = 0, and V(t) -
    V(t_end), what is left to dissipate until the end of the run. V is dominated by the
    (constant-ish) parameter-error terms, so V itself on an axis cut just below it would make a
    fall of a few % look like a fall to zero.
    """
    fig = _new_figure(fig, (8.0, 6.4))
    t = _arr(res, "t")
    v = _v(res)
    paper = _is_paper(res)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    _v_and_its_decrease(ax1, ax2, t, v, relative=not paper)
    ax2.set_title("decrease of $V$ (non-positive values not drawn)", fontsize="medium")
    fig.suptitle(f"Lyapunov function ({26 if paper else 46})")
    return fig


def _judged_note(pred: Any, key: str, unit: str, scale: float = 1.0) -> str:
    """The legend note of a prediction panel: its start and end values (RMS over the run)."""
    a, b = pred.start[key], pred.end[key]
    if a is None or b is None:
        return "no rows"
    return f"RMS over the run,\nfirst / last estimates:\n{a * scale:.3g} / {b * scale:.3g} {unit}".rstrip()


def prediction(res: Any, fig: Figure | None = None) -> Figure:
    """What the estimates predict wrongly along the run (:meth:`avservo.SimResult.prediction`),
    in three panels against time: the dynamics error ``Y_d theta_d_hat - Y_d theta_d`` of every
    joint (N m; symlog when its initial peak dominates, as the torques), the depth error
    ``z_hat - z`` of every point (m), and the relative error of every point's image Jacobian
    ``Jhat_i / z_hat_i`` (%). Each panel's legend ends with its start and end values: the RMS
    over the run of the errors of the first and of the last row's estimates. A controller
    without estimates gets a figure that says so.
    """
    pred = res.prediction()
    fig = _new_figure(fig, (9.5, 7.8))
    if pred is None:
        ax = fig.subplots()
        ax.text(
            0.5, 0.5, "this controller has no estimates", ha="center", va="center", transform=ax.transAxes
        )
        fig.suptitle("Prediction errors of the estimates")
        return fig
    t = np.asarray(pred.t, dtype=float)
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    e = np.asarray(pred.dynamics_error, dtype=float)
    for j in range(e.shape[1]):
        ax1.plot(t, e[:, j], color=_colour(j), lw=1.0, label=f"joint {j + 1}")
    ax1.axhline(0.0, color="0.4", lw=0.6)
    _maybe_symlog(ax1, t, e, "N m", "dynamics error")
    ax1.set_title(
        r"dynamics: $Y_d \hat\theta_d - Y_d \theta_d$ (compensated minus needed)", fontsize="medium"
    )
    m = pred.depth_error.shape[1]
    for i in range(m):
        label = "depth" if m == 1 else _point_label(i)
        ax2.plot(t, pred.depth_error[:, i], color=_colour(i), lw=1.2, label=label)
        ax3.plot(t, 100.0 * pred.jacobian_error[:, i], color=_colour(i), lw=1.2,
                 label="image Jacobian" if m == 1 else _point_label(i))  # fmt: skip
    ax2.axhline(0.0, color="0.4", lw=0.6)
    ax2.set_ylabel("depth error (m)")
    ax2.set_title(r"depth: $\hat z_i - z_i$", fontsize="medium")
    ax3.set_ylabel("relative error (%)")
    ax3.set_ylim(bottom=0.0)
    ax3.set_title(
        r"image Jacobian: $|\hat J_i / \hat z_i - J_i / z_i|_F \;/\; |J_i / z_i|_F$", fontsize="medium"
    )
    judged = (
        _judged_note(pred, "dynamics_Nm", "N m"),
        _judged_note(pred, "depth_m", "m"),
        _judged_note(pred, "jacobian", "%", 100.0),
    )
    for ax, note in zip((ax1, ax2, ax3), judged, strict=True):
        _finish_time_axis(ax, t)
        _legend(ax, [note], loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize="small", frameon=False)
    for ax in (ax1, ax2):
        ax.set_xlabel("")
    fig.suptitle("Prediction errors of the estimates along the run")
    return fig


#: Names of the figures :func:`save_all` writes, and the functions drawing them: the same for
#: every result (the paper's run and a chain's).
FIGURES = {
    "fig2_image_path": image_path,
    "fig3_errors": errors,
    "depth": depth,
    "torques": torques,
    "parameters": parameters,
    "lyapunov": lyapunov,
    "prediction": prediction,
}


def save_all(res: Any, out_dir: str | os.PathLike[str], fmt: str = "png", dpi: int = 150) -> dict[str, Path]:
    """Draws every figure of :data:`FIGURES` for a :class:`avservo.SimResult` (any scenario,
    any number of points) and writes it to
    ``out_dir/<name>.<fmt>``.

    ``out_dir`` is created if needed; each figure is closed after it is written. Returns
    name -> path of the file written.
    """
    plt = _pyplot()
    fmt = fmt.lower().lstrip(".")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    for name, draw in FIGURES.items():
        fig = draw(res)
        try:
            supported = fig.canvas.get_supported_filetypes()
            if fmt not in supported:
                raise ValueError(
                    f"unsupported figure format {fmt!r}: expected one of {', '.join(sorted(supported))}"
                )
            path = out / f"{name}.{fmt}"
            fig.savefig(path, format=fmt, dpi=dpi)
            written[name] = path
        finally:
            plt.close(fig)
    return written


# ------------------------------------------------------------------------------------ sweeps

#: Label and unit of the summary columns of a sweep table.
_SUMMARY_LABELS = {
    "final_error_px": ("final image error", "px"),
    "peak_error_px": ("peak image error", "px"),
    "rms_error_px": ("RMS image error", "px"),
    "tail_peak_error_px": ("tail peak image error", "px"),
    "peak_torque_Nm": ("peak joint torque", "N m"),
    "t_diverged": ("time of divergence", "s"),
    "steps": ("steps run", "count"),
}

#: Units of the scenario fields a sweep varies, by the field's name.
_FIELD_UNITS = {
    "link_lengths": "m",
    "distance": "m",
    "camera_distance": "m",
    "height": "m",
    "alpha_x": "px",
    "alpha_y": "px",
    "masses": "kg",
    "com": "m",
    "link1_inertia": "kg m$^2$",
    "inertia_transverse": "kg m$^2$",
    "inertia_axial": "kg m$^2$",
    "armature": "kg m$^2$",
    "gravity_acceleration": "m/s$^2$",
    "q0": "rad",
    "qd0": "rad/s",
    "dt": "s",
    "duration": "s",
    "center": "px",
    "radius": "px",
    "omega": "rad/s",
    "phase": "rad",
}


def _table_columns(table: Any) -> dict[str, np.ndarray]:
    """The columns of a sweep table (a pandas DataFrame or a dict of arrays) as numpy arrays."""
    if hasattr(table, "columns") and hasattr(table, "to_numpy"):  # a DataFrame
        cols = {str(c): table[c].to_numpy() for c in table.columns}
    elif isinstance(table, Mapping):
        cols = {str(k): np.asarray(list(v) if k == "cause" else v) for k, v in table.items()}
    else:
        raise TypeError(
            f"expected a sweep table (a pandas DataFrame or a dict of arrays), got {type(table).__name__}"
        )
    lengths = {len(v) for v in cols.values()}
    if len(lengths) > 1:
        raise ValueError(f"the table's columns have different lengths: {sorted(lengths)}")
    return cols


def _n_rows(cols: dict[str, np.ndarray]) -> int:
    return len(next(iter(cols.values()))) if cols else 0


def _need(cols: dict[str, np.ndarray], name: str, what: str) -> np.ndarray:
    if name not in cols:
        raise ValueError(f"{what}: the table has no column {name!r} (columns: {', '.join(cols)})")
    return cols[name]


def _diverged(cols: dict[str, np.ndarray]) -> np.ndarray:
    return np.asarray(_need(cols, "diverged", "a sweep table"), dtype=bool)


def _converged(cols: dict[str, np.ndarray], threshold: float) -> np.ndarray:
    """The table's ``converged`` column, else: not diverged and the tail error below threshold."""
    if "converged" in cols:
        return np.asarray(cols["converged"], dtype=bool)
    tail = np.asarray(_need(cols, "tail_peak_error_px", "convergence"), dtype=float)
    with np.errstate(invalid="ignore"):
        return ~_diverged(cols) & (tail < threshold)


def _field_unit(path: str) -> str:
    name = path.removeprefix("grid:").split("[")[0].split(".")[-1]
    return _FIELD_UNITS.get(name, "")


def _element_columns(cols: dict[str, np.ndarray], path: str) -> list[str]:
    """The value columns a varied field path fills: ``path`` itself or ``path[0]``, ``path[1]``..."""
    if path in cols:
        return [path]
    return sorted((c for c in cols if c.startswith(path + "[") and c.endswith("]")), key=_index_of)


def _index_of(column: str) -> int:
    try:
        return int(column.rsplit("[", 1)[1][:-1])
    except (IndexError, ValueError):
        return -1


def _grid_key(cols: dict[str, np.ndarray], path: str) -> str | None:
    key = path if path.startswith("grid:") else f"grid:{path}"
    return key if key in cols else None


def _grid_mode(cols: dict[str, np.ndarray], path: str) -> str:
    """How the grid over ``path`` set its field: 'relative', 'offset' or 'value' (inferred from
    the grid coordinate and the values set; 'value' when it cannot tell)."""
    path = path.removeprefix("grid:")
    g = np.asarray(cols[f"grid:{path}"], dtype=float)
    elems = _element_columns(cols, path)
    if not elems:
        return "value"
    modes = []
    for c in elems:
        v = np.asarray(cols[c], dtype=float)
        if np.allclose(v, g, rtol=1e-12, atol=0):
            modes.append("value")
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            nom = v / (1.0 + g)
        if np.all(np.isfinite(nom)) and np.ptp(nom) <= 1e-9 * max(np.abs(nom).max(), 1e-300):
            modes.append("relative")
        elif np.ptp(v - g) <= 1e-9 * max(np.abs(v).max(), 1e-300):
            modes.append("offset")
        else:
            modes.append("value")
    return modes[0] if len(set(modes)) == 1 else "value"


def _grid_axis(cols: dict[str, np.ndarray], path: str) -> tuple[np.ndarray, list[str], str]:
    """(sorted grid values, tick labels, axis label) of the grid over ``path``."""
    path = path.removeprefix("grid:")
    values = np.unique(np.asarray(cols[f"grid:{path}"], dtype=float))
    mode = _grid_mode(cols, path)
    unit = _field_unit(path)
    if mode == "relative":
        return values, [f"{100 * v:+.4g} %" for v in values], f"relative error of {path} (%)"
    if mode == "offset":
        return values, [f"{v:+.4g}" for v in values], f"offset of {path} from nominal ({unit or 'units'})"
    return values, [f"{v:.4g}" for v in values], f"{path} ({unit or 'as set'})"


def _wilson(k: np.ndarray, n: np.ndarray, z: float = 1.96) -> tuple[np.ndarray, np.ndarray]:
    """The Wilson score interval (lower, upper) of a binomial proportion k / n (95 % for z = 1.96)."""
    k = np.asarray(k, dtype=float)
    n = np.asarray(n, dtype=float)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # the interval holds p (at k = 0 or k = n one end is p itself, up to rounding)
    return np.minimum(np.clip(centre - half, 0.0, 1.0), p), np.maximum(np.clip(centre + half, 0.0, 1.0), p)


def _nominal_of(path: str, base: Any, nominal: Any) -> tuple[np.ndarray, str]:
    """The nominal value(s) of a field path, and where they came from."""
    if nominal is not None:
        return np.atleast_1d(np.asarray(nominal, dtype=float)), "given"
    from .config.scenario import paper_scenario
    from .run.sweep import _nominal

    src = "base" if base is not None else "paper_scenario()"
    return np.atleast_1d(_nominal(base if base is not None else paper_scenario(), path)), src


def sweep_errors(
    table: Any,
    column: str = "tail_peak_error_px",
    *,
    bins: int = 30,
    threshold: float | None = 1.0,
    ax: Axes | None = None,
) -> Figure:
    """The distribution of an error over the runs of a sweep: a histogram on a log x axis.

    ``column`` is a summary column of the table (default: the peak image error in the tail of
    the run, the one ``converged`` is decided on). Runs that diverged have no tail and are not
    in the histogram: the legend and the title count them. ``threshold`` (px; the sweep's
    ``converged_px``, default 1) is drawn as a dashed line when the column is in px.
    """
    cols = _table_columns(table)
    n = _n_rows(cols)
    values = np.asarray(_need(cols, column, "sweep_errors"), dtype=float)
    div = _diverged(cols)
    label, unit = _SUMMARY_LABELS.get(column, (column, ""))
    fig, ax = _new_axes(ax, (8.0, 4.8))
    ok = values[~div & np.isfinite(values)]
    positive = ok[ok > 0]
    n_zero = int(ok.size - positive.size)
    if positive.size:
        lo, hi = float(positive.min()), float(positive.max())
        if hi <= lo * 1.0001:
            lo, hi = lo / 1.5, hi * 1.5
        pad = (math.log10(hi) - math.log10(lo)) * 0.02
        edges = np.logspace(math.log10(lo) - pad, math.log10(hi) + pad, max(int(bins), 1) + 1)
        med, p90 = np.percentile(ok, [50, 90])
        ax.hist(
            positive,
            bins=edges,
            color=_colour(0),
            edgecolor="white",
            lw=0.6,
            label=f"{ok.size} completed runs: median {med:.3g} {unit}, 90th percentile {p90:.3g} {unit}",
        )
        ax.set_xscale("log")
    else:
        ax.text(
            0.5,
            0.5,
            f"no completed run to show ({int(div.sum())} of {n} diverged)",
            transform=ax.transAxes,
            ha="center",
            va="center",
        )
    notes = [f"{n_zero} runs with {column} = 0 (not on the log axis)"] if n_zero else []
    if threshold is not None and unit == "px" and positive.size:
        below = int(np.sum(ok < threshold))
        ax.axvline(
            threshold,
            color=_colour(3),
            ls="--",
            lw=1.2,
            label=f"threshold {threshold:g} px: {below} runs below ({100 * below / max(n, 1):.1f} % of all)",
        )
    from matplotlib.patches import Patch

    t_div = np.asarray(cols.get("t_diverged", np.full(n, np.nan)), dtype=float)[div]
    t_div = t_div[np.isfinite(t_div)]
    when = f"; median time of divergence {np.median(t_div):.3g} s" if t_div.size else ""
    _legend(
        ax,
        notes,
        handles=[
            *ax.get_legend_handles_labels()[0],
            Patch(
                facecolor="0.85",
                edgecolor="0.5",
                hatch="//",
                label=f"{int(div.sum())} diverged runs ({100 * div.sum() / max(n, 1):.1f} %), "
                f"not in the histogram{when}",
            ),
        ],
        loc="upper center",
        bbox_to_anchor=(0.5, -0.16),
        fontsize="small",
        frameon=False,
    )
    if positive.size:
        from matplotlib.ticker import FuncFormatter, LogLocator

        ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0) if hi / lo < 1e3 else (1.0,)))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
        ax.xaxis.set_minor_formatter(FuncFormatter(lambda v, _pos: ""))
    if column == "tail_peak_error_px":
        label_x = f"{label}: largest $|x - x_d|$ from tail_from on ({unit}"
    else:
        label_x = f"{label} ({unit}"
    ax.set_xlabel(label_x + (", log scale)" if positive.size else ")"))
    ax.set_ylabel("runs (count)")
    ax.grid(True, which="major", alpha=0.3)
    ax.set_title(f"Distribution of the {label} over {n} runs ({int(div.sum())} diverged)")
    return fig


def sweep_convergence(
    table: Any,
    by: str | list[str] | tuple[str, ...],
    *,
    base: Any = None,
    nominal: Any = None,
    bins: int = 6,
    binning: str = "quantile",
    threshold: float = 1.0,
    ax: Axes | None = None,
) -> Figure:
    """The convergence rate (fraction of runs converged) against the size of the uncertainty.

    ``by`` names a varied field (``"camera.distance"``, ``"robot.link_lengths"``, ...) or a list
    of them. When the table has the grid coordinate ``grid:<by>`` (a :class:`avservo.Grid`), one
    point per grid value. Otherwise the runs are put into ``bins`` bins of the size of the
    error (``binning="quantile"``, the default: about as many runs in each bin; ``"width"``:
    bins of equal width): the largest |relative deviation| from the nominal value over the field's elements
    (and over the fields, for a list), in %; a field whose nominal is 0 uses the absolute
    deviation. The nominal comes from ``nominal`` (a value, or a vector for a vector field; a
    dict {path: value} for a list of fields), else
    from the ``base`` scenario of the sweep, else from :func:`avservo.paper_scenario`; the axis
    label states it.

    Both the converged and the diverged fraction are drawn, with 95 % Wilson score intervals of
    the binomial proportion as error bars; each point is labelled with its number of runs (or the
    legend says it, when all points have as many).
    ``converged`` is the table's column (else: not diverged and the tail error < ``threshold``).
    """
    cols = _table_columns(table)
    paths = [by] if isinstance(by, str) else list(by)
    if not paths:
        raise ValueError("sweep_convergence: 'by' names no field")
    conv = _converged(cols, threshold)
    div = _diverged(cols)
    fig, ax = _new_axes(ax, (8.0, 4.8))
    gkey = _grid_key(cols, paths[0]) if len(paths) == 1 else None
    xerr = None
    if gkey is not None:
        values, ticks, xlabel = _grid_axis(cols, gkey)
        g = np.asarray(cols[gkey], dtype=float)
        groups = [g == v for v in values]
        scale = 100.0 if _grid_mode(cols, gkey) == "relative" else 1.0
        x = values * scale
    else:
        size = np.zeros(_n_rows(cols))
        parts, relative = [], True
        for path in paths:
            elems = _element_columns(cols, path)
            if not elems:
                raise ValueError(
                    f"sweep_convergence: the table has no column for {path!r} "
                    f"(varied columns: {', '.join(c for c in cols if '.' in c or '[' in c)})"
                )
            given = (
                nominal.get(path) if isinstance(nominal, Mapping) else nominal if len(paths) == 1 else None
            )
            nom, src = _nominal_of(path, base, given)
            if nom.size == 1 and len(elems) > 1:
                nom = np.full(len(elems), nom[0])
            if nom.size != len(elems):
                raise ValueError(
                    f"sweep_convergence: {path!r} has {len(elems)} columns but {nom.size} nominals"
                )
            v = np.column_stack([np.asarray(cols[c], dtype=float) for c in elems])
            if np.any(nom == 0):
                relative = False
                dev = np.abs(v - nom).max(axis=1)
            else:
                dev = 100.0 * np.abs(v / nom - 1.0).max(axis=1)
            size = np.maximum(size, dev)
            nom_s = (
                f"{nom[0]:.4g}" if np.all(nom == nom[0]) else "[" + ", ".join(f"{x:.4g}" for x in nom) + "]"
            )
            parts.append(f"{path} = {nom_s}")
        unit = "%" if relative else (_field_unit(paths[0]) or "units")
        what = "|relative error|" if relative else "|deviation from nominal|"
        largest = (
            "largest " if len(paths) > 1 or any(len(_element_columns(cols, p)) > 1 for p in paths) else ""
        )
        xlabel = f"{largest}{what} of {', '.join(paths)} ({unit})\nnominal ({src}): {'; '.join(parts)}"
        nb = max(int(bins), 1)
        if binning == "quantile":  # about as many runs in every bin
            edges = np.unique(np.quantile(size, np.linspace(0.0, 1.0, nb + 1))) if size.size else np.zeros(1)
        elif binning == "width":
            hi = float(size.max()) if size.size else 1.0
            edges = np.linspace(0.0, hi if hi > 0 else 1.0, nb + 1)
        else:
            raise ValueError(f"sweep_convergence: binning must be 'quantile' or 'width', got {binning!r}")
        if len(edges) < 2:
            edges = np.array([edges[0], edges[0] + 1.0]) if edges.size else np.array([0.0, 1.0])
        idx = np.clip(np.digitize(size, edges[1:-1]), 0, len(edges) - 2)
        keep = [i for i in range(len(edges) - 1) if np.any(idx == i)]
        groups = [idx == i for i in keep]
        x = np.array([(edges[i] + edges[i + 1]) / 2 for i in keep])
        xerr = np.array([(edges[i + 1] - edges[i]) / 2 for i in keep])
        ticks = None
    n = np.array([int(m.sum()) for m in groups])
    k_conv = np.array([int(conv[m].sum()) for m in groups])
    k_div = np.array([int(div[m].sum()) for m in groups])
    conv_label = "converged" + ("" if "converged" in cols else f" (tail error < {threshold:g} px)")
    for k, color, marker, ls, lab, bar in (
        (k_conv, _colour(0), "o", "-", conv_label, xerr),
        (k_div, _colour(3), "s", "--", "diverged", None),
    ):
        lo, hi = _wilson(k, n)
        p = k / n
        ax.errorbar(
            x,
            100 * p,
            yerr=100 * np.vstack([p - lo, hi - p]),
            xerr=bar,
            color=color,
            marker=marker,
            ls=ls,
            lw=1.4,
            ms=6,
            capsize=3,
            label=f"{lab}: {int(k.sum())} of {int(n.sum())} runs",
        )
    from matplotlib.transforms import blended_transform_factory

    notes = []
    if len(set(n.tolist())) == 1:  # equal counts (quantile bins, grids): said once
        notes.append(f"{n[0]} runs per point")
        n_note = ""
    else:
        tr = blended_transform_factory(ax.transData, ax.transAxes)
        for xi, ni in zip(x, n, strict=True):
            ax.text(
                xi, 1.01, f"n={ni}", transform=tr, ha="center", va="bottom", fontsize="x-small", color="0.3"
            )
        n_note = "; n: runs per point"
    notes.append("vertical bars: 95 % Wilson interval (binomial)")
    if xerr is not None:
        notes.append("horizontal bars: extent of the bin")
    if ticks is not None:
        ax.set_xticks(x, ticks)
    ax.set_ylim(-4, 104)
    ax.set_ylabel("runs (%)")
    ax.set_xlabel(xlabel)
    ax.grid(True, alpha=0.3)
    _legend(
        ax, notes, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncols=2, fontsize="small", frameon=False
    )
    ax.set_title(
        f"Convergence rate against the size of the uncertainty ({int(n.sum())} runs{n_note})",
        pad=14 if n_note else 6,
    )
    return fig


_AGGS = {
    "mean": np.nanmean,
    "median": np.nanmedian,
    "min": np.nanmin,
    "max": np.nanmax,
    "sum": np.nansum,
    "std": np.nanstd,
}


def sweep_heatmap(
    table: Any,
    x: str,
    y: str,
    value: str = "converged",
    agg: Any = "mean",
    *,
    threshold: float = 1.0,
    annotate: bool = True,
    cmap: Any = None,
    ax: Axes | None = None,
) -> Figure:
    """A heat map of ``value`` over a 2-parameter grid (the ``grid:<x>`` and ``grid:<y>`` columns
    of a sweep with two :class:`avservo.Grid` entries).

    Each cell aggregates the runs at that grid point with ``agg`` ("mean", "median", "min",
    "max", "sum", "std", "count" or a function of a 1-D array). The aggregates are NaN-aware and
    an image error (a ``*_px`` column) of a run that diverged counts as missing, so the median
    error of a cell is over the runs that completed. The default, the mean of ``converged``, is
    the convergence rate, drawn in %. Cells are annotated with their value (and
    k/n for a rate); a cell with no value is grey. Relative grids are labelled in %.
    """
    cols = _table_columns(table)
    keys = []
    for path in (x, y):
        key = _grid_key(cols, path)
        if key is None:
            raise ValueError(
                f"sweep_heatmap needs a grid over {path!r} (vary={{{path!r}: avservo.Grid([...])}}): "
                f"the table has no column 'grid:{path.removeprefix('grid:')}'"
            )
        keys.append(key)
    if value == "converged":
        vals = _converged(cols, threshold).astype(float)
    else:
        vals = np.asarray(_need(cols, value, "sweep_heatmap"), dtype=float)
        if value.endswith("_px"):  # an image error of a run that diverged is not an outcome
            vals = np.where(_diverged(cols), np.nan, vals)
    is_rate = value in ("converged", "diverged") and agg == "mean"
    if callable(agg):
        fn, agg_name = agg, getattr(agg, "__name__", "aggregate")
    elif agg == "count":
        fn, agg_name = (lambda a: float(len(a))), "count"
    elif agg in _AGGS:
        fn, agg_name = _AGGS[agg], agg
    else:
        raise ValueError(
            f"sweep_heatmap: agg must be one of {sorted([*_AGGS, 'count'])} or a function, got {agg!r}"
        )
    xs, xticks, xlabel = _grid_axis(cols, keys[0])
    ys, yticks, ylabel = _grid_axis(cols, keys[1])
    gx = np.asarray(cols[keys[0]], dtype=float)
    gy = np.asarray(cols[keys[1]], dtype=float)
    grid = np.full((len(ys), len(xs)), np.nan)
    count = np.zeros((len(ys), len(xs)), dtype=int)
    hits = np.zeros((len(ys), len(xs)), dtype=int)
    n_div = np.zeros((len(ys), len(xs)), dtype=int)
    div = _diverged(cols)
    for j, yv in enumerate(ys):
        for i, xv in enumerate(xs):
            m = (gx == xv) & (gy == yv)
            count[j, i] = int(m.sum())
            cell = vals[m]
            if value in ("converged", "diverged"):
                hits[j, i] = int(np.nansum(cell))
            n_div[j, i] = int(div[m].sum())
            if cell.size and (agg == "count" or np.any(np.isfinite(cell))):
                with np.errstate(all="ignore"):
                    grid[j, i] = float(fn(cell))

    import matplotlib as mpl
    from matplotlib.colors import LogNorm, Normalize

    label, unit = _SUMMARY_LABELS.get(value, (value, ""))
    if is_rate:
        shown = 100 * grid
        norm = Normalize(0, 100)
        # cividis: a sequential map that reads the same to colour-blind readers (no red-green)
        cmap = cmap or ("cividis" if value == "converged" else "cividis_r")
        cbar_label = f"{'converged' if value == 'converged' else 'diverged'} runs (%)"
        if value == "converged":
            cbar_label += (
                f"\n(not diverged, tail error < {threshold:g} px)" if "converged" not in cols else ""
            )
    else:
        shown = grid
        finite = shown[np.isfinite(shown)]
        pos = finite[finite > 0]
        if pos.size and finite.size == pos.size and pos.max() > 20 * pos.min():
            norm = LogNorm(pos.min(), pos.max())
        else:
            norm = Normalize(*(finite.min(), finite.max()) if finite.size else (0, 1))
        cmap = cmap or "viridis"
        u = unit if unit and agg_name != "count" else ("runs" if agg_name == "count" else "as set")
        cbar_label = f"{agg_name} of the {label}\n({u}{', log scale' if isinstance(norm, LogNorm) else ''})"
    cm = (mpl.colormaps[cmap] if isinstance(cmap, str) else cmap).with_extremes(bad="0.85")
    fig, ax = _new_axes(ax, (1.0 + 0.85 * len(xs) + 2.2, 1.4 + 0.6 * len(ys) + 1.2))
    im = ax.imshow(np.ma.masked_invalid(shown), origin="lower", aspect="auto", cmap=cm, norm=norm)
    cbar = fig.colorbar(im, ax=ax)
    cbar.set_label(cbar_label)
    if isinstance(norm, LogNorm):
        from matplotlib.ticker import FuncFormatter, LogLocator

        cbar.ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        cbar.ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
        cbar.ax.yaxis.set_minor_formatter(FuncFormatter(lambda v, _pos: ""))
    ax.set_xticks(range(len(xs)), xticks, rotation=45 if len(xs) > 6 else 0)
    ax.set_yticks(range(len(ys)), yticks)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if annotate:
        for j in range(len(ys)):
            for i in range(len(xs)):
                v = shown[j, i]
                if not np.isfinite(v):
                    if count[j, i] == 0:
                        text = "no runs"
                    elif n_div[j, i] == count[j, i]:
                        text = "all\ndiverged"
                    else:
                        text = "—"
                    color = "0.3"
                else:
                    text = f"{v:.0f} %" if is_rate else f"{v:.3g}"
                    if is_rate:
                        text += f"\n{hits[j, i]}/{count[j, i]}"
                    elif n_div[j, i]:
                        text += f"\n{n_div[j, i]} div."
                    r, g, b, _ = cm(norm(v))
                    color = "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.55 else "white"
                ax.text(i, j, text, ha="center", va="center", fontsize="x-small", color=color)
    per = np.unique(count)
    per_s = f"{per[0]} per cell" if per.size == 1 else f"{per.min()}-{per.max()} per cell"
    what = (
        f"{'Convergence' if value == 'converged' else 'Divergence'} rate"
        if is_rate
        else f"{agg_name.capitalize()} of the {label} ({unit or 'as set'})"
    )
    x_name, y_name = (k.removeprefix("grid:") for k in keys)
    note = "" if is_rate or not n_div.any() else "\ndiv.: runs that diverged, left out of the cell"
    ax.set_title(f"{what}\nover the grid {x_name} x {y_name}\n({len(vals)} runs, {per_s}){note}")
    return fig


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


# ------------------------------------------------------- former names of the chain figures
#
# The figures of a chain run used to be separate functions; they are the figures above, which
# take every result. The old names stay as aliases.

plot_chain_image = image_path
plot_chain_errors = image_errors
plot_chain_lyapunov = lyapunov
plot_chain_depth = depth
plot_chain_estimates = parameters
plot_chain_torques = torques

#: The figures of a chain run: the same as :data:`FIGURES` (kept for the old name).
CHAIN_FIGURES = FIGURES


def chain_figures(
    result: Any, out_dir: str | os.PathLike[str], fmt: str = "png", dpi: int = 150
) -> list[Path]:
    """:func:`save_all`, returning the list of paths written (kept for the old name)."""
    return list(save_all(result, out_dir, fmt=fmt, dpi=dpi).values())


__all__ += [
    "CHAIN_FIGURES",
    "chain_figures",
    "image_errors",
    "plot_chain_depth",
    "plot_chain_errors",
    "plot_chain_estimates",
    "plot_chain_image",
    "plot_chain_lyapunov",
    "plot_chain_torques",
]

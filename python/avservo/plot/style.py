"""The common machinery of the figures: matplotlib's pyplot (imported on first use, ``Agg`` on a
headless machine), the colour-blind-safe :data:`PALETTE`, new axes and figures, legends, and the
time axes (a symlog axis for a quantity whose peak dwarfs its steady values, a zoomed inset).
"""

from __future__ import annotations

import math
import os
import sys
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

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


def _point_label(i: int) -> str:
    return f"point {i}"

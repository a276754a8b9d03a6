"""The tracking figures of one run (any scenario, m points): the image path (the paper's Fig. 2),
the image position and velocity errors (Fig. 3), the image error of every point, the depths and
the joint torques (on a symlog axis when their initial peak dwarfs their steady values, with a
linear inset of the transient).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .style import (
    _arr,
    _colour,
    _finish_time_axis,
    _maybe_symlog,
    _new_axes,
    _new_figure,
    _nice_ceil,
    _point_label,
    _steady_scale,
    _wrapped,
    _zoom_inset,
)

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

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

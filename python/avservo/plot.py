"""Figures of a simulation run (matplotlib).

Every function takes a :class:`avservo.SimResult` and returns the matplotlib ``Figure`` it drew
on; ``ax=`` draws into an existing axes, ``fig=`` into an existing figure (cleared first),
instead of a new pyplot figure.

- :func:`image_path`: the paper's Fig. 2, desired vs. actual path in the image plane.
- :func:`errors`: the paper's Fig. 3, image position and velocity errors against time.
- :func:`depth`: true and estimated depth of the feature point.
- :func:`torques`: joint torques.
- :func:`parameters`: the adaptive estimates with their true values.
- :func:`lyapunov`: the Lyapunov-like function (26).
- :func:`save_all`: all of the above, written to a directory.

matplotlib is an optional dependency (``pip install avservo[plot]``). It is imported on the
first call of a function of this module, never by ``import avservo``; on a headless Linux
machine with no backend chosen (no ``MPLBACKEND``, no ``matplotlib.use``) the non-interactive
``Agg`` backend is selected.

Signals spanning several decades (the torques, the velocity and position errors: peaks at t = 0
are orders of magnitude above their steady values) are drawn on a *symlog* axis: linear within
+-T (shaded), logarithmic beyond, where T is the largest magnitude over the second half of the
run (at least 1e-4 of the peak) rounded up to 1, 2 or 5 x 10^k; this happens only when the peak
exceeds that magnitude 20-fold. The axis label states T.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "FIGURES",
    "depth",
    "errors",
    "image_path",
    "lyapunov",
    "parameters",
    "save_all",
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


def _finish_time_axis(ax: Axes, t: np.ndarray) -> None:
    ax.set_xlabel("time t (s)")
    if len(t):
        ax.set_xlim(float(t[0]), float(t[-1]))
    ax.grid(True, alpha=0.3)


# ----------------------------------------------------------------------------------- figures


def image_path(res: Any, ax: Axes | None = None) -> Figure:
    """The paper's Fig. 2: desired vs. actual path of the feature point in the image (px).

    The image v axis points down, as in a camera image; both axes have the same scale.
    """
    fig, ax = _new_axes(ax, (6.4, 6.0))
    x = _arr(res, "x")
    xd = _arr(res, "x_d")
    t = _arr(res, "t")
    # Desired: a wide light band (dashes would fill in where the path repeats); actual on top.
    ax.plot(
        xd[:, 0],
        xd[:, 1],
        "-",
        color="C0",
        lw=4.0,
        alpha=0.4,
        solid_capstyle="round",
        label="desired $x_d(t)$ (arrows: direction)",
    )
    ax.plot(x[:, 0], x[:, 1], "-", color="C3", lw=1.0, label="actual $x(t)$")
    ax.plot(
        xd[0, 0],
        xd[0, 1],
        "s",
        color="C0",
        ms=7,
        mfc="none",
        mew=1.6,
        label=f"desired start $x_d(0)$ = ({xd[0, 0]:.1f}, {xd[0, 1]:.1f})",
    )
    ax.plot(
        x[0, 0],
        x[0, 1],
        "o",
        color="C3",
        ms=7,
        mfc="none",
        mew=1.6,
        label=f"actual start $x(0)$ = ({x[0, 0]:.1f}, {x[0, 1]:.1f})",
    )
    # Direction of travel: an arrowhead on the desired path, a quarter of its first second on.
    if len(t) > 2:
        for frac in (0.15, 0.65):
            k = int(np.searchsorted(t, t[0] + frac * min(1.0, t[-1] - t[0])))
            k = min(max(k, 1), len(t) - 1)
            ax.annotate(
                "",
                xy=(xd[k, 0], xd[k, 1]),
                xytext=(xd[k - 1, 0], xd[k - 1, 1]),
                arrowprops={
                    "arrowstyle": "-|>",
                    "color": "navy",
                    "lw": 0,
                    "mutation_scale": 16,
                    "shrinkA": 0,
                    "shrinkB": 0,
                },
            )
    ax.set_aspect("equal", adjustable="datalim")
    ax.invert_yaxis()
    ax.set_xlabel("image coordinate u (px)")
    ax.set_ylabel("image coordinate v (px, pointing down)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncols=2, fontsize="small", frameon=False)
    ax.set_title(
        f"Desired vs. actual path (t = {t[0]:g} to {t[-1]:g} s)" if len(t) else "Desired vs. actual path"
    )
    return fig


def errors(res: Any, fig: Figure | None = None) -> Figure:
    """The paper's Fig. 3: position errors x - x_d (px) and velocity errors xdot - xd_d (px/s).

    The velocity error is largest at the start; when its peak is more than 20x its late
    magnitude the axis is symlog (linear within a stated band) so the convergence stays visible.
    The position axis is symlog the same way.
    """
    fig = _new_figure(fig, (8.0, 6.4))
    t = _arr(res, "t")
    e = _arr(res, "x") - _arr(res, "x_d")
    ev = _arr(res, "xdot") - _arr(res, "xd_d")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for ax, err, sym, unit, what in (
        (ax1, e, "", "px", "position error"),
        (ax2, ev, r"\dot", "px/s", "velocity error"),
    ):
        if sym:
            labels = (r"$\dot u - \dot u_d$", r"$\dot v - \dot v_d$")
        else:
            labels = ("$u - u_d$", "$v - v_d$")
        ax.plot(t, err[:, 0], color="C0", lw=1.0, label=labels[0])
        ax.plot(t, err[:, 1], color="C1", lw=1.0, label=labels[1])
        ax.axhline(0.0, color="0.4", lw=0.6)
        _maybe_symlog(ax, t, err, unit, what)
        ax.legend(loc="upper right", fontsize="small")
        _finish_time_axis(ax, t)
    ax1.set_xlabel("")
    ax1.set_title("image position error $x - x_d$", fontsize="medium")
    ax2.set_title(r"image velocity error $\dot x - \dot x_d$", fontsize="medium")
    fig.suptitle("Position and velocity errors")
    return fig


def depth(res: Any, ax: Axes | None = None) -> Figure:
    """True depth z and estimated depth z_hat = Y_z(q) theta_z_hat (m) against time."""
    fig, ax = _new_axes(ax, (8.0, 4.2))
    t = _arr(res, "t")
    ax.plot(t, _arr(res, "z"), "-", color="C0", lw=1.4, label="true depth $z$")
    ax.plot(t, _arr(res, "z_hat"), "--", color="C3", lw=1.4, label=r"estimated depth $\hat z$")
    ax.set_ylabel("depth of the feature point (m)")
    _finish_time_axis(ax, t)
    ax.legend(loc="best", fontsize="small")
    ax.set_title("True and estimated depth")
    return fig


def torques(res: Any, ax: Axes | None = None) -> Figure:
    """Joint torques u_1..u_3 (N m) against time, symlog when the initial peak dominates."""
    fig, ax = _new_axes(ax, (8.0, 4.6))
    t = _arr(res, "t")
    u = _arr(res, "u")
    for i in range(u.shape[1]):
        ax.plot(t, u[:, i], color=f"C{i}", lw=1.0, label=f"$u_{i + 1}$")
    ax.axhline(0.0, color="0.4", lw=0.6)
    thr = _maybe_symlog(ax, t, u, "N m", "joint torque")
    if u.size:
        k, j = np.unravel_index(int(np.nanargmax(np.abs(u))), u.shape)
        ax.plot(
            t[k],
            u[k, j],
            "x",
            color="k",
            ms=7,
            clip_on=False,
            label=f"peak $|u_{j + 1}|$ = {abs(u[k, j]):.4g} N m at t = {t[k]:.3g} s",
        )
    _finish_time_axis(ax, t)
    ax.legend(loc="upper right", fontsize="small")
    if thr is not None and len(t) > 2:
        _torque_inset(ax, t, u, thr)
    ax.set_title("Joint torques")
    return fig


def _torque_inset(ax: Axes, t: np.ndarray, u: np.ndarray, thr: float) -> None:
    """Inset, linear y: the initial transient, until 5x the time |u| first falls within +-thr."""
    a = np.nanmax(np.abs(u), axis=1)
    below = np.nonzero(a <= thr)[0]
    k_cross = int(below[0]) if below.size else len(t) - 1
    span = t[-1] - t[0]
    t_end = t[0] + min(max(5 * (t[k_cross] - t[0]), 20 * (t[1] - t[0])), 0.25 * span)
    sel = t <= t_end
    scale, unit = (1e3, "ms") if t_end - t[0] < 1.0 else (1.0, "s")
    ins = ax.inset_axes((0.1, 0.6, 0.42, 0.33))
    for i in range(u.shape[1]):
        ins.plot((t[sel] - t[0]) * scale, u[sel, i], ".-", color=f"C{i}", lw=0.9, ms=3)
    ins.axhline(0.0, color="0.4", lw=0.6)
    ins.set_xlim(0, (t_end - t[0]) * scale)
    ins.set_title(f"first {(t_end - t[0]) * scale:.3g} {unit}, linear (dots: samples)", fontsize="x-small")
    ins.set_xlabel(f"t ({unit})", fontsize="x-small", labelpad=1)
    ins.set_ylabel("u (N m)", fontsize="x-small", labelpad=1)
    ins.tick_params(labelsize="x-small")
    ins.grid(True, alpha=0.3)


def _parameter_groups(res: Any) -> list[tuple[str, str, list[int], str]]:
    """(key, panel title, indices, y label) for each panel of :func:`parameters`.

    Parameters of one vector are split by unit when the vector has the spec's layout
    (theta_k: 4 x alpha l in px m then 2 lengths in m; theta_d: 8 inertias in kg m^2 and the
    two gravity moments 7, 8 in kg m); otherwise one panel per vector.
    """
    groups: list[tuple[str, str, list[int], str]] = []
    n_k = _arr(res, "theta_k").shape[1]
    if n_k == 6:
        groups += [
            ("theta_k", r"kinematics $\hat\theta_k$: scale x length", [0, 1, 2, 3], "px m"),
            ("theta_k", r"kinematics $\hat\theta_k$: lengths", [4, 5], "m"),
        ]
    else:
        groups.append(("theta_k", r"kinematics $\hat\theta_k$", list(range(n_k)), "mixed units"))
    n_z = _arr(res, "theta_z").shape[1]
    groups.append(("theta_z", r"depth $\hat\theta_z$", list(range(n_z)), "m"))
    n_d = _arr(res, "theta_d").shape[1]
    if n_d == 10:
        groups += [
            ("theta_d", r"dynamics $\hat\theta_d$: inertias", [0, 1, 2, 3, 4, 5, 8, 9], "kg m$^2$"),
            ("theta_d", r"dynamics $\hat\theta_d$: mass moments (gravity)", [6, 7], "kg m"),
        ]
    else:
        groups.append(("theta_d", r"dynamics $\hat\theta_d$", list(range(n_d)), "mixed units"))
    return groups


def parameters(res: Any, fig: Figure | None = None) -> Figure:
    """The adaptive estimates against time, one panel per vector and unit, truth dashed.

    Each estimate (solid) has its true value as a dashed line of the same colour; labels come
    from ``res.parameter_names``. Estimates need not converge to the truth (no persistent
    excitation); only the image error is guaranteed to converge.
    """
    groups = _parameter_groups(res)
    fig = _new_figure(fig, (9.5, 2.35 * len(groups) + 0.8))
    axes = fig.subplots(len(groups), 1, sharex=True, squeeze=False)[:, 0]
    t = _arr(res, "t")
    names = getattr(res, "parameter_names", {}) or {}
    truth = getattr(res, "truth", {}) or {}
    from matplotlib.lines import Line2D

    for ax, (key, title, idx, unit) in zip(axes, groups, strict=True):
        est = _arr(res, key)
        true = np.asarray(truth[key], dtype=float) if key in truth else None
        labels = list(names.get(key, [])) or [f"{key}[{i}]" for i in range(est.shape[1])]
        for c, i in enumerate(idx):
            color = f"C{c % 10}"
            change = float(est[-1, i] - est[0, i]) if len(est) else 0.0
            ax.plot(
                t, est[:, i], "-", color=color, lw=1.3, label=f"{i + 1}: {labels[i]}  (change {change:+.3g})"
            )
            if true is not None:
                ax.axhline(float(true[i]), color=color, ls="--", lw=1.0)
        handles, _ = ax.get_legend_handles_labels()
        if true is not None:
            handles.append(Line2D([], [], color="0.3", ls="--", lw=1.0, label="true value (dashed)"))
        ax.legend(
            handles=handles, loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize="x-small", frameon=False
        )
        ax.set_title(title, fontsize="medium", loc="left")
        ax.set_ylabel(f"estimate ({unit})")
        _finish_time_axis(ax, t)
    for ax in axes[:-1]:
        ax.set_xlabel("")
    fig.suptitle("Parameter estimates (solid) and true values (dashed); legend: change over the run")
    return fig


def lyapunov(res: Any, fig: Figure | None = None) -> Figure:
    """The Lyapunov-like function V(t) of eq. (26), and how it decreases.

    Top: V(t). Bottom, on a log axis: V(0) - V(t), what has been dissipated since t = 0, and
    V(t) - V(t_end), what is left to dissipate until the end of the run. V is dominated by the
    (constant-ish) parameter-error terms, so its decrease is invisible on the top axis alone.
    """
    fig = _new_figure(fig, (8.0, 6.4))
    t = _arr(res, "t")
    v = _arr(res, "lyapunov")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(t, v, color="C0", lw=1.4, label="$V(t)$")
    if len(v) > 1:
        dv = np.diff(v)
        worst = float(np.nanmax(dv))
        note = (
            f"largest one-step increase: {worst:.2g}"
            if worst > 0
            else "V never increases from one step to the next"
        )
        ax1.plot([], [], " ", label=note)
    ax1.set_ylabel("V (arbitrary units)")
    ax1.ticklabel_format(axis="y", useOffset=False)
    ax1.legend(loc="upper right", fontsize="small")
    _finish_time_axis(ax1, t)
    ax1.set_xlabel("")
    ax1.set_title("$V(t)$", fontsize="medium")

    if len(v):
        dissipated = v[0] - v
        remaining = v - v[-1]
        with np.errstate(invalid="ignore"):
            ax2.plot(
                t,
                np.where(dissipated > 0, dissipated, np.nan),
                color="C2",
                lw=1.4,
                label="$V(0) - V(t)$: dissipated so far",
            )
            ax2.plot(
                t,
                np.where(remaining > 0, remaining, np.nan),
                color="C1",
                lw=1.4,
                label="$V(t) - V(t_{end})$: still to dissipate",
            )
        if np.any(dissipated > 0) or np.any(remaining > 0):
            ax2.set_yscale("log")
    ax2.set_ylabel("decrease of V (arbitrary units, log)")
    ax2.legend(loc="best", fontsize="small")
    _finish_time_axis(ax2, t)
    ax2.set_title("decrease of $V$ (non-positive values not drawn)", fontsize="medium")
    fig.suptitle("Lyapunov function (26)")
    return fig


#: Names of the figures :func:`save_all` writes, and the functions drawing them.
FIGURES = {
    "fig2_image_path": image_path,
    "fig3_errors": errors,
    "depth": depth,
    "torques": torques,
    "parameters": parameters,
    "lyapunov": lyapunov,
}


def save_all(res: Any, out_dir: str | os.PathLike[str], fmt: str = "png", dpi: int = 150) -> dict[str, Path]:
    """Draws every figure of :data:`FIGURES` and writes it to ``out_dir/<name>.<fmt>``.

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

"""The figures of the estimates of one run: the adaptive estimates relative to their true values,
the Lyapunov-like function (26) (or (46) for a chain) and its decrease, and what the estimates
predict wrongly (dynamics, depth, image Jacobian).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .style import (
    PALETTE,
    _arr,
    _colour,
    _finish_time_axis,
    _legend,
    _maybe_symlog,
    _new_figure,
    _point_label,
    _wrapped,
)

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def _v(res: Any) -> np.ndarray:
    """The recorded Lyapunov function V (26)/(46)."""
    return np.asarray(res.lyapunov, dtype=float)


def _is_paper(res: Any) -> bool:
    """The paper's Section III run (its V is (26)); a chain run's is (46)."""
    return getattr(res.scenario, "is_chain", True) is False


def _names(res: Any) -> dict[str, list[str]]:
    return res.parameter_names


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

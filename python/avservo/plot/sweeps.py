"""The figures of a sweep table: the distribution of an error over the runs
(:func:`sweep_errors`), the convergence rate against the size of the uncertainty
(:func:`sweep_convergence`) and a value over a 2-parameter grid (:func:`sweep_heatmap`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from .style import _colour, _legend, _new_axes
from .sweep_table import (
    _SUMMARY_LABELS,
    _converged,
    _diverged,
    _element_columns,
    _field_unit,
    _grid_axis,
    _grid_key,
    _grid_mode,
    _n_rows,
    _need,
    _nominal_of,
    _table_columns,
    _wilson,
)

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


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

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

The animation of a run is :mod:`avservo.plot.animate` (also ``avservo.animate``), the MuJoCo
camera's view :func:`camera_view`. The modules, by job: ``style`` (pyplot, the palette, axes),
``tracking`` and ``estimates`` (the figures of one run), ``saving`` (:func:`save_all`),
``sweep_table`` and ``sweeps`` (a sweep's figures), ``comparison`` (a comparison's figures),
``camera`` (the MuJoCo camera's view) and ``animate``.
"""

from __future__ import annotations

from .camera import camera_view
from .comparison import (
    CONTROLLER_COLOURS,
    CONTROLLER_MARKERS,
    SPARE_COLOURS,
    compare_errors,
    compare_paths,
    controller_colours,
)
from .estimates import lyapunov, parameters, prediction
from .saving import (
    CHAIN_FIGURES,
    FIGURES,
    chain_figures,
    plot_chain_depth,
    plot_chain_errors,
    plot_chain_estimates,
    plot_chain_image,
    plot_chain_lyapunov,
    plot_chain_torques,
    save_all,
)
from .style import PALETTE
from .style import _pyplot as _pyplot  # matplotlib.pyplot (Agg when headless), for the command line
from .sweeps import sweep_convergence, sweep_errors, sweep_heatmap
from .tracking import depth, errors, image_errors, image_path, torques

# in the order of the API page (docs/api.md)
__all__ = [
    "PALETTE",
    "image_path",
    "errors",
    "image_errors",
    "depth",
    "torques",
    "parameters",
    "lyapunov",
    "prediction",
    "FIGURES",
    "save_all",
    "sweep_errors",
    "sweep_convergence",
    "sweep_heatmap",
    "CONTROLLER_COLOURS",
    "SPARE_COLOURS",
    "CONTROLLER_MARKERS",
    "controller_colours",
    "compare_paths",
    "compare_errors",
    "plot_chain_image",
    "plot_chain_errors",
    "plot_chain_lyapunov",
    "plot_chain_depth",
    "plot_chain_estimates",
    "plot_chain_torques",
    "CHAIN_FIGURES",
    "chain_figures",
    "camera_view",
]

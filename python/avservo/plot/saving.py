"""Every figure of a run written to a directory (:func:`save_all`, the names of :data:`FIGURES`),
and the former names of the chain figures, aliases of the figures that take every result.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from .estimates import lyapunov, parameters, prediction
from .style import _pyplot
from .tracking import depth, errors, image_errors, image_path, torques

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
    from .. import _convert as cv
    from ..run.result import SimResult

    if not isinstance(res, SimResult):
        raise cv._fail("res", "an avservo.SimResult (what avservo.simulate returns)", res)
    if not isinstance(out_dir, (str, os.PathLike)):
        raise cv._fail("out_dir", "a directory path (created if needed)", out_dir)
    if not isinstance(fmt, str):
        raise cv._fail("fmt", "a figure format such as 'png', 'pdf' or 'svg'", fmt)
    dpi = cv.scalar(dpi, "dpi", positive=True)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise cv._fail("out_dir", "a directory path (created if needed), not an existing file", str(out))
    plt = _pyplot()
    fmt = fmt.lower().lstrip(".")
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

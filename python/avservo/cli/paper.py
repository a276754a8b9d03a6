"""``python -m avservo paper``: the paper's Section V run, its arrays, figures and summary."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .common import (
    _EXIT_USAGE,
    _add_output,
    _add_run_options,
    _check_matplotlib,
    _exit_codes_epilog,
    _finite_float,
    _positive_int,
)
from .output import _err, _execute, _kind

# ------------------------------------------------------------------------- command: paper

PAPER_TITLE = "avservo paper scenario (Cheah, Liu, Slotine, Section V)"


def _add_paper(sub: Any) -> None:
    import avservo

    default = avservo.paper_scenario()
    p = sub.add_parser(
        "paper",
        help="run the paper's Section V scenario and write its arrays and figures",
        description=(
            "Run the paper's Section V scenario (avservo.paper_scenario(): 3-DOF arm, fixed "
            "camera, circular image path; its spec is docs/paper-scenario.md in the repository "
            "and on the documentation site), write every recorded array to OUT/paper.npz and "
            "the figures (fig2_image_path, fig3_errors, depth, torques, parameters, lyapunov, "
            "prediction) to OUT/, and print a summary of the run."
        ),
        epilog=_exit_codes_epilog(),
    )
    p.add_argument(
        "--out",
        required=True,
        type=Path,
        metavar="DIR",
        help="directory to write paper.npz and the figures to (created if missing)",
    )
    p.add_argument(
        "--duration",
        type=_finite_float,
        metavar="S",
        help=f"simulated time in seconds (default: {default.duration:g})",
    )
    p.add_argument(
        "--dt",
        type=_finite_float,
        metavar="S",
        help=f"RK4 integration step in seconds (default: {default.dt:g}; "
        "with the paper's stiff damping gain Kv, steps much above 1 ms diverge)",
    )
    _add_run_options(p)
    _add_output(p, "arrays (paper.npz)")
    p.add_argument(
        "--animate",
        action="store_true",
        help="also write an animation of the run (the arm, camera and field of view in 3-D beside "
        "the image plane) to OUT/paper.gif or OUT/paper.mp4 (needs matplotlib; see "
        "avservo.animate)",
    )
    p.add_argument(
        "--animation-format",
        choices=("gif", "mp4"),
        default="gif",
        help="file format of the animation: gif (Pillow) or mp4 (needs ffmpeg on the PATH) "
        "(default: %(default)s)",
    )
    p.add_argument(
        "--fps",
        type=_positive_int,
        default=20,
        metavar="N",
        help="frames per second of the animation's playback (default: %(default)s)",
    )
    p.add_argument(
        "--frames",
        type=_positive_int,
        default=200,
        metavar="N",
        help="largest number of frames of the animation; the run is decimated to at most N "
        "frames, played at --fps (default: %(default)s)",
    )
    p.set_defaults(handler=_cmd_paper, plant="avservo")


def _cmd_paper(args: argparse.Namespace) -> int:
    import avservo

    if not args.no_figures and (msg := _check_matplotlib()):
        _err(msg)
        return _EXIT_USAGE
    if args.animate:
        import shutil

        if msg := _check_matplotlib("drop --animate"):
            _err(msg)
            return _EXIT_USAGE
        if args.animation_format == "mp4" and shutil.which("ffmpeg") is None:
            _err("--animation-format mp4 needs ffmpeg on the PATH, which was not found; use gif")
            return _EXIT_USAGE
    try:
        sc = avservo.paper_scenario()
        if args.duration is not None:
            sc.duration = args.duration
        if args.dt is not None:
            sc.dt = args.dt
    except avservo.ConfigError as exc:
        _err(str(exc))
        return _EXIT_USAGE
    return _execute(sc, args, "paper", f"{PAPER_TITLE}: {_kind(sc)}")

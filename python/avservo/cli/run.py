"""``python -m avservo run NAME`` (or ``--urdf``/``--mjcf``): any scenario, its arrays, figures and
summary."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from .common import (
    _EXIT_USAGE,
    _add_output,
    _add_plant,
    _add_robot_file,
    _add_run_options,
    _check_matplotlib,
    _exit_codes_epilog,
    _finite_float,
    _scenario_for_file,
    _uses_file,
    resolve_name,
)
from .output import V_RTOL, _err, _execute, _kind
from .paper import PAPER_TITLE

# --------------------------------------------------------------------------- command: run


def _add_run(sub: Any) -> None:
    try:
        from avservo import _core

        presets = ", ".join(_core.chain_scenario_names())
    except (ImportError, AttributeError):  # an extension built before the chain scenarios
        presets = "none in this build"
    p = sub.add_parser(
        "run",
        help="run a named scenario (see avservo.scenarios()) or your own URDF/MJCF arm, and write its "
        "arrays and figures",
        description=(
            "Run a scenario by name: 'paper' (the paper's Section V scenario, as the 'paper' "
            f"command), a Section IV chain preset ({presets}: one or several feature points on a "
            "generic arm) or a comparison preset; or your own arm with --urdf/--mjcf FILE --tip LINK "
            "--point FRAME. With --out, write the arrays (OUT/NAME.npz) and the figures; print a "
            "summary: the final and peak image errors (and every point's), whether the Lyapunov "
            f"function V decreased monotonically (a rise of at most {V_RTOL:g} of V(0) between two "
            "rows is the loop's discretisation), the peak torque and the wall time."
        ),
        epilog=_exit_codes_epilog(),
    )
    p.add_argument(
        "name",
        nargs="?",
        metavar="NAME",
        help="scenario name, one of avservo.scenarios() ('-' and '_' alike)",
    )
    p.add_argument("--out", type=Path, metavar="DIR", help="directory for the arrays and figures")
    p.add_argument("--duration", type=_finite_float, metavar="S", help="simulated time in seconds")
    _add_run_options(p)
    _add_output(p, "arrays")
    _add_plant(p)
    _add_robot_file(p)
    p.add_argument(
        "--camera",
        choices=("default", "rendered"),
        default="default",
        help="'rendered': a 60 frames/s camera whose pixels are detected in MuJoCo renderings "
        "(avservo.vision.rendered_scenario; needs avservo[vision] and MUJOCO_GL=egl or osmesa)",
    )
    p.add_argument(
        "--video", type=Path, metavar="FILE", help="with --camera rendered: write the view (.mp4 or .gif)"
    )
    p.add_argument(
        "--hide-arm", action="store_true", help="with --camera rendered: draw only the markers (no occlusion)"
    )
    p.set_defaults(handler=_cmd_run)


def _cmd_rendered(args: argparse.Namespace, name: str) -> int:
    import avservo

    unsupported = [
        opt
        for opt, used in (
            ("--out", args.out is not None),
            ("--record-every", args.record_every != 1),
            ("--no-stiffness-check", not args.check_stiffness),
        )
        if used
    ]
    if unsupported:
        _err(
            f"{', '.join(unsupported)}: not supported with --camera rendered, which prints the "
            "run's summary and writes its --video (use avservo.vision in Python for the arrays)"
        )
        return _EXIT_USAGE
    try:
        radius = 0.0 if args.hide_arm else 0.012
        return _run_rendered(name, args.duration, args.video, radius, args.quiet, args.plant)
    except (avservo.ConfigError, ImportError, RuntimeError) as exc:
        _err(str(exc))
        return _EXIT_USAGE


def _run_rendered(
    name: str, duration: float | None, video: Any, arm_radius: float, quiet: bool, plant: str = "avservo"
) -> int:
    """``python -m avservo run NAME --camera rendered [--video out.mp4]``: 0 on success, 1 if
    the run stopped (a lost feature or a divergence; the video shows the frames before)."""
    import avservo
    from avservo.vision import rendered_scenario, write_video

    sc = rendered_scenario(name, arm_radius)
    if duration is not None:
        sc.duration = duration
    code = 0
    try:
        res = avservo.simulate(sc, plant=plant)
    except avservo.DivergenceError as e:
        print(f"error: the run diverged at t = {e.t:g} s: {e.cause}", file=sys.stderr)
        res, code = e.partial, 1
        if res is None:
            return 1
    e = np.linalg.norm((np.asarray(res.x) - np.asarray(res.x_d)).reshape(len(res.t), -1, 2), axis=2)
    s = res.detections.stats()
    if not quiet:
        print(f"avservo '{name}' on a rendered camera (60 frames/s, one frame of latency)")
        print(f"  simulated {res.t[-1]:g} s, {len(res.detections.t)} frames, wall {res.wall_time:.2f} s")
        print(f"  final image error (worst point) {e[-1].max():.3f} px")
        print(
            f"  detection error: bias {s['bias_px'][0]:+.3f}, {s['bias_px'][1]:+.3f} px, spread "
            f"{s['spread_px'][0]:.3f}, {s['spread_px'][1]:.3f} px, lost {100 * s['lost_fraction']:.2f} %"
        )
    if video is not None:
        write_video(res, video)
        if not quiet:
            print(f"  wrote {video}")
    return code


def _cmd_run(args: argparse.Namespace) -> int:
    import avservo

    try:
        own = _uses_file(args)
        name = None if own else resolve_name(args.name, avservo.scenarios())
    except avservo.ConfigError as exc:
        _err(str(exc))
        return _EXIT_USAGE
    if args.camera == "rendered":
        if own:
            _err(
                "--camera rendered runs a named scenario (its markers are set up per preset), "
                "not --urdf/--mjcf"
            )
            return _EXIT_USAGE
        return _cmd_rendered(args, str(name))
    if args.video is not None:
        _err("--video needs --camera rendered")
        return _EXIT_USAGE
    if args.out is not None and not args.no_figures and (msg := _check_matplotlib()):
        _err(msg)
        return _EXIT_USAGE
    try:
        if own:
            sc = _scenario_for_file(args)
        else:
            sc = avservo.scenario(name)
            if args.duration is not None:
                sc.duration = args.duration
    except avservo.ConfigError as exc:
        _err(str(exc))
        return _EXIT_USAGE
    if name == "paper":
        title = PAPER_TITLE
    else:
        kind = "Section IV" if sc.is_chain else "Section III"
        title = f"avservo scenario '{sc.name}' ({kind})"
    return _execute(sc, args, str(sc.name).replace("/", "_"), f"{title}: {_kind(sc)}")

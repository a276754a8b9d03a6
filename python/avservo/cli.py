"""Command line of avservo: ``python -m avservo <command> ...``.

Commands:

- ``paper``: run the paper's Section V scenario (``avservo.paper_scenario()``), write its
  arrays (``paper.npz``) and figures, print a summary.
- ``run NAME``: run any scenario of ``avservo.scenarios()`` ("paper", or a Section IV chain
  preset with several feature points), or ``run --urdf FILE --tip LINK --point FRAME`` (or
  ``--mjcf``) the user's own arm through :func:`avservo.scenario_for`; write its arrays and
  figures, print a summary.
- ``compare NAME`` (or ``compare --urdf ...``): run the paper's controller and the baselines on
  the same plant, sensors and actuators (a comparison preset, any scenario, or the user's arm,
  in the sampled-data loop), print the table and, with ``--out``, write it (CSV, Markdown) and
  the overlay figures.

Names are accepted with ``-`` or ``_`` between words (``paper-realistic`` is
``paper_realistic``); an unknown one gets the nearest names ("did you mean").

On a terminal a progress bar follows every phase that takes more than a second (the runs,
from the simulated time the core reports, and the writing, by files; :mod:`avservo._progress`);
the summary's wall time covers both.

Exit codes (:data:`EXIT_CODES`): 0 success; 1 the run diverged (the rows before are written to
OUT/NAME_partial.npz) or a file could not be written; 2 a bad command line or configuration
value; 130 interrupted by Ctrl-C (the rows computed so far are written as for a divergence).

The parser is built from one ``_add_<command>`` function per subcommand, each registering its
sub-parser and a handler ``handler(args) -> int``; adding a command means adding one such
function to ``_COMMANDS``.
"""

from __future__ import annotations

import argparse
import difflib
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["build_parser", "main", "EXIT_CODES"]

PROG = "python -m avservo"

_EXIT_OK = 0
_EXIT_FAILED = 1
_EXIT_USAGE = 2
#: 128 + SIGINT, the shell's code for a command stopped by Ctrl-C.
_EXIT_INTERRUPTED = 130

#: Every exit code of every command, as ``--help`` lists them.
EXIT_CODES = {
    _EXIT_OK: "success",
    _EXIT_FAILED: "the run diverged (the rows recorded before are written to OUT/NAME_partial.npz) "
    "or a file could not be written",
    _EXIT_USAGE: "a bad command line or configuration value (an unknown name, a non-positive --dt, ...)",
    _EXIT_INTERRUPTED: "interrupted by Ctrl-C (the rows computed so far are written to "
    "OUT/NAME_partial.npz, a comparison's finished rows to OUT/comparison_partial.csv and .md)",
}


def _exit_codes_epilog() -> str:
    return "exit codes: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items()) + "."


# ------------------------------------------------------------------------- argument types


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


# ---------------------------------------------------------------------------------- names


def _canonical(name: str) -> str:
    return name.strip().lower().replace("_", "-")


def resolve_name(name: str, names: Sequence[str], what: str = "scenario") -> str:
    """``name`` as one of ``names``, with ``-`` and ``_`` interchangeable (and case ignored);
    a :class:`avservo.ConfigError` naming the nearest names otherwise."""
    from ._errors import ConfigError

    by_key = {_canonical(n): n for n in names}
    if _canonical(name) in by_key:
        return by_key[_canonical(name)]
    near = difflib.get_close_matches(_canonical(name), list(by_key), n=3, cutoff=0.6)
    hint = f" (did you mean {' or '.join(repr(by_key[k]) for k in near)}?)" if near else ""
    raise ConfigError(
        f"unknown {what} {name!r}{hint}: expected one of {', '.join(names)}",
        "name",
        f"one of {', '.join(names)}",
    )


# ---------------------------------------------------------------------------------- output


def _err(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)


def _fmt_num(v: Any, unit: str, digits: int = 4) -> str:
    """``v`` with its unit, or "n/a" for an undefined value (None, NaN)."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        return "n/a"
    if not math.isfinite(f):
        return "n/a"
    return f"{f:.{digits}g} {unit}".rstrip()


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


#: "V non-increasing" allows a rise of at most this fraction of V(0) between two recorded rows.
#: V of (46) never increases in exact arithmetic in continuous time. A recorded V: in the
#: continuous-time loop (RK4 at dt) no preset's V rises at all; in the sampled-data loop with
#: ideal sensors the zero-order hold lets it rise within a control period by O(T^2) of V(0):
#: 5e-10 at 4 kHz and 2.8e-9 at 2 kHz on ``paper_ideal`` (the rise the summary once called
#: "NO"); the rounding of its ~100 terms is ~1e-14. A genuine violation (a wrong sign, a wrong
#: projection) rises by 1e-4 V(0) or more within 2 s, and the realistic presets' pixel noise and
#: camera latency by 2e-3. 1e-6 lies between: 300 times the hold's rise, 100 times below a
#: violation.
V_RTOL = 1e-6


def _v_verdict(res: Any) -> str:
    """The summary's "V non-increasing" line for a result."""
    if not len(res.t) or not np.isfinite(res.lyapunov).any():
        return "n/a (this controller has no Lyapunov function)"
    incr = res.lyapunov_increase()
    if incr <= 0:
        return "yes (no recorded step increases it)"
    if incr <= V_RTOL:
        return (
            f"yes up to the discretisation (largest step increase {incr:.2g} of V(0), tolerance {V_RTOL:g})"
        )
    sampled = res.scenario is not None and res.scenario.sampling is not None
    why = " (sampled-data loop: (46) is proved for continuous time and exact measurements)" if sampled else ""
    return f"NO: a step raises V by {incr:.3g} of V(0), tolerance {V_RTOL:g}{why}"


def _print_summary(title: str, res: Any, files: Sequence[Path], sim_s: float, wall_s: float) -> None:
    """The summary of a run: its errors (every point's when there are several), whether V
    decreased, the peak torque, the wall time (simulation and writing) and the files."""
    s = res.summary()
    t = res.t
    print(title)
    if len(t):
        span = float(t[-1]) - float(t[0])
        print(f"  {'simulated':<30}{span:g} s, {len(t)} samples, {_plural(res.q.shape[1], 'joint')}")
    rows = [
        ("final image error", _fmt_num(s.get("final_error_px"), "px")),
        ("peak image error", _fmt_num(s.get("peak_error_px"), "px")),
        ("peak image error after 0.5 s", _fmt_num(s.get("peak_error_after_0.5s_px"), "px")),
    ]
    for name, value in rows:
        print(f"  {name:<30}{value}")
    if res.n_points > 1:
        e, late = res.point_errors, res.max_error_after(1.0)
        print(f"  {'point':<8}{'final error':>16}{'max after 1 s':>18}")
        for i in range(res.n_points):
            fin = _fmt_num(e[-1, i], "px") if len(t) else "n/a"
            print(f"  {i:<8}{fin:>16}{_fmt_num(late[i], 'px'):>18}")
    print(f"  {'V non-increasing':<30}{_v_verdict(res)}")
    print(f"  {'peak torque':<30}{_fmt_num(s.get('peak_torque_Nm'), 'N m')}")
    writing = f", writing {wall_s - sim_s:.3g} s" if files else ""
    print(f"  {'wall time':<30}{wall_s:.3g} s (simulation {sim_s:.3g} s{writing})")
    for path in files:
        print(f"  {'wrote':<30}{path}")


def _progress(args: argparse.Namespace) -> Any:
    from ._progress import Progress

    return Progress(not getattr(args, "quiet", False) and sys.stderr.isatty())


def _write_partial(out: Path | None, stem: str, partial: Any, why: str) -> None:
    """Writes the rows a stopped run recorded (a divergence, Ctrl-C) to OUT/STEM_partial.npz."""
    if partial is None or out is None:
        if out is None and partial is not None:
            print(f"the {len(partial)} rows recorded {why} are not written (no --out)", file=sys.stderr)
        return
    path = out / f"{stem}_partial.npz"
    try:
        out.mkdir(parents=True, exist_ok=True)
        partial.save_npz(path)
    except OSError as exc:
        _err(f"cannot write the partial arrays to {path}: {exc}")
    else:
        print(f"wrote the {len(partial)} rows recorded {why} to {path}", file=sys.stderr)


# ------------------------------------------------------------- options shared by the commands


def _add_output(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--format", dest="fmt", choices=("png", "pdf", "svg"), default="png", help="figure format")
    p.add_argument(
        "--dpi", type=_positive_int, default=150, metavar="N", help="raster resolution (default: %(default)s)"
    )
    p.add_argument(
        "--no-figures",
        action="store_true",
        help=f"write only the {what}, no figures (matplotlib is then not needed)",
    )
    p.add_argument(
        "--quiet", action="store_true", help="print nothing on success (errors still go to stderr)"
    )


def _add_plant(p: argparse.ArgumentParser) -> None:
    """The ``--plant`` option of the commands that run a scenario."""
    p.add_argument(
        "--plant",
        choices=("avservo", "mujoco"),
        default="avservo",
        help="the plant: avservo's own, or MuJoCo's model of the same arm and camera (needs avservo[mujoco]; "
        "always the sampled-data loop)",
    )


def _add_run_options(p: argparse.ArgumentParser) -> None:
    """``--no-stiffness-check`` and ``--record-every`` of the commands that run one scenario."""
    p.add_argument(
        "--no-stiffness-check",
        dest="check_stiffness",
        action="store_false",
        help="run even when the closed loop's fastest mode at t = 0 is outside the integrator's "
        "stability region (avservo.simulate(..., check_stiffness=False))",
    )
    p.add_argument(
        "--record-every",
        type=_positive_int,
        default=1,
        metavar="K",
        help="record the state at t = 0 and after every K-th integration step, so that a long run's "
        "arrays stay small (continuous-time scenarios; avservo.simulate(..., record_every=K); "
        "default: %(default)s)",
    )


def _add_robot_file(p: argparse.ArgumentParser) -> None:
    """``--urdf``/``--mjcf FILE --tip LINK --point FRAME``: the user's own arm."""
    g = p.add_argument_group(
        "your own arm (instead of NAME)",
        "A URDF or MJCF file, the link (body) the chain ends at, and one --point per feature point "
        "(a link, joint or frame name: the point sits at its origin). avservo.scenario_for sets up "
        "the camera, the path, estimates 20 %% off and gains designed for the loop that runs "
        "(docs/tutorial-own-arm.md).",
    )
    src = g.add_mutually_exclusive_group()
    src.add_argument(
        "--urdf", type=Path, metavar="FILE", help="the arm's URDF (avservo.SerialChain.from_urdf)"
    )
    src.add_argument(
        "--mjcf",
        type=Path,
        metavar="FILE",
        help="the arm's MJCF (SerialChain.from_mjcf; needs avservo[mujoco])",
    )
    g.add_argument("--tip", metavar="LINK", help="the link (URDF) or body (MJCF) the chain ends at")
    g.add_argument(
        "--point",
        action="append",
        metavar="FRAME",
        help="a feature point at the origin of this link, joint or frame (repeat for several; at "
        "most n/2 for n joints)",
    )
    g.add_argument(
        "--limits",
        action="store_true",
        help="keep the torque within the model's effort limits (avservo.scenario_for(..., limits=True))",
    )


def _scenario_for_file(args: argparse.Namespace, **overrides: Any) -> Any:
    """The scenario of ``--urdf``/``--mjcf``: :func:`avservo.scenario_for` on the file's chain."""
    import avservo

    if not args.tip:
        raise avservo.ConfigError(
            "--tip: expected the link (URDF) or body (MJCF) the chain ends at", "tip", "a link name"
        )
    if not args.point:
        raise avservo.ConfigError(
            "--point: expected at least one feature point (a link, joint or frame name)",
            "point",
            "a frame name",
        )
    path = args.urdf if args.urdf is not None else args.mjcf
    if not path.is_file():
        opt = "--urdf" if args.urdf is not None else "--mjcf"
        raise avservo.ConfigError(f"{opt}: no such file: {path}", opt.lstrip("-"), "the path of a file")
    if args.urdf is not None:
        robot = avservo.SerialChain.from_urdf(path, tip_link=args.tip)
    else:
        robot = avservo.SerialChain.from_mjcf(path, tip_body=args.tip)
    if args.duration is not None:
        overrides["duration"] = args.duration
    if args.limits:
        overrides["limits"] = True
    return avservo.scenario_for(robot, list(args.point), **overrides)


def _uses_file(args: argparse.Namespace) -> bool:
    """Whether the command names the user's own arm; refuses NAME beside it, or neither."""
    from ._errors import ConfigError

    own = args.urdf is not None or args.mjcf is not None
    if own and args.name is not None:
        raise ConfigError(
            f"give either NAME ({args.name!r}) or --urdf/--mjcf, not both", "name", "NAME or --urdf/--mjcf"
        )
    if not own and args.name is None:
        raise ConfigError("expected NAME or --urdf/--mjcf FILE", "name", "NAME or --urdf/--mjcf")
    if not own:
        extra = [o for o, v in (("--tip", args.tip), ("--point", args.point), ("--limits", args.limits)) if v]
        if extra:
            raise ConfigError(
                f"{', '.join(extra)}: only with --urdf or --mjcf", extra[0].lstrip("-"), "--urdf"
            )
    return own


def _check_matplotlib(alternative: str = "pass --no-figures") -> str | None:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        hint = "figures need matplotlib: pip install avservo[plot]  (or: pip install matplotlib)"
        return f"{hint}, or {alternative}"
    return None


# ------------------------------------------------------------------ one run, written and summed up


def _execute(sc: Any, args: argparse.Namespace, stem: str, title: str) -> int:
    """Runs ``sc`` with the command's options, writes its arrays and figures (with ``--out``),
    prints the summary. A divergence or Ctrl-C writes the rows computed before to
    OUT/STEM_partial.npz."""
    import avservo

    start = time.perf_counter()
    progress = _progress(args)
    out: Path | None = args.out
    try:
        with progress.simulating(float(sc.duration)):
            res = avservo.simulate(
                sc, plant=args.plant, check_stiffness=args.check_stiffness, record_every=args.record_every
            )
    except avservo.ConfigError as exc:
        _err(str(exc))
        return _EXIT_USAGE
    except avservo.DivergenceError as exc:
        _err(f"the run diverged at t = {exc.t:g} s: {exc.cause}")
        _write_partial(out, stem, exc.partial, "before the divergence")
        return _EXIT_FAILED
    except KeyboardInterrupt as exc:
        t = getattr(exc, "t", None)
        _err("interrupted" + (f" at t = {t:g} s" if t is not None else " before the run started"))
        _write_partial(out, stem, getattr(exc, "partial", None), "before the interruption")
        return _EXIT_INTERRUPTED
    sim_s = time.perf_counter() - start
    files: list[Path] = []
    if out is not None:
        from .plot import FIGURES

        planned = [out / f"{stem}.npz"]
        if not args.no_figures:
            planned += [out / f"{name}.{args.fmt}" for name in FIGURES]
        animation = out / f"{stem}.{args.animation_format}" if getattr(args, "animate", False) else None
        if animation is not None:
            planned.append(animation)
        try:
            with progress.writing(planned):
                out.mkdir(parents=True, exist_ok=True)
                res.save_npz(planned[0])
                files.append(planned[0])
                if not args.no_figures:
                    from avservo import plot

                    files.extend(plot.save_all(res, out, fmt=args.fmt, dpi=args.dpi).values())
                if animation is not None:
                    from avservo import animate as anim

                    files.append(anim.animate(res, animation, fps=args.fps, max_frames=args.frames))
        except OSError as exc:
            _err(f"cannot write to {out}: {exc}")
            return _EXIT_FAILED
        except KeyboardInterrupt:
            _err(f"interrupted while writing to {out}; written: {', '.join(map(str, files)) or 'nothing'}")
            return _EXIT_INTERRUPTED
    if not args.quiet:
        _print_summary(title, res, files, sim_s, time.perf_counter() - start)
    return _EXIT_OK


def _kind(sc: Any) -> str:
    loop = "sampled-data loop" if sc.sampling is not None else "continuous time"
    return f"{_plural(len(sc.points) if sc.is_chain else 1, 'feature point')}, {loop}"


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
    import numpy as np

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


# ----------------------------------------------------------------------- command: compare


#: Control rate of the sampled loop a scenario without ``sampling`` is compared in (Hz).
COMPARE_CONTROL_RATE_HZ = 2000.0

#: The controllers compared on a scenario that is not a comparison preset.
_DEFAULT_CONTROLLERS = ("paper", "no_adaptation", "fixed_depth", "ibvs", "computed_torque")


def _scenario_names() -> list[str]:
    """``avservo.scenarios()``, or none with an extension that cannot list them."""
    try:
        import avservo

        return list(avservo.scenarios())
    except (ImportError, AttributeError, RuntimeError):  # pragma: no cover - an old extension
        return []


def _add_compare(sub: Any) -> None:
    from avservo.presets import comparison_presets

    presets = comparison_presets()
    listing = "; ".join(f"{p.name}: {p.description}" for p in presets.values())
    others = [n for n in _scenario_names() if n not in presets]
    names = sorted(presets) + others
    p = sub.add_parser(
        "compare",
        help="compare the paper's controller with the baselines on a preset, any scenario or your own arm",
        description=(
            "Run every controller of a comparison preset on the same plant, sensors and "
            "actuators and print the table; with --out, also write it (OUT/comparison.csv, "
            "OUT/comparison.md) and the figures (compare_paths, compare_errors). Presets: " + listing + ". "
            "Any scenario of avservo.scenarios() (" + ", ".join(others) + ") is compared in "
            "the sampled-data loop: its own sampling, or ideal sensors and actuators at "
            f"{COMPARE_CONTROL_RATE_HZ:g} Hz control when it has none; so is your own arm "
            "(--urdf/--mjcf), with gains that avservo.scenario_for designs for that loop."
        ),
        epilog="A diverged run is reported in its row (exit 0). " + _exit_codes_epilog(),
    )
    p.add_argument(
        "name",
        nargs="?",
        metavar="NAME",
        help="the preset or scenario ('-' and '_' alike): " + ", ".join(names),
    )
    p.add_argument("--out", type=Path, metavar="DIR", help="directory for the table and figures")
    p.add_argument(
        "--duration", type=_finite_float, metavar="S", help="simulated time in seconds (default: 20)"
    )
    p.add_argument(
        "--controllers",
        metavar="LIST",
        help="comma-separated controller names (default: the preset's: paper, no_adaptation, "
        "fixed_depth, ibvs, computed_torque; also ibvs_estimated_depth, ibvs_fixed_depth, "
        "ibvs_pd_gravity)",
    )
    _add_output(p, "tables")
    _add_plant(p)
    _add_robot_file(p)
    p.set_defaults(handler=_cmd_compare)


def _comparison_setup(args: argparse.Namespace) -> tuple[Any, tuple[Any, ...], float, str]:
    """The scenario, controllers, settling band and title of ``compare``."""
    import avservo
    from avservo.presets import comparison_presets

    presets = comparison_presets()
    if _uses_file(args):
        sampling = avservo.Sampling(control_rate_hz=COMPARE_CONTROL_RATE_HZ)
        sc = _scenario_for_file(args, sampling=sampling)
        controllers, settle_px = _DEFAULT_CONTROLLERS, 1.0
        title = (
            f"avservo comparison on '{sc.name}' from {args.urdf or args.mjcf} "
            f"(sampled-data loop, {COMPARE_CONTROL_RATE_HZ:g} Hz control)"
        )
    else:
        name = resolve_name(args.name, sorted(presets) + [n for n in _scenario_names() if n not in presets])
        if name in presets:
            preset = presets[name]
            sc = preset.scenario()
            controllers, settle_px = tuple(preset.controllers), preset.settle_px
            title = f"avservo comparison '{preset.name}': {preset.description}"
        else:
            sc = avservo.scenario(name)
            if sc.sampling is None:  # the baselines run in the sampled-data loop
                sc.sampling = avservo.Sampling(control_rate_hz=COMPARE_CONTROL_RATE_HZ)
            controllers, settle_px = _DEFAULT_CONTROLLERS, 1.0
            rate = sc.sampling.control_rate_hz
            title = f"avservo comparison on the scenario '{name}' (sampled-data loop, {rate:g} Hz control)"
        if args.duration is not None:
            sc.duration = args.duration
    if args.controllers:
        controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    return sc, controllers, settle_px, title


def _write_comparison(cmp: Any, args: argparse.Namespace, stem: str, progress: Any) -> list[Path]:
    out: Path = args.out
    figures = (
        [] if args.no_figures else [out / f"{n}.{args.fmt}" for n in ("compare_paths", "compare_errors")]
    )
    tables = [out / f"{stem}.csv", out / f"{stem}.md"]
    with progress.writing(tables + figures):
        out.mkdir(parents=True, exist_ok=True)
        cmp.to_csv(tables[0])
        cmp.to_markdown(tables[1])
        if figures:
            from avservo import plot

            for path, f in zip(figures, (plot.compare_paths, plot.compare_errors), strict=True):
                fig = f(cmp)
                fig.savefig(path, dpi=args.dpi)
                plot._pyplot().close(fig)
    return tables + figures


def _cmd_compare(args: argparse.Namespace) -> int:
    import avservo

    start = time.perf_counter()
    if args.out is not None and not args.no_figures and (msg := _check_matplotlib()):
        _err(msg)
        return _EXIT_USAGE
    progress = _progress(args)
    try:
        sc, controllers, settle_px, title = _comparison_setup(args)
        with progress.simulating(float(sc.duration), runs=len(controllers)):
            cmp = avservo.compare(sc, controllers, settle_px=settle_px, plant=args.plant)
    except avservo.ConfigError as exc:
        _err(str(exc))
        return _EXIT_USAGE
    except KeyboardInterrupt as exc:
        partial = getattr(exc, "partial", None)
        _err("interrupted" + (f": {partial.notes[-1]}" if partial is not None else ""))
        if partial is not None and partial.rows:
            print(partial.to_markdown(), file=sys.stderr)
            if args.out is not None:
                for w in _write_comparison(
                    partial,
                    argparse.Namespace(**{**vars(args), "no_figures": True}),
                    "comparison_partial",
                    progress,
                ):
                    print(f"wrote {w}", file=sys.stderr)
        return _EXIT_INTERRUPTED
    written: list[Path] = []
    if args.out is not None:
        try:
            written = _write_comparison(cmp, args, "comparison", progress)
        except OSError as exc:
            _err(f"cannot write to {args.out}: {exc}")
            return _EXIT_FAILED
        except KeyboardInterrupt:
            _err(f"interrupted while writing to {args.out}")
            return _EXIT_INTERRUPTED
    if not args.quiet:
        print(title)
        print(cmp.to_markdown())
        print(f"  wall time {time.perf_counter() - start:.3g} s")
        for w in written:
            print(f"  wrote {w}")
    return _EXIT_OK


# ----------------------------------------------------------------------------------- parser

#: One function per subcommand; each adds its sub-parser and sets ``handler``.
_COMMANDS: tuple[Callable[[Any], None], ...] = (_add_paper, _add_compare, _add_run)


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("avservo")
    except Exception:  # noqa: BLE001 - not installed as a distribution (e.g. a source tree)
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m avservo``, one sub-parser per command."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description=(
            "Adaptive visual tracking control of a robot with uncertain depth, kinematics "
            "and dynamics (Cheah, Liu, Slotine): run scenarios, write arrays and figures."
        ),
        epilog=f"Run '{PROG} COMMAND --help' for the options of a command. " + _exit_codes_epilog(),
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(title="commands", dest="command", metavar="COMMAND")
    for add in _COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the command line with ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error (argparse exits 2)
        return exc.code if isinstance(exc.code, int) else _EXIT_USAGE
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help(sys.stderr)
        return _EXIT_USAGE
    try:
        return int(handler(args))
    except KeyboardInterrupt:  # before or between the steps that keep their partial results
        _err("interrupted")
        return _EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())

"""Command line of avservo: ``python -m avservo <command> ...``.

Commands:

- ``paper``: run the paper's Section V scenario (``avservo.paper_scenario()``), write its
  arrays (``paper.npz``) and figures, print a summary.
- ``compare NAME``: run a comparison preset or any scenario of ``avservo.scenarios()`` (the
  paper's controller and the baselines on the same plant, in the sampled-data loop), write the
  table (CSV, Markdown) and the overlay figures.
- ``run NAME``: run any scenario of ``avservo.scenarios()`` ("paper", or a Section IV chain
  preset with several feature points), write its arrays and figures, print a summary.

Exit codes: 0 success; 1 the run diverged (partial arrays are still written) or a file could not
be written; 2 a bad command line or configuration value.

The parser is built from one ``_add_<command>`` function per subcommand, each registering its
sub-parser and a handler ``handler(args) -> int``; adding a command (``run NAME``,
``compare NAME``, ...) means adding one such function to ``_COMMANDS``.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["build_parser", "main"]

PROG = "python -m avservo"

_EXIT_OK = 0
_EXIT_FAILED = 1
_EXIT_USAGE = 2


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


# ---------------------------------------------------------------------------------- output


def _err(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)


def _fmt_num(v: Any, unit: str, digits: int = 4) -> str:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return f"{v} {unit}".rstrip()
    return f"{f:.{digits}g} {unit}".rstrip()


def _print_summary(title: str, res: Any, files: dict[str, Path]) -> None:
    s = res.summary()
    t = getattr(res, "t", None)
    rows = [
        ("final image error", _fmt_num(s.get("final_error_px"), "px")),
        ("peak image error", _fmt_num(s.get("peak_error_px"), "px")),
        ("peak image error after 0.5 s", _fmt_num(s.get("peak_error_after_0.5s_px"), "px")),
        ("peak torque", _fmt_num(s.get("peak_torque_Nm"), "N m")),
        ("wall time", _fmt_num(s.get("wall_time_s"), "s", 3)),
    ]
    print(title)
    if t is not None and len(t):
        print(f"  {'simulated':<30}{float(t[-1]) - float(t[0]):g} s, {len(t)} samples")
    for name, value in rows:
        print(f"  {name:<30}{value}")
    for name, path in files.items():
        print(f"  {'wrote ' + name:<30}{path}")


# ------------------------------------------------------------------------- command: paper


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
            "the figures (fig2_image_path, fig3_errors, depth, torques, parameters, lyapunov) "
            "to OUT/, and print a summary of the run."
        ),
        epilog=(
            "exit codes: 0 success; 1 the run diverged (the steps before the divergence are "
            "written to OUT/paper_partial.npz) or a file could not be written; 2 a bad option "
            "value (e.g. a non-positive --dt)."
        ),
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
        help=f"RK4 integration step and recording interval in seconds (default: {default.dt:g}; "
        "with the paper's stiff damping gain Kv, steps much above 1 ms diverge)",
    )
    p.add_argument(
        "--format",
        dest="fmt",
        choices=("png", "pdf", "svg"),
        default="png",
        help="file format of the figures (default: %(default)s)",
    )
    p.add_argument(
        "--dpi",
        type=_positive_int,
        default=150,
        metavar="N",
        help="resolution of raster figures in dots per inch (default: %(default)s)",
    )
    p.add_argument(
        "--no-figures",
        action="store_true",
        help="write only paper.npz, no figures (matplotlib is then not needed)",
    )
    p.add_argument(
        "--no-stiffness-check",
        dest="check_stiffness",
        action="store_false",
        help="run even when the closed loop's fastest mode at t = 0 is outside the integrator's "
        "stability region (avservo.simulate(..., check_stiffness=False))",
    )
    p.add_argument(
        "--quiet", action="store_true", help="print nothing on success (errors still go to stderr)"
    )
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
    p.set_defaults(handler=_cmd_paper)


def _check_matplotlib() -> str | None:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return (
            "figures need matplotlib: pip install avservo[plot]  (or: pip install "
            "matplotlib), or pass --no-figures"
        )
    return None


def _cmd_paper(args: argparse.Namespace) -> int:
    import avservo

    if not args.no_figures and (msg := _check_matplotlib()):
        _err(msg)
        return _EXIT_USAGE
    animate = getattr(args, "animate", False)
    if animate:
        import shutil

        if msg := _check_matplotlib():
            _err(msg.replace("or pass --no-figures", "or drop --animate"))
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
        plant = getattr(args, "plant", "avservo")
        res = avservo.simulate(sc, plant=plant, check_stiffness=getattr(args, "check_stiffness", True))
    except avservo.ConfigError as exc:
        _err(str(exc))
        return _EXIT_USAGE
    except avservo.DivergenceError as exc:
        _err(f"the run diverged at t = {exc.t:g} s: {exc.cause}")
        partial = getattr(exc, "partial", None)
        if partial is not None:
            path = args.out / "paper_partial.npz"
            try:
                args.out.mkdir(parents=True, exist_ok=True)
                partial.save_npz(path)
            except OSError as oexc:
                _err(f"cannot write the partial arrays to {path}: {oexc}")
            else:
                n = len(getattr(partial, "t", ()))
                print(f"wrote the {n} steps recorded before the divergence to {path}", file=sys.stderr)
        return _EXIT_FAILED

    files: dict[str, Path] = {}
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        npz = args.out / "paper.npz"
        res.save_npz(npz)
        files["arrays"] = npz
        if not args.no_figures:
            from avservo import plot

            files.update(plot.save_all(res, args.out, fmt=args.fmt, dpi=args.dpi))
        if animate:
            from avservo import animate as anim

            files["animation"] = anim.animate(
                res, args.out / f"paper.{args.animation_format}", fps=args.fps, max_frames=args.frames
            )
    except OSError as exc:
        _err(f"cannot write to {args.out}: {exc}")
        return _EXIT_FAILED

    if not args.quiet:
        _print_summary("avservo paper scenario (Cheah, Liu, Slotine, Section V)", res, files)
    return _EXIT_OK


# ----------------------------------------------------------------------- command: compare


#: Control rate of the sampled loop a scenario without ``sampling`` is compared in (Hz).
COMPARE_CONTROL_RATE_HZ = 2000.0


def _scenario_names() -> list[str]:
    """``avservo.scenarios()``, or none with an extension that cannot list them."""
    try:
        import avservo

        return list(avservo.scenarios())
    except (ImportError, AttributeError, RuntimeError):  # pragma: no cover - an old extension
        return []


def _add_plant(p: argparse.ArgumentParser) -> None:
    """The ``--plant`` option of the commands that run a scenario."""
    p.add_argument(
        "--plant",
        choices=("avservo", "mujoco"),
        default="avservo",
        help="the plant: avservo's own, or MuJoCo's model of the same arm and camera (needs avservo[mujoco]; "
        "always the sampled-data loop)",
    )


def _add_compare(sub: Any) -> None:
    from avservo.presets import comparison_presets

    presets = comparison_presets()
    listing = "; ".join(f"{p.name}: {p.description}" for p in presets.values())
    others = [n for n in _scenario_names() if n not in presets]
    names = sorted(presets) + others
    p = sub.add_parser(
        "compare",
        help="compare the paper's controller with the baselines on a preset or any scenario",
        description=(
            "Run every controller of a comparison preset on the same plant, sensors and "
            "actuators, write the table (OUT/comparison.csv, OUT/comparison.md), the figures "
            "(compare_paths, compare_errors) and print the table. Presets: " + listing + ". "
            "Any scenario of avservo.scenarios() (" + ", ".join(others) + ") is compared in "
            "the sampled-data loop: its own sampling, or ideal sensors and actuators at "
            f"{COMPARE_CONTROL_RATE_HZ:g} Hz control when it has none."
        ),
        epilog="exit codes: 0 success (diverged runs are reported in the table); 2 a bad option value.",
    )
    p.add_argument("name", choices=names, metavar="NAME", help="the preset or scenario: " + ", ".join(names))
    p.add_argument(
        "--out", required=True, type=Path, metavar="DIR", help="directory for the table and figures"
    )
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
    p.add_argument("--format", dest="fmt", choices=("png", "pdf", "svg"), default="png", help="figure format")
    p.add_argument(
        "--dpi", type=_positive_int, default=150, metavar="N", help="raster resolution (default 150)"
    )
    p.add_argument("--no-figures", action="store_true", help="write only the tables")
    _add_plant(p)
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(handler=_cmd_compare)


#: The controllers compared on a scenario that is not a comparison preset.
_DEFAULT_CONTROLLERS = ("paper", "no_adaptation", "fixed_depth", "ibvs", "computed_torque")


def _cmd_compare(args: argparse.Namespace) -> int:
    import avservo
    from avservo.presets import comparison_presets

    if not args.no_figures and (msg := _check_matplotlib()):
        _err(msg)
        return _EXIT_USAGE
    presets = comparison_presets()
    try:
        if args.name in presets:
            preset = presets[args.name]
            sc = preset.scenario()
            controllers, settle_px = tuple(preset.controllers), preset.settle_px
            title = f"avservo comparison '{preset.name}': {preset.description}"
        else:
            sc = avservo.scenario(args.name)
            if sc.sampling is None:  # the baselines run in the sampled-data loop
                sc.sampling = avservo.Sampling(control_rate_hz=COMPARE_CONTROL_RATE_HZ)
            controllers, settle_px = _DEFAULT_CONTROLLERS, 1.0
            rate = sc.sampling.control_rate_hz
            title = (
                f"avservo comparison on the scenario '{args.name}' (sampled-data loop, {rate:g} Hz control)"
            )
        if args.controllers:
            controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
        if args.duration is not None:
            sc.duration = args.duration
        cmp = avservo.compare(sc, controllers, settle_px=settle_px, plant=args.plant)
    except avservo.ConfigError as exc:
        _err(str(exc))
        return _EXIT_USAGE
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        cmp.to_csv(args.out / "comparison.csv")
        md = cmp.to_markdown(args.out / "comparison.md")
        written = [args.out / "comparison.csv", args.out / "comparison.md"]
        if not args.no_figures:
            from avservo import plot

            for name, f in (("compare_paths", plot.compare_paths), ("compare_errors", plot.compare_errors)):
                fig = f(cmp)
                path = args.out / f"{name}.{args.fmt}"
                fig.savefig(path, dpi=args.dpi)
                plot._pyplot().close(fig)
                written.append(path)
    except OSError as exc:
        _err(f"cannot write to {args.out}: {exc}")
        return _EXIT_FAILED
    if not args.quiet:
        print(title)
        print(md)
        for w in written:
            print(f"  wrote {w}")
    return _EXIT_OK


# --------------------------------------------------------------------------- command: run

#: V counts as non-increasing when no step raises it by more than this fraction of V(0) (the
#: RK4 round-off on a V of 1e3..1e6 is about 1e-12 of it; 1e-9 leaves a wide margin).
V_TOLERANCE = 1e-9


def _add_run(sub: Any) -> None:
    try:
        from avservo import _core

        presets = ", ".join(_core.chain_scenario_names())
    except (ImportError, AttributeError):  # an extension built before the chain scenarios
        presets = "none in this build"
    p = sub.add_parser(
        "run",
        help="run a named scenario (see avservo.scenarios()) and write its arrays and figures",
        description=(
            "Run a scenario by name: 'paper' (the paper's Section V scenario, as the 'paper' "
            f"command) or a Section IV chain preset ({presets}: one or several feature points on a "
            "generic arm). With --out, write the "
            "arrays (OUT/NAME.npz) and the figures; print a summary: the final image error and the "
            "largest one after 1 s per point, whether the Lyapunov function V decreased "
            "monotonically, and the run time."
        ),
        epilog=(
            "exit codes: 0 success; 1 the run diverged (the steps before are written to "
            "OUT/NAME_partial.npz) or a file could not be written; 2 an unknown name or a bad "
            "option value."
        ),
    )
    p.add_argument("name", metavar="NAME", help="scenario name, one of avservo.scenarios()")
    p.add_argument("--out", type=Path, metavar="DIR", help="directory for the arrays and figures")
    p.add_argument("--duration", type=_finite_float, metavar="S", help="simulated time in seconds")
    p.add_argument(
        "--record-every",
        type=_positive_int,
        default=1,
        metavar="K",
        help="record every K-th integration step (chain scenarios; default: %(default)s)",
    )
    p.add_argument("--format", dest="fmt", choices=("png", "pdf", "svg"), default="png", help="figure format")
    p.add_argument(
        "--dpi", type=_positive_int, default=150, metavar="N", help="raster resolution (default 150)"
    )
    p.add_argument("--no-figures", action="store_true", help="write only the arrays")
    _add_plant(p)
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.add_argument(
        "--no-stiffness-check",
        dest="check_stiffness",
        action="store_false",
        help="run even when the closed loop's fastest mode at t = 0 is outside the integrator's "
        "stability region (avservo.simulate(..., check_stiffness=False))",
    )
    p.add_argument(
        "--camera",
        choices=("default", "rendered"),
        default="default",
        help="'rendered': a 60 frames/s camera whose pixels are detected in MuJoCo renderings "
        "(avservo.rendered.rendered_scenario; needs avservo[vision] and MUJOCO_GL=egl or osmesa)",
    )
    p.add_argument(
        "--video", type=Path, metavar="FILE", help="with --camera rendered: write the view (.mp4 or .gif)"
    )
    p.add_argument(
        "--hide-arm", action="store_true", help="with --camera rendered: draw only the markers (no occlusion)"
    )
    p.set_defaults(handler=_cmd_run)


def _run_paper(args: argparse.Namespace) -> int:
    import avservo

    if args.record_every != 1:
        _err("--record-every applies to the chain scenarios; 'paper' records every step")
        return _EXIT_USAGE
    if args.out is not None:
        ns = argparse.Namespace(
            out=args.out,
            duration=args.duration,
            dt=None,
            fmt=args.fmt,
            dpi=args.dpi,
            no_figures=args.no_figures,
            quiet=args.quiet,
            animate=False,
            check_stiffness=args.check_stiffness,
            plant=args.plant,
        )
        return _cmd_paper(ns)
    try:
        sc = avservo.paper_scenario()
        if args.duration is not None:
            sc.duration = args.duration
        res = avservo.simulate(sc, plant=args.plant, check_stiffness=args.check_stiffness)
    except avservo.ConfigError as exc:
        _err(str(exc))
        return _EXIT_USAGE
    except avservo.DivergenceError as exc:
        _err(f"the run diverged at t = {exc.t:g} s: {exc.cause}")
        return _EXIT_FAILED
    if not args.quiet:
        _print_summary("avservo paper scenario (Cheah, Liu, Slotine, Section V)", res, {})
    return _EXIT_OK


def _print_run_summary(res: Any, files: list[Path]) -> None:
    t = res.t
    e = res.point_errors
    late = res.max_error_after(1.0)
    incr = res.lyapunov_increase()
    sc = res.scenario
    kind = "Section IV" if sc.is_chain else "Section III"
    loop = "sampled-data loop" if sc.sampling is not None else "continuous time"
    print(f"avservo scenario '{res.name}' ({kind}, {res.n_points} feature points, {loop})")
    if len(t):
        print(
            f"  {'simulated':<30}{float(t[-1]) - float(t[0]):g} s, {len(t)} samples, {res.q.shape[1]} joints"
        )
    print(f"  {'point':<8}{'final error':>16}{'max after 1 s':>18}")
    for i in range(res.n_points):
        fin = _fmt_num(e[-1, i], "px") if len(t) else "n/a"
        print(f"  {i:<8}{fin:>16}{_fmt_num(late[i], 'px'):>18}")
    if incr <= 0:
        v = "yes (no recorded step increases it)"
    elif incr <= V_TOLERANCE:
        v = f"yes up to round-off (largest step increase {incr:.2g} of V(0), tolerance {V_TOLERANCE:g})"
    else:
        v = f"NO: a step raises V by {incr:.3g} of V(0)"
    print(f"  {'V non-increasing':<30}{v}")
    if len(t):
        print(f"  {'peak torque':<30}{_fmt_num(np.max(np.abs(res.u)), 'N m')}")
    print(f"  {'run time':<30}{_fmt_num(res.wall_time, 's', 3)}")
    for path in files:
        print(f"  {'wrote':<30}{path}")


def _cmd_run(args: argparse.Namespace) -> int:
    import avservo

    try:
        names = avservo.scenarios()
    except RuntimeError as exc:
        _err(str(exc))
        return _EXIT_FAILED
    if args.name not in names:
        _err(f"unknown scenario {args.name!r}: expected one of {', '.join(names)}")
        return _EXIT_USAGE
    if args.camera == "rendered":
        from avservo.rendered import cli_run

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
                "run's summary and writes its --video (use avservo.rendered in Python for the arrays)"
            )
            return _EXIT_USAGE

        try:
            radius = 0.0 if args.hide_arm else 0.012
            return cli_run(args.name, args.duration, args.video, radius, args.quiet, args.plant)
        except (avservo.ConfigError, ImportError, RuntimeError) as exc:
            _err(str(exc))
            return _EXIT_USAGE
    if args.video is not None:
        _err("--video needs --camera rendered")
        return _EXIT_USAGE
    if args.name == "paper":
        return _run_paper(args)
    if args.out is not None and not args.no_figures and (msg := _check_matplotlib()):
        _err(msg)
        return _EXIT_USAGE
    safe = args.name.replace("/", "_")
    try:
        sc = avservo.scenario(args.name)
        if args.duration is not None:
            sc.duration = args.duration
        if args.record_every != 1:
            if not sc.is_chain or sc.sampling is not None or args.plant != "avservo":
                _err(
                    "--record-every applies to the continuous-time chain scenarios; "
                    f"{args.name!r} records every step"
                )
                return _EXIT_USAGE
            from avservo.chain_run import simulate_chain

            res = simulate_chain(sc, record_every=args.record_every, check_stiffness=args.check_stiffness)
        else:
            res = avservo.simulate(sc, plant=args.plant, check_stiffness=args.check_stiffness)
    except avservo.ConfigError as exc:
        _err(str(exc))
        return _EXIT_USAGE
    except avservo.DivergenceError as exc:
        _err(f"the run diverged at t = {exc.t:g} s: {exc.cause}")
        partial = getattr(exc, "partial", None)
        if partial is not None and args.out is not None:
            path = args.out / f"{safe}_partial.npz"
            try:
                args.out.mkdir(parents=True, exist_ok=True)
                partial.save_npz(path)
            except OSError as oexc:
                _err(f"cannot write the partial arrays to {path}: {oexc}")
            else:
                print(
                    f"wrote the {len(partial)} rows recorded before the divergence to {path}", file=sys.stderr
                )
        return _EXIT_FAILED
    files: list[Path] = []
    if args.out is not None:
        try:
            args.out.mkdir(parents=True, exist_ok=True)
            npz = args.out / f"{safe}.npz"
            res.save_npz(npz)
            files.append(npz)
            if not args.no_figures:
                from avservo import plot

                files.extend(plot.save_all(res, args.out, fmt=args.fmt, dpi=args.dpi).values())
        except OSError as exc:
            _err(f"cannot write to {args.out}: {exc}")
            return _EXIT_FAILED
    if not args.quiet:
        _print_run_summary(res, files)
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
        epilog=f"Run '{PROG} COMMAND --help' for the options of a command.",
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
    except KeyboardInterrupt:
        _err("interrupted")
        return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())

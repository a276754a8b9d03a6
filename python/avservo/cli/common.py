"""What every command shares: exit codes, argument types, names, the shared options and
the scenario of a robot file."""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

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


def _positive_float(text: str) -> float:
    value = _finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _nonneg_float(text: str) -> float:
    value = _finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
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
    from .._errors import ConfigError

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


# ------------------------------------------------------------- options shared by the commands

#: The control rate of ``--camera-rate`` (Hz), where the command does not set its own.
CAMERA_CONTROL_RATE_HZ = 1000.0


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
        "the camera, the path, estimates 20 % off and gains designed for the loop that runs "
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
    g.add_argument(
        "--camera-rate",
        type=_positive_float,
        metavar="HZ",
        help="behind a camera sensor of HZ frames/s (0.3 px of noise) in the sampled-data loop at 1 kHz "
        "(compare: at its own rate) "
        "with 16-bit encoders, the gains designed for it: avservo.Sampling(1000, "
        "encoders=Encoders(), camera=CameraSensor(rate_hz=HZ, latency_frames=K))",
    )
    g.add_argument(
        "--latency-frames",
        type=_nonneg_float,
        metavar="K",
        help="with --camera-rate: the camera's latency in frames (default: 1)",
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
    if args.camera_rate is not None:
        # the command's own loop (compare's rate), else 1 kHz, with the camera and encoders
        base = overrides.get("sampling") or avservo.Sampling(control_rate_hz=CAMERA_CONTROL_RATE_HZ)
        frames = 1.0 if args.latency_frames is None else args.latency_frames
        camera = avservo.CameraSensor(rate_hz=args.camera_rate, latency_frames=frames)
        overrides["sampling"] = dataclasses.replace(base, encoders=avservo.Encoders(), camera=camera)
    elif args.latency_frames is not None:
        raise avservo.ConfigError(
            "--latency-frames: only with --camera-rate", "latency_frames", "--camera-rate HZ"
        )
    return avservo.scenario_for(robot, list(args.point), **overrides)


def _uses_file(args: argparse.Namespace) -> bool:
    """Whether the command names the user's own arm; refuses NAME beside it, or neither."""
    from .._errors import ConfigError

    own = args.urdf is not None or args.mjcf is not None
    if own and args.name is not None:
        raise ConfigError(
            f"give either NAME ({args.name!r}) or --urdf/--mjcf, not both", "name", "NAME or --urdf/--mjcf"
        )
    if not own and args.name is None:
        raise ConfigError("expected NAME or --urdf/--mjcf FILE", "name", "NAME or --urdf/--mjcf")
    if not own:
        given = (
            ("--tip", args.tip),
            ("--point", args.point),
            ("--limits", args.limits),
            ("--camera-rate", args.camera_rate is not None),
            ("--latency-frames", args.latency_frames is not None),
        )
        extra = [o for o, v in given if v]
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

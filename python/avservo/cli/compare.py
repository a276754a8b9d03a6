"""``python -m avservo compare NAME``: the paper's controller against the baselines, its table and
figures."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from ..config.baselines import DEFAULT_CONTROLLERS
from .common import (
    _EXIT_FAILED,
    _EXIT_INTERRUPTED,
    _EXIT_OK,
    _EXIT_USAGE,
    _add_output,
    _add_plant,
    _add_robot_file,
    _check_matplotlib,
    _exit_codes_epilog,
    _finite_float,
    _scenario_for_file,
    _uses_file,
    resolve_name,
)
from .output import _err, _progress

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
        controllers, settle_px = DEFAULT_CONTROLLERS, 1.0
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
            controllers, settle_px = DEFAULT_CONTROLLERS, 1.0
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

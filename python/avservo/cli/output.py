"""One run written and summed up: the summary, the progress bar, the partial rows of a stop."""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .common import _EXIT_FAILED, _EXIT_INTERRUPTED, _EXIT_OK, _EXIT_USAGE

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
    from .progress import Progress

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
        from ..plot import FIGURES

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

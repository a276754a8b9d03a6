"""The adaptation's corpus (docs/loop-design.md, "What the adaptation earns"): the paper's
controller against its non-adaptive variants behind the realistic camera, and what its
estimates learn on the default and on the exciting path.

Cases: those of scripts/loop_corpus.py behind its realistic camera (60 frames/s, one frame of
latency, 0.3 px of noise, the velocity filtered at 15 Hz; 1 kHz control, 16-bit encoders):
every chain preset and ``--arms`` random arms, each with its designed gains. For each case:

1. ``paper``, ``no_adaptation`` and ``fixed_depth`` from the same initial estimates: the RMS and
   the final worst-point error (px), and the mean over the last quarter;
2. what the paper's estimates learn (:meth:`avservo.SimResult.summary`): the dynamics and the
   image-Jacobian prediction errors of the first and of the last row's estimates over the run;
   and what the run's frames can teach the image Jacobian and the depth (``frame_fit.fit``: the
   least-squares fit of those estimates to the frames the controller received);
3. for a random arm, the same arm on ``scenario_for(..., path="excite")``.

    OPENBLAS_NUM_THREADS=1 python scripts/adaptation_corpus.py --arms 96 --out out/adaptation.json

prints the tables of docs/loop-design.md (about 10 minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import frame_fit  # noqa: E402
import loop_corpus as lc  # noqa: E402
import numpy as np  # noqa: E402

import avservo  # noqa: E402

#: The realistic camera of the loop corpus.
CAMERA = "60 Hz, 1 frame, 0.3 px"
CONTROLLERS = ("paper", "no_adaptation", "fixed_depth")
#: The learnt quantities of the summary: (start key, end key, label).
LEARNT = (
    ("dynamics_error_start_Nm", "dynamics_error_end_Nm", "dynamics (N m)"),
    ("jacobian_error_start", "jacobian_error_end", "image Jacobian (relative)"),
    ("depth_error_start_m", "depth_error_end_m", "depth (m)"),
)
#: What the frames' fit reports: (start key, fit key, label).
FRAMES = (
    ("jacobian_error_start", "jacobian_error_fit", "image Jacobian (relative)"),
    ("depth_error_start_m", "depth_error_fit_m", "depth (m)"),
)
FRAMES_KEYS = ("residual_px", *(k for a, b, _ in FRAMES for k in (a, b)))


def _errors(res: Any) -> dict[str, float]:
    e = np.asarray(res.image_error)
    return {
        "rms": float(np.sqrt(np.mean(e**2))),
        "final": float(e[-1]),
        "tail": float(e[-len(e) // 4 :].mean()),
    }


def _learnt(res: Any) -> dict[str, float | None]:
    s = res.summary()
    return {k: s.get(k) for a, b, _ in LEARNT for k in (a, b)}


def _run(sc: Any, controller: str, learnt: bool = False) -> dict[str, Any]:
    try:
        res = avservo.simulate(sc, controller=controller)
    except (avservo.ConfigError, avservo.DivergenceError) as e:
        return {"failed": f"{type(e).__name__}: {str(e)[:200]}"}
    out: dict[str, Any] = _errors(res)
    if learnt:
        out["learnt"] = _learnt(res)
        try:
            f = frame_fit.fit(res)
            out["frames"] = {k: f[k] for k in FRAMES_KEYS}
        except ValueError as e:
            out["frames"] = {"failed": str(e)}
    return out


def one(case: tuple[str, Any, str], duration: float) -> dict[str, Any]:
    kind, what, cam = case
    sc, notes = lc._build(kind, what, cam, duration)
    row: dict[str, Any] = {"kind": kind, "what": what if kind == "preset" else list(what), "notes": notes}
    if sc is None:
        return row
    for ctl in CONTROLLERS:
        row[ctl] = _run(sc, ctl, learnt=ctl == "paper")
    if kind == "arm":  # the same arm on the exciting path, its passive modes fixed as above
        ex, ex_notes = lc._build(kind, what, cam, duration, path="excite")
        failed = {"failed": "; ".join(ex_notes)[:200]}
        row["excite"] = _run(ex, "paper", learnt=True) if ex is not None else failed
    return row


def _ok(d: dict[str, Any] | None) -> bool:
    return bool(d) and "failed" not in d


def _ratios(rows: list[dict[str, Any]], key: str, what: str, a: str, b: str) -> str:
    """The cell of a table of ratios ``b / a`` of the runs ``key``'s ``what``: the median, and
    the share of the cases at most 0.5."""
    ratios = [
        r[key][what][b] / r[key][what][a]
        for r in rows
        if _ok(r.get(key)) and r[key].get(what) and r[key][what].get(a) and r[key][what].get(b) is not None
    ]
    if not ratios:
        return "-"
    return f"{np.median(ratios):.2f}; {np.mean(np.asarray(ratios) <= 0.5):.0%} of {len(ratios)}"


def tables(rows: list[dict[str, Any]]) -> str:
    ran = [r for r in rows if all(_ok(r.get(c)) for c in CONTROLLERS)]
    out = [f"{len(rows)} cases behind {CAMERA}; {len(ran)} ran with all three controllers.", ""]
    out += [
        "| the paper's controller against | final error lower | RMS no worse | last quarter lower |",
        "|---|---|---|---|",
    ]
    for other in CONTROLLERS[1:]:
        fin = sum(r["paper"]["final"] < r[other]["final"] for r in ran)
        rms = sum(r["paper"]["rms"] <= r[other]["rms"] for r in ran)
        tail = sum(r["paper"]["tail"] < r[other]["tail"] for r in ran)
        n = max(len(ran), 1)
        out.append(
            f"| `{other}` | {fin} ({100 * fin / n:.0f} %) | {rms} ({100 * rms / n:.0f} %) "
            f"| {tail} ({100 * tail / n:.0f} %) |"
        )
    for what, pairs, head in (
        ("learnt", LEARNT, "learnt (end / start, median; share at most 0.5)"),
        ("frames", FRAMES, "the frames' fit (fit / start, median; share at most 0.5)"),
    ):
        out += ["", f"| {head} | default path | exciting path |", "|---|---|---|"]
        for a, b, label in pairs:
            cells = [_ratios(rows, key, what, a, b) for key in ("paper", "excite")]
            out.append(f"| {label} | {cells[0]} | {cells[1]} |")
    ex = [r for r in rows if _ok(r.get("excite"))]
    if ex:
        fin = np.array([r["excite"]["final"] for r in ex])
        out += [
            "",
            f"Exciting path: {len(ex)} arms ran, final error median {np.median(fin):.2f} px, "
            f"{np.sum(fin < 1)} below 1 px.",
        ]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", type=int, default=96, help="random arms")
    ap.add_argument("--duration", type=float, default=20.0, help="seconds per run")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None, help="write the rows as JSON here")
    a = ap.parse_args(argv)
    rows = lc.run(one, [c for c in lc.cases(a.arms) if c[2] == CAMERA], a.duration, a.workers, a.out)
    print(tables(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The corpus of the loop-aware design and of the stability verdict behind a camera (docs/loop-design.md).

Cases: every chain preset of the core, and seeded random arms (``avservo.random_arm``, each
family, every variant: plain URDF-like, damped by a URDF's ``<dynamics damping>``, geared,
top-heavy), each behind every camera of :data:`CAMERAS` with a 1 kHz controller and 16-bit
encoders (ideal sensors for the plain hold). For each case:

1. **Designed.** ``design_gains`` for that loop (``scenario_for`` for a random arm). A refusal
   is recorded with its message; a refusal that names an armature (a passive mode) has that
   fix applied, as a user would, and the case goes on. Then ``simulate`` with its check: the
   final worst-point error and the largest over the second half. Where the check refuses the
   designed gains (it has the true arm, the design the nominal one), the slower design its
   message names (``design_gains(sc, alpha=...)``) is applied and run, as a user would.
2. **Off design.** The designed gains with the image feedback 30 times stiffer (``kv`` and
   ``kp``), the verdict of the check (``avservo.stiffness.check_stiffness``) against the run
   (``check_stiffness=False``) over :data:`OFF_DURATION`: does the check refuse exactly the
   runs that diverge?

    OPENBLAS_NUM_THREADS=1 python scripts/loop_corpus.py --arms 96 --out out/loop_corpus.json

prints the tables of docs/loop-design.md (about 10 minutes on 2 cores). ``--arms 4
--duration 4`` is the sample tests/test_loop_corpus.py runs.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import avservo  # noqa: E402
from avservo import CameraSensor, Encoders, Sampling  # noqa: E402
from avservo.models.random_arm import VARIANTS, random_arm  # noqa: E402

#: The camera grid: from exact pixels at every 1 ms update to 30 frames/s with two frames of
#: latency and 0.5 px of noise.
CAMERAS: dict[str, Any] = {
    "hold (ideal sensors)": None,
    "1000 Hz, no latency": dict(rate_hz=1000.0, latency=0.0, noise_px=0.0, velocity_cutoff_hz=math.inf),
    "250 Hz, 1 frame, 0.3 px": dict(rate_hz=250.0, latency_frames=1, noise_px=0.3, velocity_cutoff_hz=50.0),
    "60 Hz, 1 frame, 0.3 px": dict(rate_hz=60.0, latency_frames=1, noise_px=0.3, velocity_cutoff_hz=15.0),
    "30 Hz, 2 frames, 0.5 px": dict(rate_hz=30.0, latency_frames=2, noise_px=0.5, velocity_cutoff_hz=8.0),
}
#: The image feedback's stiffening of the off-design case, and its run's length (s).
OFF_FACTOR = 30.0
OFF_DURATION = 2.0
#: Converged: the final worst-point error below FINAL_PX, and below HALF_PX over the second half.
FINAL_PX = 1.0
HALF_PX = 2.0


def sampling(camera: str) -> Sampling:
    spec = CAMERAS[camera]
    if spec is None:
        return Sampling(control_rate_hz=1000.0, substeps=2)
    return Sampling(control_rate_hz=1000.0, substeps=2, camera=CameraSensor(**spec), encoders=Encoders())


def presets() -> list[str]:
    from avservo.presets import comparison_presets

    skip = {"paper", *comparison_presets()}
    return [n for n in avservo.scenarios() if n not in skip]


def cases(arms: int) -> list[tuple[str, Any, str]]:
    """(kind, what, camera): every preset and ``arms`` random arms (variants in turn) behind
    every camera."""
    out: list[tuple[str, Any, str]] = []
    for cam in CAMERAS:
        out += [("preset", name, cam) for name in presets()]
        out += [("arm", (seed, VARIANTS[seed % len(VARIANTS)]), cam) for seed in range(arms)]
    return out


_ARMATURE = re.compile(r"armature=\{'([^']+)': ([0-9.eE+-]+)\}")
_SUBSTEPS = re.compile(r"sampling\.substeps >= (\d+)")
_SLOWER = re.compile(r"design_gains\(sc, alpha=([0-9.eE+-]+)\)")


def _build(kind: str, what: Any, cam: str, duration: float, path: str = "circle") -> tuple[Any, list[str]]:
    """The designed scenario and the notes of its design (refusals, fixes applied); ``path`` is
    scenario_for's for a random arm."""
    notes: list[str] = []
    arm = None
    if kind == "arm":
        arm = random_arm(int(what[0]), variant=what[1])
    smp = sampling(cam)
    for _ in range(2 + (arm.dof if arm is not None else 0)):  # a passive mode per joint at most
        try:
            if arm is not None:
                sc = avservo.scenario_for(
                    arm, ["flange"], duration=duration, sampling=smp, seed=int(what[0]), path=path
                )
            else:
                sc = avservo.scenario(what)
                sc.duration = duration
                sc.sampling = smp
                sc.gains = avservo.design_gains(sc)
            return sc, notes
        except avservo.ConfigError as e:
            m, sub = _ARMATURE.search(str(e)), _SUBSTEPS.search(str(e))
            if arm is not None and m is not None:
                name, value = m.group(1), float(m.group(2))
                arm.joints[arm.joint_names.index(name)].armature += value
                notes.append(f"passive mode of {name}: armature +{value:.3g} kg m^2 applied")
            elif sub is not None:
                smp.substeps = int(sub.group(1))
                notes.append(f"passive mode: substeps {smp.substeps} applied")
            else:
                notes.append(f"refused: {e}")
                return None, notes
    return None, notes


def _run(sc: Any, check: bool) -> dict[str, Any]:
    try:
        res = avservo.simulate(sc, check_stiffness=check)
    except avservo.ConfigError as e:
        fix = _SLOWER.search(str(e))
        return {"refused": True, "cause": str(e)[:300], "alpha_fix": float(fix.group(1)) if fix else None}
    except avservo.DivergenceError as e:
        return {"refused": False, "diverged": float(e.t), "cause": str(e.cause)[:200]}
    err = np.asarray(res.image_error)
    half = err[len(err) // 2 :]
    return {"refused": False, "diverged": None, "final": float(err[-1]), "half": float(half.max())}


def one(case: tuple[str, Any, str], duration: float) -> dict[str, Any]:
    kind, what, cam = case
    t0 = time.perf_counter()
    row: dict[str, Any] = {"kind": kind, "what": what if kind == "preset" else list(what), "camera": cam}
    sc, notes = _build(kind, what, cam, duration)
    row["notes"] = notes
    if sc is None:
        row["designed"] = None
        return row
    g = sc.gains
    row["alpha"] = float(g.alpha)
    row["designed"] = _run(sc, True)
    fix = row["designed"].get("alpha_fix")
    if fix is not None:
        # the refusal of designed gains names a slower image loop: applied, as a user would
        try:
            sc.gains = avservo.design_gains(sc, alpha=fix)
        except avservo.ConfigError as e:
            notes.append(f"refused: {e}")
        else:
            notes.append(f"refused before the run: design_gains(sc, alpha={fix:g}) applied")
            g = sc.gains
            row["alpha"] = float(g.alpha)
            row["designed"] = _run(sc, True)
    off = sc.copy()
    off.duration = min(duration, OFF_DURATION)
    off.gains = type(g)(**{**g.__dict__, "kv": float(g.kv) * OFF_FACTOR, "kp": float(g.kp) * OFF_FACTOR})
    try:
        avservo.stiffness.check_stiffness(off)
        refused = False
    except avservo.ConfigError:
        refused = True
    run = _run(off, False)
    row["off"] = {"refused": refused, "diverged": run.get("diverged")}
    row["seconds"] = time.perf_counter() - t0
    return row


def converged(d: dict[str, Any] | None) -> bool:
    return (
        bool(d)
        and not d.get("refused")
        and d.get("diverged") is None
        and d["final"] < FINAL_PX
        and d["half"] < HALF_PX
    )


def tables(rows: list[dict[str, Any]]) -> str:
    out = [
        "| camera | cases | converged | refused before the run | diverged "
        "| not converged (final / 2nd half max, px) |",
        "|---|---|---|---|---|---|",
    ]
    for cam in CAMERAS:
        rs = [r for r in rows if r["camera"] == cam]
        ok = sum(converged(r["designed"]) for r in rs)
        ref = sum(1 for r in rs if r["designed"] is None or r["designed"].get("refused"))
        div = sum(1 for r in rs if r["designed"] and r["designed"].get("diverged") is not None)
        bad = [
            r
            for r in rs
            if r["designed"] and not r["designed"].get("refused") and r["designed"].get("diverged") is None
        ]
        bad = [r for r in bad if not converged(r["designed"])]
        worst = ", ".join(
            f"{r['what'] if r['kind'] == 'preset' else 'arm ' + str(r['what'][0]) + ' ' + r['what'][1]}"
            f" {r['designed']['final']:.2f} / {r['designed']['half']:.2f}"
            for r in sorted(bad, key=lambda r: -r["designed"]["final"])[:3]
        )
        out.append(
            f"| {cam} | {len(rs)} | {ok} | {ref} | {div} | {len(bad)}{': ' + worst if worst else ''} |"
        )
    fixed = sum(1 for r in rows if any("armature" in n and "applied" in n for n in r["notes"]))
    finer = sum(1 for r in rows if any("substeps" in n and "applied" in n for n in r["notes"]))
    slower = sum(1 for r in rows if any("alpha=" in n and "applied" in n for n in r["notes"]))
    out.append("")
    out.append(
        f"Passive modes refused before the design and fixed as the refusal says: {fixed} cases by "
        f"the named armature, {finer} by the named substeps. Designed gains refused by the check "
        f"and designed again with the slower image loop the refusal names: {slower} cases."
    )
    # the verdict against the runs: the designed case (the check passed or refused) and off design
    agree = total = early = 0
    for r in rows:
        d = r["designed"]
        if d is not None:
            total += 1
            agree += int(d.get("refused") or d.get("diverged") is None)
            early += int(not d.get("refused") and d.get("diverged") is not None and d["diverged"] < 1.0)
        o = r.get("off")
        if o is not None:
            total += 1
            agree += int(o["refused"] == (o["diverged"] is not None))
    out.append(
        f"Verdict against the run: {agree} of {total} agree ({100.0 * agree / max(total, 1):.1f} %); "
        f"runs that passed the check and diverged in their first second: {early}."
    )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", type=int, default=96, help="random arms per camera")
    ap.add_argument("--duration", type=float, default=10.0, help="seconds per designed run")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None, help="write the rows as JSON here")
    a = ap.parse_args(argv)
    rows = run(one, cases(a.arms), a.duration, a.workers, a.out, chunksize=2)
    print(tables(rows))
    return 0


def run(
    fn: Any, todo: list[Any], duration: float, workers: int, out: Path | None, chunksize: int = 1
) -> list[dict[str, Any]]:
    """``fn(case, duration)`` for every case, in order, on ``workers`` processes; the rows as
    JSON to ``out`` when given (the corpus scripts' one runner)."""
    t0 = time.perf_counter()
    if workers > 1:
        import functools
        from multiprocessing import get_context

        with get_context("spawn").Pool(workers) as pool:
            rows = list(pool.imap(functools.partial(fn, duration=duration), todo, chunksize=chunksize))
    else:
        rows = [fn(c, duration) for c in todo]
    print(f"{len(rows)} cases in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    raise SystemExit(main())

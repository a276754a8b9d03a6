"""Measure the stiffness check and the gain design of avservo.scenario_for on random arms.

For every arm of avservo.random_arm (seeded; 6- and 7-joint chains with the masses, inertias
and link lengths of real arms, no armature), with 1, 2 or 3 feature points on the flange:

- ``default``: ``scenario_for(arm, points, seed=k)`` as it comes. The check's verdict
  (``avservo.stiffness.stiffness``), then a 20 s run with the check off: does it diverge; does
  it converge (image error below 1 px over the second half, V never increasing: its largest
  step-to-step increase at most 1e-9 V(0), the test suite's rounding allowance);
- ``preset``: the same scenario with the 6-joint presets' gains, ``ChainGains()`` (what a user
  copying a preset gets): verdict, and a 5 s run;
- ``stiff``: the designed gains with Kv, Kp and K_s multiplied by F, log-uniform in [1, 30]
  (so the fast mode spans both sides of the limit): verdict, and a 5 s run;
- ``sampled``: the sampled-data loop at 1 kHz (ideal sensors, zero-order hold), gains designed
  for it and multiplied by F, log-uniform in [1, 10]: verdict, and a 5 s run.

The check agrees with a run when it refuses it and the run diverges, or passes it and the run
does not diverge. For every refused run, the step (or control rate) the message suggests is
tried for 1 s. Results: one JSON line per run, then a summary (``--out``).

    OPENBLAS_NUM_THREADS=1 python scripts/stiffness_study.py --arms 200 --out out/stiffness.jsonl

Takes about half an hour for 200 arms on one core (the README's numbers: --arms 200, seed 0).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import avservo  # noqa: E402
from avservo.design.stiffness import stiffness  # noqa: E402
from avservo.models.random_arm import random_arm  # noqa: E402

V_RTOL = 1e-9
OFFSETS = [(0.0, 0.0, 0.03), (0.06, 0.0, 0.03), (0.0, 0.06, 0.03)]


def arm_and_points(k: int, seed: int) -> tuple[Any, list[Any], np.random.Generator]:
    rng = np.random.default_rng([seed, k])
    arm = random_arm(rng)
    arm.name = f"random-{k}"
    m = int(rng.choice([1, 1, 1, 2, 3]))
    return arm, [avservo.FeaturePoint("flange", OFFSETS[i]) for i in range(m)], rng


def run(sc: Any, duration: float) -> dict[str, Any]:
    sc = sc.copy()
    sc.duration = duration
    t0 = time.perf_counter()
    try:
        res = avservo.simulate(sc, check_stiffness=False)
    except avservo.DivergenceError as e:
        return {"diverged": e.t, "cause": e.cause.split(";")[0], "wall": time.perf_counter() - t0}
    return {
        "diverged": None,
        "err_2nd_half": float(res.max_error_after(duration / 2).max()),
        "V_increase": float(res.lyapunov_increase()),
        "peak_torque": float(np.abs(res.u).max()),
        "wall": time.perf_counter() - t0,
    }


def verdict(sc: Any) -> dict[str, Any]:
    t0 = time.perf_counter()
    rep = stiffness(sc)
    return {
        "stiff": bool(rep.stiff),
        "ratio": rep.ratio,
        "mode": abs(rep.mode),
        "block": rep.block,
        "pilot_diverged": rep.pilot_diverged,
        "first_steps_diverged": rep.first_steps_diverged,
        "critical_step": rep.critical_step,
        "suggested_step": rep.suggested_step(),
        "check_wall": time.perf_counter() - t0,
    }


def study(k: int, seed: int, duration: float, short: float) -> list[dict[str, Any]]:
    arm, pts, rng = arm_and_points(k, seed)
    base = {"arm": k, "n": arm.dof, "m": len(pts)}
    t0 = time.perf_counter()
    try:
        sc = avservo.scenario_for(arm, pts, seed=k, duration=duration)
    except avservo.ConfigError as e:
        return [{**base, "set": "default", "setup_error": str(e)}]
    base["setup_wall"] = time.perf_counter() - t0
    out = []
    factor = float(math.exp(rng.uniform(0.0, math.log(30.0))))
    stiff_gains = sc.gains.__class__(**vars(sc.gains))
    for f in ("kv", "kp", "k_s"):
        setattr(stiff_gains, f, (np.asarray(getattr(sc.gains, f), dtype=float) * factor).tolist())
    sampled = sc.copy()
    sampled.sampling = avservo.Sampling(control_rate_hz=1000.0, substeps=2)
    zoh_factor = float(math.exp(rng.uniform(0.0, math.log(10.0))))
    zoh_gains = avservo.design_gains(sampled)
    for f in ("kv", "kp", "k_s"):
        setattr(zoh_gains, f, (np.asarray(getattr(zoh_gains, f), dtype=float) * zoh_factor).tolist())
    cases = [
        ("default", sc, sc.gains, duration),
        ("preset", sc, avservo.ChainGains(), short),
        ("stiff", sc, stiff_gains, short),
        ("sampled", sampled, zoh_gains, short),
    ]
    for name, base_sc, gains, dur in cases:
        s = base_sc.copy()
        s.gains = gains
        row = {**base, "set": name, **verdict(s), **run(s, dur)}
        if name == "stiff":
            row["factor"] = factor
        if name == "sampled":
            row["factor"] = zoh_factor
        if row["stiff"]:
            fix = s.copy()
            h = row["suggested_step"]
            if fix.sampling is not None:
                fix.sampling.control_rate_hz = 1.0 / h
            else:
                fix.dt = h
            row["fix"] = run(fix, min(1.0, dur)) if h >= 1e-6 else {"diverged": None, "skipped": True}
        row["agree"] = row["stiff"] == (row["diverged"] is not None)
        if name == "default":
            row["converged"] = (
                row["diverged"] is None and row["err_2nd_half"] < 1.0 and row["V_increase"] <= V_RTOL
            )
        out.append(row)
    return out


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    s: dict[str, Any] = {}
    setup_err = [r for r in rows if "setup_error" in r]
    s["arms"] = len({r["arm"] for r in rows})
    s["setup_errors"] = len(setup_err)
    ok = [r for r in rows if "setup_error" not in r]
    for name in ("default", "preset", "stiff", "sampled"):
        rs = [r for r in ok if r["set"] == name]
        if not rs:
            continue
        d = {
            "runs": len(rs),
            "agree": sum(r["agree"] for r in rs),
            "refused": sum(r["stiff"] for r in rs),
            "refused_and_diverged": sum(r["stiff"] and r["diverged"] is not None for r in rs),
            "passed_and_diverged": sum((not r["stiff"]) and r["diverged"] is not None for r in rs),
            "refused_and_ran": sum(r["stiff"] and r["diverged"] is None for r in rs),
            "fix_ran": sum(
                1 for r in rs if r["stiff"] and r["fix"]["diverged"] is None and "skipped" not in r["fix"]
            ),
            "fix_skipped": sum(1 for r in rs if r["stiff"] and "skipped" in r["fix"]),
        }
        d["agreement"] = d["agree"] / len(rs)
        if name == "default":
            d["converged"] = sum(r["converged"] for r in rs)
            d["convergence"] = d["converged"] / len(rs)
            errs = [r["err_2nd_half"] for r in rs if r["diverged"] is None]
            d["err_2nd_half_px"] = {
                "median": float(np.median(errs)) if errs else None,
                "p95": float(np.percentile(errs, 95)) if errs else None,
                "max": float(np.max(errs)) if errs else None,
            }
            d["ratio_max"] = max(r["ratio"] for r in rs)
            d["peak_torque_median_Nm"] = float(
                np.median([r["peak_torque"] for r in rs if r["diverged"] is None])
            )
        s[name] = d
    allr = [r for r in ok]
    s["overall_agreement"] = sum(r["agree"] for r in allr) / max(len(allr), 1)
    s["check_wall_median_s"] = float(np.median([r["check_wall"] for r in allr])) if allr else None
    return s


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--arms", type=int, default=200)
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--short", type=float, default=5.0)
    ap.add_argument("--out", type=Path, default=Path("out/stiffness_study.jsonl"))
    a = ap.parse_args(argv)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    with a.out.open("w") as f:
        for k in range(a.first, a.first + a.arms):
            for r in study(k, a.seed, a.duration, a.short):
                rows.append(r)
                f.write(json.dumps(r) + "\n")
                f.flush()
            done = k - a.first + 1
            if done % 10 == 0:
                print(f"{done} arms", json.dumps(summary(rows)), file=sys.stderr, flush=True)
        s = summary(rows)
        f.write(json.dumps({"summary": s}) + "\n")
    print(json.dumps(s, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

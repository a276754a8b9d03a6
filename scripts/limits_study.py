"""Measure the torque peak of avservo.scenario_for against the actuators' limits (docs/limits.md).

1. The vendor UR5 URDF (tests/data/ur5.urdf, efforts 150, 150, 150, 28, 28, 28 N m), one point
   at ``tool0``, 20 s runs of ``scenario_for`` with:
   - the defaults (the path starts 40 px from the initial image);
   - ``limits=True`` (the path starts at the initial image, its speed scaled so that u(0) is at
     most half of each effort);
   - lower gains through the design options (``design={"safety": s}``);
   - the sampled-data loop at 1 kHz behind ``Actuators.from_robot(robot)`` (saturation), and
     behind actuators of 0.3 and 0.1 times the efforts;
   each: peak |u_i| / effort_i (and at t = 0), the time of the peak, the final image error, the
   largest error over the last 10 s, the saturation fraction.
2. Random arms (``avservo.random_arm``, as scripts/stiffness_study.py draws them): 5 s runs of
   the defaults and of ``limits=True``, peak |u_i| against proxy limits, since a random arm has
   no vendor: the UR5's efforts for the 6-joint families, the Panda's (87 x 4, 12 x 3 N m) for
   the 7-joint one. With ``limits=True`` the proxy efforts are the arm's ``Joint.effort``.

    OPENBLAS_NUM_THREADS=1 python scripts/limits_study.py --arms 100 --arm-duration 20 --out out/limits.json

(docs/limits.md's numbers; about 20 minutes on one shared core.)
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import avservo  # noqa: E402
from avservo import Actuators, Sampling, SerialChain  # noqa: E402
from avservo.models.random_arm import random_arm  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
UR5 = ROOT / "tests" / "data" / "ur5.urdf"
OFFSETS = [(0.0, 0.0, 0.03), (0.06, 0.0, 0.03), (0.0, 0.06, 0.03)]
PROXY = {6: [150.0, 150.0, 150.0, 28.0, 28.0, 28.0], 7: [87.0] * 4 + [12.0] * 3}


def measure(sc: Any, effort: np.ndarray) -> dict[str, Any]:
    t0 = time.perf_counter()
    try:
        res = avservo.simulate(sc, check_stiffness=False)
    except avservo.DivergenceError as e:
        return {"diverged": str(e)[:120]}
    u = np.abs(np.asarray(res.u))
    ratio = u / effort
    t = np.asarray(res.t)
    d = (np.asarray(res.x) - np.asarray(res.x_d)).reshape(len(t), -1, 2)
    e = np.linalg.norm(d, axis=2).max(axis=1)  # the worst point's image error (px)
    out = {
        "peak_ratio": ratio.max(axis=0).round(3).tolist(),
        "peak_ratio_max": float(ratio.max()),
        "ratio_t0": ratio[0].round(3).tolist(),
        "t_peak": float(t[int(np.argmax(ratio.max(axis=1)))]),
        "initial_error_px": float(e[0]),
        "final_error_px": float(e[-1]),
        "max_error_second_half_px": float(e[t >= t[-1] / 2].max()),
        "seconds": round(time.perf_counter() - t0, 1),
    }
    if getattr(res, "saturation", None) is not None:
        out["saturation"] = np.asarray(res.saturation).round(4).tolist()
    return out


def ur5_study(duration: float) -> dict[str, Any]:
    robot = SerialChain.from_urdf(UR5)
    effort = robot.effort_limits
    cases: dict[str, dict[str, Any]] = {
        "default": {},
        "limits=True": {"limits": True},
        "initial_error=0": {"initial_error": 0.0},
        "safety=0.05": {"design": {"safety": 0.05}},
        "safety=0.01": {"design": {"safety": 0.01}},
        "sampled 1 kHz, no limits": {"sampling": Sampling(control_rate_hz=1000.0)},
        "sampled 1 kHz, Actuators.from_robot": {
            "sampling": Sampling(control_rate_hz=1000.0, actuators=Actuators.from_robot(robot))
        },
        "sampled 1 kHz, limits=True": {"sampling": Sampling(control_rate_hz=1000.0), "limits": True},
    }
    for f in (0.3, 0.1):  # weaker actuators: what saturation does when it binds longer
        act = Actuators(max_torque=[f * e for e in effort])
        cases[f"sampled 1 kHz, {f} x efforts"] = {"sampling": Sampling(control_rate_hz=1000.0, actuators=act)}
    out = {}
    for name, kw in cases.items():
        try:
            sc = avservo.scenario_for(robot, ["tool0"], duration=duration, **kw)
        except avservo.ConfigError as e:  # the design refuses actuators that cannot hold the arm
            out[name] = {"refused": str(e)[:200]}
            print(name, json.dumps(out[name]), flush=True)
            continue
        out[name] = measure(sc, effort)  # ratios to the vendor efforts
        print(name, json.dumps(out[name]), flush=True)
    return out


def random_study(arms: int, seed: int, duration: float) -> list[dict[str, Any]]:
    rows = []
    for k in range(arms):
        rng = np.random.default_rng([seed, k])
        arm = random_arm(rng)
        m = int(rng.choice([1, 1, 1, 2, 3]))
        pts = [avservo.FeaturePoint("flange", OFFSETS[i]) for i in range(m)]
        for j, e in zip(arm.joints, PROXY[arm.dof], strict=True):
            j.effort = e
        row: dict[str, Any] = {"arm": k, "name": arm.name, "dof": arm.dof, "points": m}
        for name, kw in (("default", {}), ("limits=True", {"limits": True})):
            try:
                sc = avservo.scenario_for(arm, pts, seed=k, duration=duration, **kw)
            except avservo.ConfigError as e:
                row[name] = {"refused": str(e)[:120]}
                continue
            row[name] = measure(sc, arm.effort_limits)
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out = {}
    for name in ("default", "limits=True"):
        ok = [r[name] for r in rows if "peak_ratio_max" in r.get(name, {})]
        peak = np.array([r["peak_ratio_max"] for r in ok])
        conv = np.array([r["max_error_second_half_px"] < 1.0 for r in ok])
        out[name] = {
            "runs": len(ok),
            "diverged_or_refused": len(rows) - len(ok),
            "peak_ratio_median": float(np.median(peak)) if len(ok) else None,
            "peak_ratio_p90": float(np.quantile(peak, 0.9)) if len(ok) else None,
            "peak_ratio_max": float(peak.max()) if len(ok) else None,
            "within_limits": int((peak <= 1.0).sum()),
            "peak_at_t0": int(sum(r["t_peak"] == 0.0 for r in ok)),
            "below_1px_second_half": int(conv.sum()),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--arms", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float, default=20.0, help="UR5 runs (s)")
    ap.add_argument("--arm-duration", type=float, default=5.0, help="random-arm runs (s)")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    result = {"ur5": ur5_study(a.duration)}
    rows = random_study(a.arms, a.seed, a.arm_duration)
    result["random_arms"] = {"rows": rows, "summary": summary(rows)}
    print(json.dumps(result["random_arms"]["summary"], indent=1))
    if a.out is not None:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()

"""Regenerates docs/rendered-camera-results.md and docs/rendered_detection_error.png: ideal
pixels, the Gaussian-noise camera and the rendered camera on the paper's scenario and on
ur5-triangle; the detection error over a run, against marker size and speed; the cost per frame.

    MUJOCO_GL=egl python scripts/rendered_study.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np

import avservo
from avservo.presets import realistic_paper_scenario
from avservo.rendered import RenderedFrames, detect

DOCS = Path(__file__).resolve().parent.parent / "docs"


def paper(camera):
    sc = realistic_paper_scenario()
    sc.sampling.camera = camera
    return sc


def ur5(camera):
    sc = avservo.scenario("ur5-triangle")
    sc.sampling = avservo.Sampling(control_rate_hz=1000, camera=camera, encoders=avservo.Encoders(), seed=1)
    sc.gains = avservo.design_gains(sc)
    return sc


def cameras(marker):
    timing = {"rate_hz": 60.0, "latency_frames": 1, "velocity_cutoff_hz": 20.0}
    return {
        "ideal pixels": None,
        "Gaussian 0.3 px": avservo.CameraSensor(noise_px=0.3, **timing),
        "rendered": avservo.RenderedCamera(marker=marker, **timing),
    }


def errors(res):
    e = np.linalg.norm((np.asarray(res.x) - np.asarray(res.x_d)).reshape(len(res.t), -1, 2), axis=2)
    return e.max(axis=1)


def settling(t, e, band=5.0):
    out = np.flatnonzero(e > band)
    return 0.0 if len(out) == 0 else (float(t[out[-1] + 1]) if out[-1] + 1 < len(t) else float("nan"))


def run_table(duration):
    rows, logs = [], {}
    cases = [
        ("paper", paper, avservo.Marker(radius=0.04), {}),
        ("ur5-triangle", ur5, avservo.Marker(radius=0.01), {"arm_radius": 0.0}),
        ("ur5-triangle, arm drawn", ur5, avservo.Marker(radius=0.01), {}),
    ]
    for name, make, marker, extra in cases:
        for label, cam in cameras(marker).items():
            if name.endswith("drawn") and label != "rendered":
                continue
            if isinstance(cam, avservo.RenderedCamera):
                for k, v in extra.items():
                    setattr(cam, k, v)
            sc = make(cam)
            sc.duration = duration
            t0 = time.perf_counter()
            note = ""
            try:
                res = avservo.simulate(sc)
            except avservo.DivergenceError as err:
                res, note = err.partial, err.cause
            wall = time.perf_counter() - t0
            e = errors(res)
            last = res.t >= res.t[-1] - 2.0
            rows.append(
                (
                    name,
                    label,
                    float(np.sqrt(np.mean(e[last] ** 2))),
                    float(e[-1]),
                    settling(res.t, e),
                    wall,
                    float(res.t[-1]),
                    note,
                )
            )
            if label == "rendered":
                logs[name] = res.detections
            print(rows[-1])
    return rows, logs


def size_speed(quick):
    """Detection error of the paper's marker against its radius and the arm's speed: frames
    rendered along the paper's desired motion (a recorded ideal run), the error of each frame's
    detection against the true projection of the sphere's centre."""
    sc = paper(None)
    sc.duration = 4.0
    res = avservo.simulate(sc)
    step = 40 if quick else 10
    q, x = res.q[::step], np.asarray(res.x).reshape(len(res.t), 2)[::step]
    xdot = np.asarray(res.xdot).reshape(len(res.t), 2)[::step]
    out = []
    for radius in (0.01, 0.02, 0.04, 0.08):
        src = RenderedFrames(sc, avservo.RenderedCamera(marker=avservo.Marker(radius=radius)))
        try:
            errs, areas, speed = [], [], []
            for qi, xi, vi in zip(q, x, xdot, strict=True):
                cen, found, area, _ = detect(src.image(qi), src.colors)
                if found[0]:
                    errs.append(src.to_pixels(cen)[0] - xi)
                    areas.append(area[0])
                    speed.append(np.linalg.norm(vi))
            errs, speed = np.array(errs), np.array(speed)
            fast = speed > np.median(speed)
            out.append(
                {
                    "radius": radius,
                    "area": float(np.mean(areas)),
                    "bias": errs.mean(axis=0),
                    "spread": errs.std(axis=0),
                    "found": len(errs) / len(q),
                    "rms_slow": float(np.sqrt(np.mean(np.sum(errs[~fast] ** 2, axis=1)))),
                    "rms_fast": float(np.sqrt(np.mean(np.sum(errs[fast] ** 2, axis=1)))),
                    "median_speed": float(np.median(speed)),
                }
            )
        finally:
            src.close()
        print(out[-1])
    return out


def frame_cost():
    out = {}
    for name, sc, marker in (
        ("paper (800 x 800)", paper(None), avservo.Marker(radius=0.04)),
        ("ur5-triangle (640 x 480)", ur5(None), avservo.Marker(radius=0.01)),
    ):
        src = RenderedFrames(sc, avservo.RenderedCamera(marker=marker))
        q0 = np.asarray(sc.q0, float)
        img = src.image(q0)
        n = 50
        t0 = time.perf_counter()
        for _ in range(n):
            img = src.image(q0)
        t1 = time.perf_counter()
        for _ in range(n):
            detect(img, src.colors)
        t2 = time.perf_counter()
        src.close()
        out[name] = ((t1 - t0) / n * 1e3, (t2 - t1) / n * 1e3)
    return out


def figure(logs, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(logs), 1, figsize=(8, 2.6 * len(logs)), sharex=True, squeeze=False)
    for ax, (name, log) in zip(axes[:, 0], logs.items(), strict=True):
        err = np.linalg.norm(log.error, axis=2)
        for i in range(err.shape[1]):
            ax.plot(log.t, np.where(log.found[:, i], err[:, i], np.nan), lw=0.8, label=f"point {i}")
        ax.set_ylabel("|detected - true| (px)")
        ax.set_title(f"{name}: detection error per frame")
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="5 s runs and fewer frames (a smoke test)")
    args = ap.parse_args()
    duration = 5.0 if args.quick else 20.0
    rows, logs = run_table(duration)
    sizes = size_speed(args.quick)
    cost = frame_cost()
    figure(logs, DOCS / "rendered_detection_error.png")
    lines = [
        "# Rendered camera: results",
        "",
        f"Generated by `scripts/rendered_study.py` ({duration:g} s runs; {platform.machine()}, "
        f"{os.cpu_count()} cores, MUJOCO_GL={os.environ.get('MUJOCO_GL')}). Cameras at 60 frames/s with one "
        "frame of latency and a 20 Hz velocity filter. The paper's scenario runs the realistic preset's "
        "gains, controller at 1 kHz; ur5-triangle runs `avservo.design_gains` at 1 kHz. "
        "Image error: the worst "
        "point's |x - x_d|; RMS over the last 2 s; settling: the last time it is above 5 px.",
        "",
        "| scenario | camera | RMS last 2 s (px) | final (px) | settling (s) | wall (s) | ran to (s) "
        "| stopped |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, label, rms, fin, st, wall, tend, note in rows:
        lines.append(
            f"| {name} | {label} | {rms:.3f} | {fin:.3f} | {st:.2f} | {wall:.2f} | {tend:.2f} | {note} |"
        )
    lines += [
        "",
        "## Detection error over the rendered runs",
        "",
        "| scenario | frames | bias u, v (px) | spread u, v (px) | RMS (px) | max (px) | lost point-frames |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, log in logs.items():
        s = log.stats()
        lines.append(
            f"| {name} | {s['frames']} | {s['bias_px'][0]:+.3f}, {s['bias_px'][1]:+.3f} | "
            f"{s['spread_px'][0]:.3f}, {s['spread_px'][1]:.3f} | {s['rms_px']:.3f} | {s['max_px']:.2f} | "
            f"{100 * s['lost_fraction']:.2f} % |"
        )
    lines += [
        "",
        "![detection error against time](rendered_detection_error.png)",
        "",
        "## Against marker size and speed (the paper's arm, frames along an ideal run's first 4 s)",
        "",
        "| radius (m) | mean area (px) | found | bias u, v (px) | spread u, v (px) | RMS slow (px) "
        "| RMS fast (px) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in sizes:
        lines.append(
            f"| {r['radius']:.2f} | {r['area']:.0f} | {100 * r['found']:.0f} % | {r['bias'][0]:+.3f}, "
            f"{r['bias'][1]:+.3f} | {r['spread'][0]:.3f}, {r['spread'][1]:.3f} | {r['rms_slow']:.3f} | "
            f"{r['rms_fast']:.3f} |"
        )
    lines += [
        "",
        f"Slow/fast: below/above the median image speed ({sizes[0]['median_speed']:.0f} px/s). "
        "The renderer draws an instant (no motion blur), so speed enters only through where the marker is.",
        "",
        "## Cost per frame",
        "",
        "| scene | render (ms) | detect (ms) |",
        "|---|---|---|",
    ]
    for name, (r, d) in cost.items():
        lines.append(f"| {name} | {r:.1f} | {d:.2f} |")
    (DOCS / "rendered-camera-results.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()

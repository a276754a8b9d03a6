"""Regenerates docs/rendered-camera-results.md and docs/rendered_detection_error.png: ideal
pixels, the Gaussian-noise camera and the rendered camera on the paper's scenario and on
ur5-triangle; the detection error over a run, against marker size and speed; the cost per frame.

    MUJOCO_GL=egl python scripts/rendered_study.py [--quick]
    MUJOCO_GL=egl python scripts/rendered_study.py --figure-only   # the figure, from the rendered runs

``--figure-only`` redraws docs/rendered_detection_error.png alone (the rendered runs only, the
same seeds), leaving the results page and its measured timings as they are.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time
from pathlib import Path

import numpy as np

import avservo
from avservo.presets import realistic_paper_scenario
from avservo.vision import RenderedFrames, detect

DOCS = Path(__file__).resolve().parent.parent / "docs"


def paper(camera):
    sc = realistic_paper_scenario()
    sc.sampling.camera = camera
    if camera is None:  # exact pixels: nothing to predict, no frames to learn from
        sc.gains = dataclasses.replace(sc.gains, image_prediction="none", composite=0.0)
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


def run_table(duration, rendered_only=False):
    """The rows of the results table, and the detection log of each rendered run with why and
    when it stopped: name -> (log, cause or "", end time)."""
    rows, logs = [], {}
    cases = [
        ("paper", paper, avservo.Marker(radius=0.04), {}),
        ("ur5-triangle", ur5, avservo.Marker(radius=0.01), {"arm_radius": 0.0}),
        ("ur5-triangle, arm drawn", ur5, avservo.Marker(radius=0.01), {}),
    ]
    for name, make, marker, extra in cases:
        for label, cam in cameras(marker).items():
            if (name.endswith("drawn") or rendered_only) and label != "rendered":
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
            core = float(res.wall_time)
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
                    core,
                    float(res.t[-1]),
                    note,
                )
            )
            if label == "rendered":
                logs[name] = (res.detections, note, float(res.t[-1]))
            print(rows[-1])
    return rows, logs


def size_speed(quick):
    """Detection error of the paper's marker against its radius, the image speed and the
    exposure (motion blur): frames rendered along the realistic preset's first 3 s (its fast
    transient), the error of each detection against the true projection of the sphere's centre
    at the frame's time."""
    sc = paper(avservo.CameraSensor(rate_hz=60.0, latency_frames=1, noise_px=0.3, velocity_cutoff_hz=20.0))
    sc.duration = 3.0
    res = avservo.simulate(sc)
    step = 40 if quick else 10
    q, qd = res.q[::step], res.qd[::step]
    x = np.asarray(res.x).reshape(len(res.t), 2)[::step]
    speed = np.linalg.norm(np.asarray(res.xdot).reshape(len(res.t), 2)[::step], axis=1)
    bins = [(0.0, 100.0), (100.0, 500.0), (500.0, np.inf)]
    out = []
    cases = [(r, 0.0) for r in (0.01, 0.02, 0.04, 0.08)] + [(0.04, e) for e in (1 / 240, 1 / 120)]
    for radius, exposure in cases:
        cam = avservo.RenderedCamera(marker=avservo.Marker(radius=radius), exposure=exposure, arm_radius=0.0)
        src = RenderedFrames(sc, cam)
        try:
            errs, areas, ok = [], [], []
            for qi, qdi, xi in zip(q, qd, x, strict=True):
                cen, found, area, _ = detect(src.image(qi, qdi), src.colors)
                ok.append(bool(found[0]))
                errs.append(src.to_pixels(cen)[0] - xi)
                areas.append(area[0])
            errs, ok = np.array(errs), np.array(ok)
            row = {
                "radius": radius,
                "exposure": exposure,
                "area": float(np.mean(np.array(areas)[ok])),
                "bias": errs[ok].mean(axis=0),
                "spread": errs[ok].std(axis=0),
                "found": float(ok.mean()),
            }
            for lo, hi in bins:
                sel = ok & (speed >= lo) & (speed < hi)
                n = np.linalg.norm(errs[sel], axis=1)
                row[(lo, hi)] = (float(np.sqrt(np.mean(n**2))) if sel.any() else float("nan"), int(sel.sum()))
            out.append(row)
        finally:
            src.close()
        print(out[-1])
    return out, bins


def frame_cost():
    out = {}
    for name, sc, marker in (
        ("paper", paper(None), avservo.Marker(radius=0.04)),
        ("ur5-triangle", ur5(None), avservo.Marker(radius=0.01)),
    ):
        src = RenderedFrames(sc, avservo.RenderedCamera(marker=marker))
        q0 = np.asarray(sc.q0, float)
        img = src.image(q0)
        src(0.0, q0, 0 * q0, np.zeros(2 * src.m))
        win = src._window()
        n = 50
        t0 = time.perf_counter()
        for _ in range(n):
            img = src.image(q0)
        t1 = time.perf_counter()
        for _ in range(n):
            src.image(q0, None, win)
        t2 = time.perf_counter()
        for _ in range(n):
            detect(img, src.colors)
        t3 = time.perf_counter()
        for _ in range(n):
            src(0.0, q0, 0 * q0, np.zeros(2 * src.m))
        t4 = time.perf_counter()
        src.close()
        v = src.view
        out[name] = (
            f"{v.width} x {v.height}",
            f"{win[2]} x {win[3]}",
            (t1 - t0) / n * 1e3,
            (t2 - t1) / n * 1e3,
            (t3 - t2) / n * 1e3,
            (t4 - t3) / n * 1e3,
        )
    return out


def figure(logs, path, duration):
    """The detection error of every point against time, one panel per rendered run; a run that
    stopped early has the rest of its panel shaded, with the cause (a point hidden by the arm)."""
    import textwrap

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from avservo.plot import PALETTE

    fig, axes = plt.subplots(
        len(logs), 1, figsize=(8.5, 2.5 * len(logs) + 0.4), sharex=True, squeeze=False, layout="constrained"
    )
    for ax, (name, (log, cause, t_end)) in zip(axes[:, 0], logs.items(), strict=True):
        err = np.linalg.norm(log.error, axis=2)
        for i in range(err.shape[1]):
            ax.plot(log.t, np.where(log.found[:, i], err[:, i], np.nan), lw=0.7, color=PALETTE[i],
                    label=f"point {i}")  # fmt: skip
        ax.set_ylabel(r"$|\hat x_i - x_i|$ (px)")
        ax.set_ylim(bottom=0.0)
        ax.set_title(f"{name}: detection error per frame", fontsize="medium")
        ax.grid(True, alpha=0.3)
        if t_end < duration - 1e-9:
            ax.axvspan(t_end, duration, color="0.92", lw=0, zorder=0)
            ax.axvline(t_end, color="0.3", lw=1.0, ls="--")
            why = "\n".join(textwrap.wrap(cause, 62)) if cause else "the run diverged"
            note = f"run stopped at t = {t_end:.2f} s:\n{why}"
            ax.text(0.5 * (t_end + duration), 0.5 * ax.get_ylim()[1], note,
                    ha="center", va="center", fontsize="x-small", color="0.2")  # fmt: skip
        ax.legend(fontsize="x-small", loc="upper left", ncols=3)
    axes[-1, 0].set_xlabel("time $t$ (s)")
    axes[-1, 0].set_xlim(0.0, duration)
    fig.savefig(path, dpi=110)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="5 s runs and fewer frames (a smoke test)")
    ap.add_argument("--figure-only", action="store_true", help="redraw the figure alone (the rendered runs)")
    args = ap.parse_args()
    duration = 5.0 if args.quick else 20.0
    rows, logs = run_table(duration, rendered_only=args.figure_only)
    figure(logs, DOCS / "rendered_detection_error.png", duration)
    if args.figure_only:
        return
    sizes, bins = size_speed(args.quick)
    cost = frame_cost()
    lines = [
        "# Rendered camera: results",
        "",
        f"Generated by `scripts/rendered_study.py` ({duration:g} s runs; {platform.machine()}, "
        f"{os.cpu_count()} cores, MUJOCO_GL={os.environ.get('MUJOCO_GL')}). Cameras at 60 frames/s with one "
        "frame of latency and a 20 Hz velocity filter. The paper's scenario runs the realistic preset's "
        "loop, ur5-triangle a 1 kHz controller with encoders; both with `avservo.design_gains` for "
        "that loop. "
        "Image error: the worst "
        "point's |x - x_d|; RMS over the last 2 s; settling: the last time it is above 5 px.",
        "",
        "| scenario | camera | RMS last 2 s (px) | final (px) | settling (s) | simulate (s) | loop (s) "
        "| ran to (s) | stopped |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, label, rms, fin, st, wall, core, tend, note in rows:
        lines.append(
            f"| {name} | {label} | {rms:.3f} | {fin:.3f} | {st:.2f} | {wall:.2f} | {core:.2f} | {tend:.2f} "
            f"| {note} |"
        )
    lines += ["", "simulate: the whole call (with the stiffness check); loop: the run (`res.wall_time`)."]
    lines += [
        "",
        "## Detection error over the rendered runs",
        "",
        "| scenario | frames | bias u, v (px) | spread u, v (px) | RMS (px) | max (px) | lost point-frames |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, (log, _, _) in logs.items():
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
        "## Against marker size, image speed and exposure",
        "",
        "The paper's marker (arm not drawn), frames along the realistic preset's first 3 s; RMS of the "
        "detection error by image speed (frames in each bin in brackets).",
        "",
        "| radius (m) | exposure (ms) | area (px) | found | bias u, v (px) | spread u, v (px) | "
        + " | ".join(f"RMS {lo:.0f}-{hi:.0f} px/s" for lo, hi in bins)
        + " |",
        "|---|---|---|---|---|---|" + "---|" * len(bins),
    ]
    for r in sizes:
        lines.append(
            f"| {r['radius']:.2f} | {1e3 * r['exposure']:.1f} | {r['area']:.0f} | {100 * r['found']:.0f} % | "
            f"{r['bias'][0]:+.3f}, {r['bias'][1]:+.3f} | {r['spread'][0]:.3f}, {r['spread'][1]:.3f} | "
            + " | ".join(f"{r[b][0]:.3f} ({r[b][1]})" for b in bins)
            + " |"
        )
    lines += [
        "",
        "## Cost per frame",
        "",
        "| scene | image | window at q0 | full render (ms) | window render (ms) | detect, full image (ms) "
        "| one frame in the loop (ms) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, (size, win, r, w, d, call) in cost.items():
        lines.append(f"| {name} | {size} | {win} | {r:.1f} | {w:.1f} | {d:.2f} | {call:.1f} |")
    (DOCS / "rendered-camera-results.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()

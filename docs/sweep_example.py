"""Robustness of the adaptive tracker to +-20 % errors in the kinematics and the camera distance.

Two sweeps of the paper's 20 s scenario with gains designed for its loop
(``avservo.design_gains``: the paper's printed gains are stiff at a 1 kHz step), run in parallel
on every core:

1. random: every link length of the real arm and the real camera distance drawn independently,
   uniformly within +-20 % of the paper's values (the controller's initial estimates stay the
   paper's: l = 0.4 m, camera distance 1.5 m), many runs;
2. grid: a 9 x 9 grid over the camera-distance error and the link-length error (all three
   lengths by the same factor), each cell repeated with random +-20 % errors in the two link
   masses.

It writes docs/sweep_errors.png, docs/sweep_convergence.png and docs/sweep_heatmap.png and
prints the convergence rates. About 1-3 minutes on a 2-core machine:

    python docs/sweep_example.py                 # full size, figures to docs/
    python docs/sweep_example.py --quick --out /tmp/sweep   # a few runs, to check it works

A run "converges" when it does not diverge and its image error stays below 1 px over the last
quarter of the run (from t = 15 s on). Pass --client tcp://host:8786 to run both sweeps on a
Dask cluster instead.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import avservo
import avservo.plot

HERE = Path(__file__).resolve().parent
LEVELS = [-0.2, -0.15, -0.1, -0.05, 0.0, 0.05, 0.1, 0.15, 0.2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE, help="directory for the figures (default: docs/)")
    ap.add_argument("--samples", type=int, default=3000, help="runs of the random sweep")
    ap.add_argument("--per-cell", type=int, default=8, help="runs per cell of the 9 x 9 grid")
    ap.add_argument("--quick", action="store_true", help="a few short runs, to check the script")
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--client", default=None, help="address of a Dask scheduler (default: this machine)")
    args = ap.parse_args()

    base = avservo.paper_scenario()
    base.gains = avservo.design_gains(base)
    samples, per_cell, levels = args.samples, args.per_cell, LEVELS
    if args.quick:
        base.duration, samples, per_cell, levels = 0.4, 40, 2, [-0.2, 0.0, 0.2]
    client = None
    if args.client:
        from dask.distributed import Client

        client = Client(args.client)
    args.out.mkdir(parents=True, exist_ok=True)
    common = {"client": client, "progress": None}

    t0 = time.perf_counter()
    random = avservo.sweep(
        base,
        vary={
            "robot.link_lengths": avservo.Uniform(-0.2, 0.2),
            "camera.distance": avservo.Uniform(-0.2, 0.2),
        },
        samples=samples,
        seed=args.seed,
        **common,
    )
    t1 = time.perf_counter()
    grid = avservo.sweep(
        base,
        vary={
            "camera.distance": avservo.Grid(levels, mode="relative"),
            "robot.link_lengths": avservo.Grid(levels, mode="relative"),
            "robot.masses": avservo.Uniform(-0.2, 0.2),
        },
        samples=per_cell,
        seed=args.seed + 1,
        **common,
    )
    t2 = time.perf_counter()

    def rates(t) -> str:
        n = len(t)
        conv, div = int(np.sum(t["converged"])), int(np.sum(t["diverged"]))
        return (
            f"{n} runs: {conv} converged ({100 * conv / n:.1f} %), {div} diverged ({100 * div / n:.1f} %), "
            f"{n - conv - div} completed without converging ({100 * (n - conv - div) / n:.1f} %)"
        )

    print(f"random sweep, +-20 % in l1, l2, l3 and the camera distance, {t1 - t0:.1f} s")
    print("  " + rates(random))
    ok = ~np.asarray(random["diverged"])
    tail = np.asarray(random["tail_peak_error_px"])[ok]
    t_div = np.asarray(random["t_diverged"])[~ok]
    if tail.size:
        print(
            f"  completed runs: tail peak error median {np.median(tail):.3g} px, "
            f"90th percentile {np.percentile(tail, 90):.3g} px, max {tail.max():.3g} px"
        )
    if t_div.size:
        print(
            f"  diverged runs: t_diverged median {np.median(t_div) * 1e3:.3g} ms, "
            f"{100 * np.mean(t_div <= 0.05):.0f} % within the first 50 ms"
        )
    cols = ["robot.link_lengths[1]", "robot.link_lengths[2]", "camera.distance"]
    nominal = np.array([*base.robot.link_lengths[1:], base.camera.distance])
    size = 100 * np.abs(np.column_stack([np.asarray(random[c]) for c in cols]) / nominal - 1).max(axis=1)
    conv = np.asarray(random["converged"])
    for lo, hi in ((0, 10), (10, 15), (15, 20)):
        m = (size >= lo) & (size < hi) if hi < 20 else (size >= lo)
        if m.any():
            print(
                f"  largest of the l2, l3, distance errors {lo}-{hi} %: {int(m.sum())} runs, "
                f"{100 * conv[m].mean():.1f} % converged"
            )
    print(f"grid sweep, 9 x 9 over the camera-distance and link-length errors, {t2 - t1:.1f} s")
    print("  " + rates(grid))
    g_d, g_l = np.asarray(grid["grid:camera.distance"]), np.asarray(grid["grid:robot.link_lengths"])
    centre = (g_d == 0.0) & (g_l == 0.0)
    gconv = np.asarray(grid["converged"])
    print(f"  paper's plant (0 %, 0 %): {100 * np.mean(gconv[centre]):.0f} % converged")
    for lo, hi in ((-0.01, 0.01), (0.04, 0.11), (0.14, 0.21), (0.24, 0.41)):
        m = (np.abs(g_d - g_l) > lo) & (np.abs(g_d - g_l) < hi)
        print(
            f"  cells with |length error - distance error| in {100 * max(lo, 0):.0f}..{100 * hi:.0f} %: "
            f"{int(m.sum())} runs, {100 * gconv[m].mean():.1f} % converged"
        )

    plt = avservo.plot._pyplot()
    # Convergence against the size of the error: of the camera distance alone (bins of equal
    # width), and the largest of the errors that enter the image (l2, l3, camera distance; l1 does
    # not), in bins of equal counts.
    conv_fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(14.5, 5.4), layout="constrained", sharey=True)
    avservo.plot.sweep_convergence(random, "camera.distance", base=base, bins=8, binning="width", ax=ax1)
    avservo.plot.sweep_convergence(
        random,
        ["robot.link_lengths[1]", "robot.link_lengths[2]", "camera.distance"],
        base=base,
        bins=8,
        ax=ax2,
    )
    ax1.set_title("(a) against the camera-distance error (n: runs per bin)", fontsize="medium", pad=16)
    ax2.set_title("(b) against the largest of the l2, l3 and camera-distance errors", fontsize="medium")
    conv_fig.suptitle(
        f"Convergence rate against the size of the uncertainty ({len(random['converged'])} runs, "
        "+-20 % in l1, l2, l3 and the camera distance)"
    )
    figures = {
        "sweep_errors": avservo.plot.sweep_errors(random),
        "sweep_convergence": conv_fig,
        "sweep_heatmap": avservo.plot.sweep_heatmap(grid, "camera.distance", "robot.link_lengths"),
    }
    for name, fig in figures.items():
        path = args.out / f"{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        print(f"wrote {path}")
    print(f"total {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()

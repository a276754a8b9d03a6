"""Throughput benchmark of the batch engine (issue "Speed and scale").

    python benches/bench_batch.py [--sweep-runs 10000] [--numpy-duration 2]

Measures, in one Python process on this machine:
1. simulated steps per second for one run (``simulate(paper_scenario())``);
2. for a batch of summary runs (``summarize_many``) on 1 and on 2 workers, and the scaling;
3. the straightforward NumPy implementation of the same scenario (benches/numpy_reference.py),
   per simulated step, and the speed-up of avservo over it;
4. a sweep of ``--sweep-runs`` runs of the 20 s paper scenario in summary mode (link lengths and
   camera distance drawn within +-5 %, so that nearly every run lasts the full 20 s), its wall
   time and its throughput.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import avservo

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_python import machine  # noqa: E402
from numpy_reference import simulate_numpy  # noqa: E402


def best_of(f, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sweep-runs", type=int, default=10_000, help="runs in the sweep (default 10000)")
    ap.add_argument("--batch-runs", type=int, default=16, help="runs per timed batch (default 16)")
    ap.add_argument("--numpy-duration", type=float, default=2.0, help="simulated seconds for NumPy")
    args = ap.parse_args()
    sc = avservo.paper_scenario()
    steps = round(sc.duration / sc.dt)
    cores = os.cpu_count() or 1
    print(f"machine: {machine()}")

    avservo.simulate(sc)
    t_one = best_of(lambda: avservo.simulate(sc), 10)
    print(f"1. one run: {t_one * 1e3:.1f} ms per 20 s run = {steps / t_one / 1e6:.2f} M steps/s")

    batch = [sc] * args.batch_runs
    rate = {}
    for w in sorted({1, min(2, cores)}):
        t = best_of(lambda w=w: avservo.summarize_many(batch, workers=w), 3)
        rate[w] = args.batch_runs * steps / t
        print(
            f"2. batch of {args.batch_runs} summary runs, {w} worker(s): {t:.2f} s = "
            f"{rate[w] / 1e6:.2f} M steps/s"
        )
    if 2 in rate:
        print(f"   scaling 1 -> 2 workers: {rate[2] / rate[1]:.2f}x (target >= 1.8x)")

    n_np = round(args.numpy_duration / sc.dt)
    t_np = best_of(lambda: simulate_numpy(duration=args.numpy_duration), 1)
    per_np = t_np / n_np
    per_one = t_one / steps
    best_rate = max(rate.values())
    print(f"3. NumPy reference: {per_np * 1e6:.0f} us per step ({args.numpy_duration:g} s simulated)")
    print(f"   avservo one run: {per_one * 1e6:.2f} us per step -> {per_np / per_one:.0f}x faster")
    print(
        f"   avservo batch ({max(rate)} workers): {1e6 / best_rate:.2f} us per step -> "
        f"{per_np * best_rate:.0f}x the NumPy throughput (target >= 1000x)"
    )

    if args.sweep_runs > 0:
        u = avservo.Uniform(-0.05, 0.05)
        vary = {"robot.link_lengths": u, "camera.distance": u}
        t0 = time.perf_counter()
        table = avservo.sweep(sc, vary=vary, samples=args.sweep_runs, seed=0, as_frame=False, progress=False)
        t_sw = time.perf_counter() - t0
        total = int(table["steps"].sum())
        full = float((table["steps"] == steps + 1).mean())
        print(
            f"4. sweep of {args.sweep_runs} runs (summary, +-5 % lengths and camera distance): {t_sw:.1f} s "
            f"({t_sw / 60:.2f} min; target < 5 min); {full:.1%} of runs lasted the full 20 s; "
            f"{total / t_sw / 1e6:.2f} M steps/s; converged {table['converged'].mean():.1%}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

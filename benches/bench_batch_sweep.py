"""Wall time of a batch of summary runs of one scenario on 2 workers, scaled to 10,000 runs.

    python benches/bench_batch_sweep.py [--runs 200] [--workers 2] [NAME ...]

For each scenario NAME (default: ``paper`` and ``ur5-triangle``, each at its own 20 s), runs
``summarize_many([scenario(NAME)] * runs, workers=workers)`` once after a warm-up and prints
the wall time, the time per run and the time 10,000 such runs take at that rate (a batch's
runs are independent, so its time is linear in their number; every run here lasts the full
20 s).
"""

from __future__ import annotations

import argparse
import time

from bench_python import machine

import avservo


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200, help="runs per batch (default 200)")
    ap.add_argument("--workers", type=int, default=2, help="worker threads (default 2)")
    ap.add_argument("names", nargs="*")
    args = ap.parse_args()
    print(machine())
    for name in args.names or ["paper", "ur5-triangle"]:
        sc = avservo.scenario(name)
        steps = round(sc.duration / sc.dt)
        avservo.summarize_many([sc] * args.workers, workers=args.workers)  # warm up
        t0 = time.perf_counter()
        table = avservo.summarize_many([sc] * args.runs, workers=args.workers)
        wall = time.perf_counter() - t0
        full = int((table["steps"] == steps + 1).sum())
        per = wall / args.runs
        print(
            f"{name:16s} {args.runs} runs of {sc.duration:g} s ({full} complete), {args.workers} workers: "
            f"{wall:.2f} s, {per * 1e3:.1f} ms per run -> 10,000 runs in {per * 1e4:.0f} s "
            f"({per * 1e4 / 60:.1f} min); {args.runs * steps / wall / 1e6:.2f} M steps/s"
        )


if __name__ == "__main__":
    main()

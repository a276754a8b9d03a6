"""Python benchmark: ``avservo.simulate(avservo.paper_scenario())``, the whole 20 s run from
Python including the conversion to numpy arrays, and a check that the GIL is released (two
threads running simulations side by side).

    python benches/bench_python.py [--repeat N]

Prints the machine, the median/min wall time per run and per simulated step. The target on
the project's 2-core machine is at most 0.2 s per 20 s run.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import threading
import time

import avservo


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, avservo {avservo.__version__}"


def time_runs(repeat: int) -> list[float]:
    sc = avservo.paper_scenario()
    avservo.simulate(sc)  # warm up
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        avservo.simulate(sc)
        out.append(time.perf_counter() - t0)
    return out


def threaded(n_threads: int, runs_each: int) -> float:
    sc = avservo.paper_scenario()

    def work():
        for _ in range(runs_each):
            avservo.simulate(sc)

    threads = [threading.Thread(target=work) for _ in range(n_threads)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=30, help="number of timed runs (default 30)")
    args = ap.parse_args()
    sc = avservo.paper_scenario()
    steps = round(sc.duration / sc.dt)
    times = time_runs(args.repeat)
    med, best = statistics.median(times), min(times)
    print(f"machine: {machine()}")
    print(f"simulate(paper_scenario()), {steps} RK4 steps of {sc.dt * 1e3:g} ms, {args.repeat} runs:")
    print(f"  median {med * 1e3:.1f} ms, min {best * 1e3:.1f} ms per run")
    print(f"  median {med / steps * 1e6:.2f} us per step (all four RK4 stages, recording, conversion)")
    print(f"  target <= 200 ms per run: {'met' if med <= 0.2 else 'NOT met'}")
    one = threaded(1, 4)
    two = threaded(2, 4)
    print(f"GIL release: 4 runs in 1 thread {one:.3f} s; 2 threads x 4 runs {two:.3f} s")
    print(f"  throughput ratio 2 threads / 1 thread = {2 * one / two:.2f} (about 2 when the GIL is released)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

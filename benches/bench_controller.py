"""Python benchmark: the latency of one ``avservo.AdaptiveController`` call, the way a driver
at 1 kHz makes it, as a distribution over many calls (median, p99, p99.9, max).

    python benches/bench_controller.py [--calls N] [--rate HZ] [--compare PYTHONPATH]

For the paper's arm and ``ur5-triangle``, each call is timed on its own
(``time.perf_counter_ns`` around it; the timer's own cost, printed, is included) with float64
arrays of 1,000 recorded states of a 1 s run in turn and dt = 1e-9 s, so that the estimates
stay at their initial values over the calls: ``step`` (a new ControlOutput per call) and
``step_into`` (the arrays of one output written in place). ``--compare`` times the same calls
with another checkout's package (its ``python`` directory, the extension built in it; a
version without ``step_into`` is timed for ``step`` only), every measurement in its own
process, both in one run of this script.

By default the calls follow each other (warm caches); ``--rate 1000`` paces them on an
absolute 1 kHz schedule (sleeping between calls, as a driver does), where each call starts
with the caches that other work has used since the last one. The targets (issue 33): median
<= 3 us (paper) / <= 6 us (ur5-triangle), p99.9 <= 20 us on a quiet machine; the load
average is printed before and after, since a busy machine shows in the tail, and so are the
host's own stalls (:func:`stalls`): the longest call whose p99.9 the machine itself allows.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys

SCENARIOS = ("paper", "ur5-triangle")
TARGET_MEDIAN_US = {"paper": 3.0, "ur5-triangle": 6.0}
TARGET_P999_US = 20.0


def machine() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        fields = dict(line.split(":", 1) for line in out.splitlines() if ":" in line)
        cpu = fields.get("Model name", "").strip()
    except (OSError, subprocess.CalledProcessError):
        cpu = platform.processor() or platform.machine()
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def load() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "?"


def stalls(seconds: float = 2.0, gap_us: float = TARGET_P999_US) -> tuple[float, float]:
    """The host's own stalls: how often (1/s) a tight loop that only reads the clock sees a gap
    of more than ``gap_us`` between two readings, and the median such gap (us). On a virtual
    machine these are the hypervisor's and the kernel's interruptions, whatever runs: a call of
    d seconds meets one with probability about ``rate * d``, so once ``rate * d`` passes 0.1 %
    the call's p99.9 is the stall's length, not the call's."""
    import statistics
    import time

    clock = time.perf_counter_ns
    limit = gap_us * 1e3
    end = clock() + int(seconds * 1e9)
    gaps = []
    last = clock()
    while last < end:
        now = clock()
        if now - last > limit:
            gaps.append(now - last)
        last = now
    return len(gaps) / seconds, (statistics.median(gaps) / 1e3 if gaps else 0.0)


def measure(name: str, method: str, calls: int, rate: float = 0.0) -> dict[str, float] | None:
    """The latency distribution (us) of ``calls`` calls in this process (None if the
    installed package has no such method)."""
    import time

    import numpy as np

    import avservo

    sc = avservo.paper_scenario() if name == "paper" else avservo.scenario(name)
    sc.duration = 1.0
    res = avservo.simulate(sc, check_stiffness=False)
    rows = np.linspace(0, len(res.t) - 1, 1000).astype(int)
    states = [
        (
            float(res.t[k]),
            np.array(res.q[k]),
            np.array(res.qd[k]),
            np.array(res.x[k]).reshape(-1),
            np.array(res.xdot[k]).reshape(-1),
        )
        for k in rows
    ]
    ctl = avservo.AdaptiveController(sc)
    if method == "step_into":
        if not hasattr(ctl, "step_into"):
            return None
        out = ctl.new_output()

        def call(t, q, qd, x, xd):
            ctl.step_into(out, t, q, qd, x, xd, 1e-9)
    else:

        def call(t, q, qd, x, xd):
            ctl.step(t, q, qd, x, xd, 1e-9)

    clock = time.perf_counter_ns
    for k in range(2000):  # warm
        call(*states[k % len(states)])
    lat = np.empty(calls)
    period = round(1e9 / rate) if rate > 0 else 0
    start = clock()
    for k in range(calls):
        s = states[k % len(states)]
        if period:
            wait = start + k * period - clock()
            if wait > 0:
                time.sleep(wait * 1e-9)
        t0 = clock()
        call(*s)
        lat[k] = clock() - t0
    empty = np.empty(10000)
    for k in range(len(empty)):
        t0 = clock()
        empty[k] = clock() - t0
    p50, p99, p999 = np.percentile(lat, [50, 99, 99.9]) / 1e3
    return {
        "median": p50,
        "p99": p99,
        "p99.9": p999,
        "max": lat.max() / 1e3,
        "timer": float(np.median(empty)) / 1e3,
    }


def run_in(pythonpath: str, name: str, method: str, calls: int, rate: float) -> dict[str, float] | None:
    env = dict(os.environ, PYTHONPATH=pythonpath, OPENBLAS_NUM_THREADS="1")
    me = os.path.abspath(__file__)
    cmd = [sys.executable, me, "--child", name, method, "--calls", str(calls), "--rate", str(rate)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True, cwd="/")
    return json.loads(out.stdout)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calls", type=int, default=100_000, help="timed calls per measurement (100,000)")
    ap.add_argument("--rate", type=float, default=0.0, help="pace the calls (Hz; 0: back to back)")
    ap.add_argument("--compare", metavar="PYTHONPATH", help="another checkout's python directory")
    ap.add_argument("--child", nargs=2, metavar=("SCENARIO", "METHOD"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(measure(args.child[0], args.child[1], args.calls, args.rate)))
        return 0
    # the children import the package this process imports
    here = os.environ.get("PYTHONPATH") or os.pathsep.join(p for p in sys.path if p)
    trees = [("this", here)] + ([("compare", args.compare)] if args.compare else [])
    print(f"machine: {machine()}")
    print(f"load average before: {load()}")
    rate, gap = stalls()
    if rate > 0:
        print(
            f"host stalls: {rate:.0f}/s of more than {TARGET_P999_US:g} us (median {gap:.0f} us), with "
            f"nothing but the clock running: a call longer than {1e3 / rate:.1f} us meets one in "
            f"more than 0.1 % of the calls, so its p99.9 is above {TARGET_P999_US:g} us on this machine"
        )
    else:
        print(f"host stalls: none of more than {TARGET_P999_US:g} us in 2 s")
    pace = f"paced at {args.rate:g} Hz" if args.rate > 0 else "back to back"
    print(f"{args.calls} calls each, {pace}, latency in us (median / p99 / p99.9 / max)")
    for name in SCENARIOS:
        for method in ("step", "step_into"):
            for label, path in trees:
                r = run_in(path, name, method, args.calls, args.rate)
                if r is None:
                    continue
                verdict = ""
                if label == "this":
                    med = "met" if r["median"] <= TARGET_MEDIAN_US[name] else "NOT met"
                    tail = "met" if r["p99.9"] <= TARGET_P999_US else "NOT met"
                    verdict = f"  median target {med}, p99.9 target {tail}"
                print(
                    f"  {name:13s} {method:9s} {label:8s} {r['median']:7.2f} {r['p99']:7.2f} "
                    f"{r['p99.9']:7.2f} {r['max']:9.1f}   (timer {r['timer'] * 1e3:.0f} ns){verdict}"
                )
    print(f"load average after: {load()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

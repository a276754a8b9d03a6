"""The cost of the stable ABI (abi3): the Python -> Rust calls of two builds, side by side.

    python scripts/bench_abi3.py WHEEL_A WHEEL_B [--rounds N]

Each wheel (a .whl, e.g. one built with ``-F python,pyo3/abi3-py310`` and one without) is
unpacked into a scratch directory; the measurements then alternate between them, one fresh
process per build and round, so that both see the same machine load. Per build it prints the
median over the rounds of:

- ``_core.progress()``: the cheapest call into the extension (no arguments, a float back);
- ``Controller.step`` of the core, and ``avservo.AdaptiveController.step`` (the user's 1 kHz
  call, with its argument checks), on the paper's scenario;
- ``avservo.simulate`` of 0.2 s and of the paper's whole 20 s (numpy arrays out).

docs/performance.md quotes its output.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

_CHILD = r"""
import json, sys, time
import numpy as np
import avservo
from avservo import _core

def per_call(f, n):
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(n):
            f()
        best = min(best, (time.perf_counter() - t0) / n)
    return best

sc = avservo.paper_scenario()
ctl = avservo.AdaptiveController(sc)
res = avservo.simulate(sc, check_stiffness=False)
k = 500
args = (float(res.t[k]), res.q[k], res.qd[k], res.x[k, 0], res.xdot[k, 0])
raw = (args[0], *(np.asarray(a).tolist() for a in args[1:]), 1e-3)
short = sc.copy()
short.duration = 0.2

def run(s):
    return lambda: avservo.simulate(s, check_stiffness=False)

out = {
    "progress() [us]": per_call(_core.progress, 100000) * 1e6,
    "core Controller.step [us]": per_call(lambda: ctl._inner.step(*raw), 20000) * 1e6,
    "AdaptiveController.step [us]": per_call(lambda: ctl.step(*args, 1e-3), 20000) * 1e6,
    "simulate 0.2 s [ms]": per_call(run(short), 50) * 1e3,
    "simulate 20 s [ms]": per_call(run(sc), 3) * 1e3,
    "extension": _core.__file__.rsplit("/", 1)[-1],
}
print(json.dumps(out))
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("wheels", nargs=2, type=Path)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        sites = []
        for i, whl in enumerate(args.wheels):
            site = Path(tmp) / str(i)
            with zipfile.ZipFile(whl) as z:
                z.extractall(site)
            sites.append(site)
        rows: list[list[dict[str, float | str]]] = [[], []]
        for _ in range(args.rounds):
            for i, site in enumerate(sites):
                env = {**os.environ, "PYTHONPATH": str(site), "OPENBLAS_NUM_THREADS": "1"}
                p = subprocess.run(
                    [sys.executable, "-c", _CHILD],
                    env=env,
                    cwd=tmp,
                    capture_output=True,
                    text=True,
                    check=True,
                )
                rows[i].append(json.loads(p.stdout))
    names = [str(r[0]["extension"]) for r in rows]
    print(f"{'median of ' + str(args.rounds) + ' rounds':<32}{names[0]:>40}{names[1]:>40}")
    for key in rows[0][0]:
        if key == "extension":
            continue
        med = [statistics.median(float(r[key]) for r in rows[i]) for i in range(2)]
        print(f"{key:<32}{med[0]:>40.3g}{med[1]:>40.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

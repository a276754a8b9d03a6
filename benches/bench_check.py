"""Python benchmark: what the checks before a run cost. For each scenario, the CPU time of a
1 s run without its stiffness check, with it (``simulate(sc)``, so the check's cost is the
difference) and of ``check_stiffness(sc)`` on its own; best of ``--repeat``. The scenarios
are four presets (the paper's arm and ``ur5-triangle``, each continuous and behind a camera)
and the two shipped vendor URDFs with a point at the tip (``scenario_for``, whose design time
is printed too).

    python benches/bench_check.py [--repeat N] [--against DIR] [--clock wall]

``--against DIR`` runs the same measurements in a second process with ``DIR`` (another
checkout's ``python/`` folder, with its built extension) first on the path, alternating the
two, so both sets come from one run on one machine. BLAS is single-threaded in both (the
check's own setting). ``--clock wall`` times the wall clock (what a caller waits) instead of
the process's CPU time. The target: at most 5 ms, or 10 % of the run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import warnings

URDFS = [("ur5.urdf", "tool0"), ("panda.urdf", "panda_hand")]
PRESETS = ["paper", "ur5-triangle", "paper_realistic", "ur5-triangle-realistic"]


def _best(f, repeat: int, clock=time.process_time) -> float:
    b = float("inf")
    for _ in range(repeat):
        t = clock()
        f()
        b = min(b, clock() - t)
    return 1e3 * b


def measure(repeat: int, wall: bool = False) -> dict[str, dict[str, float]]:
    """{scenario: {run, checked, check, design}} in ms of CPU time (of the wall clock with
    ``wall``)."""
    from importlib.resources import files

    import avservo

    warnings.simplefilter("ignore")
    clock = time.perf_counter if wall else time.process_time
    out: dict[str, dict[str, float]] = {}
    cases = [(name, avservo.scenario(name), float("nan")) for name in PRESETS]
    for urdf, tip in URDFS:
        chain = avservo.SerialChain.from_urdf(str(files("avservo.data") / urdf), tip_link=tip)
        t = clock()
        sc = avservo.scenario_for(chain, [tip])
        cases.append((urdf, sc, 1e3 * (clock() - t)))
    for name, sc, design in cases:
        sc.duration = 1.0
        run = _best(lambda s=sc: avservo.simulate(s, check_stiffness=False), repeat, clock)
        checked = _best(lambda s=sc: avservo.simulate(s), repeat, clock)
        alone = _best(lambda s=sc: avservo.check_stiffness(s), repeat, clock)
        out[name] = {"run": run, "checked": checked, "check": alone, "design": design}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--against", default=None, help="another checkout's python/ folder")
    ap.add_argument("--clock", choices=["cpu", "wall"], default="cpu", help="what to time")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    if args.json:
        print(json.dumps(measure(args.repeat, args.clock == "wall")))
        return

    def child(path: str | None) -> dict[str, dict[str, float]]:
        env = dict(os.environ)
        if path is not None:
            env["PYTHONPATH"] = os.pathsep.join([path, env.get("PYTHONPATH", "")])
        cmd = [sys.executable, __file__, "--json", "--repeat", str(args.repeat), "--clock", args.clock]
        return json.loads(subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout)

    runs = {"this": child(None)}
    if args.against:
        runs["against"] = child(args.against)
    head = ["run 1 s", "check", "share", "alone", "design"]
    unit = "ms of CPU" if args.clock == "cpu" else "ms of wall time"
    print(f"{'scenario':24s} " + " ".join(f"{h:>8s}" for h in head) + f"  ({unit})")
    for label, res in runs.items():
        print(label)
        for name, r in res.items():
            cost = r["checked"] - r["run"]
            print(
                f"  {name:22s} {r['run']:8.1f} {cost:8.1f} {100 * cost / r['run']:7.0f}% {r['check']:8.1f}"
                f" {r['design']:8.0f}"
            )


if __name__ == "__main__":
    main()

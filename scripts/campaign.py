"""The robustness campaign (issue 15): the properties of tests/test_properties.py at a larger
scale, each case in a forked child with a memory cap and a time limit, and a table of what came
out (good, unclear error, wrong exception type, bad value accepted, NaN/inf leak, hang, panic,
crash).

    python scripts/campaign.py                 # about 2,000 cases, ~15 min on 2 cores
    python scripts/campaign.py --scale 4       # 4x the cases
    python scripts/campaign.py --only urdf --failures failures.json

The case generation is hypothesis's, derandomized: the same command gives the same cases.
"""

from __future__ import annotations

import argparse
import collections
import copy
import importlib.util
import json
import os
import resource
import signal
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
COLUMNS = [
    "good",
    "unclear error",
    "wrong exception type",
    "bad value accepted",
    "NaN/inf leak",
    "hang",
    "panic",
    "crash",
]


def load_properties():
    spec = importlib.util.spec_from_file_location("properties", ROOT / "tests" / "test_properties.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


def address_space() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[0]) * resource.getpagesize()


def in_child(fn, timeout: float, mem_extra: int) -> tuple[str, str]:
    """Runs ``fn() -> (class, detail)`` in a forked child with RLIMIT_AS = the parent's
    address space + mem_extra and a wall-time limit; a child that outlives it is a hang, one
    killed by a signal (SIGABRT, SIGSEGV) a crash."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # child
        os.close(r)
        code = 0
        try:
            cap = address_space() + mem_extra
            resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
            out = fn()
        except BaseException as e:  # noqa: BLE001
            out = ("wrong exception type", f"outside the call: {type(e).__name__}: {e}"[:300])
            code = 0
        data = json.dumps(out).encode()
        os.write(w, data)
        os.close(w)
        os._exit(code)
    os.close(w)
    deadline = time.monotonic() + timeout
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            os.close(r)
            return "hang", f"over {timeout:.0f} s"
        time.sleep(0.005)
    chunks = []
    while True:
        b = os.read(r, 65536)
        if not b:
            break
        chunks.append(b)
    os.close(r)
    if os.WIFSIGNALED(status):
        return "crash", f"signal {os.WTERMSIG(status)}"
    if not chunks:
        return "crash", f"exit {os.WEXITSTATUS(status)} without a report"
    kind, detail = json.loads(b"".join(chunks))
    return kind, detail


def run_target(name: str, strategy, case, n: int, args, table, failures) -> None:
    """Draws n cases from ``strategy`` (derandomized) and runs ``case(drawn)`` in a child."""
    from hypothesis import HealthCheck, Phase, given, settings

    counts = table[name]

    @settings(
        max_examples=n,
        deadline=None,
        derandomize=True,
        database=None,
        phases=[Phase.generate],
        suppress_health_check=list(HealthCheck),
    )
    @given(strategy)
    def each(drawn):
        kind, detail = in_child(lambda: case(drawn), args.timeout, args.mem_mb * 1_000_000)
        counts[kind] += 1
        counts["cases"] += 1
        if kind != "good":
            shown = drawn[1:] if isinstance(drawn, tuple) and len(drawn) == 4 else drawn  # not the scenario
            failures.append({"target": name, "class": kind, "detail": detail, "case": repr(shown)[:400]})

    t0 = time.perf_counter()
    each()
    print(f"{name}: {counts['cases']} cases in {time.perf_counter() - t0:.0f} s", file=sys.stderr)


def probes(P) -> list[tuple[str, Any, Any]]:
    """The issue's hand-written reproductions: (name, call, scenario for the field check)."""
    import numpy as np

    import avservo

    def paper(**kw):
        sc = avservo.paper_scenario()
        for k, v in kw.items():
            P.set_path(sc, k, v)
        return sc

    def sampled(**kw):
        sc = paper(duration=0.01)
        sc.sampling = avservo.Sampling(camera=avservo.CameraSensor(**kw))
        return sc

    out = [
        (
            "sweep samples=10**20",
            lambda: avservo.sweep(paper(duration=0.05), {"dt": avservo.Uniform(0, 0.1)}, 10**20),
        ),
        (
            "sweep samples=10**7",
            lambda: avservo.sweep(paper(), {"camera.distance": avservo.Uniform(0, 0.1)}, 10**7),
        ),
        ("camera rate 1e12", lambda: avservo.simulate(sampled(rate_hz=1e12))),
        ("camera rate 1e9", lambda: avservo.simulate(sampled(rate_hz=1e9))),
        ("camera rate 8 kHz on a 4 kHz grid", lambda: avservo.simulate(sampled(rate_hz=8000.0))),
        ("camera rate 5e-324", lambda: avservo.simulate(sampled(rate_hz=5e-324))),
        ("record_every=2**64", lambda: avservo.simulate_many([paper(duration=0.05)], record_every=2**64)),
        ("Uniform(-1e308, 1e308)", lambda: avservo.Uniform(-1e308, 1e308)),
        ("Grid('abc')", lambda: avservo.Grid("abc")),
        (
            "vary camera.distance.real",
            lambda: avservo.sweep(paper(), {"camera.distance.real": avservo.Uniform(0, 1)}),
        ),
        (
            "substeps=10000 over 999 s",
            lambda: avservo.simulate(_with_sampling(paper(duration=999.0), substeps=10000)),
        ),
        ("2000 s run (2e6 rows)", lambda: avservo.simulate(paper(duration=2000.0), check_stiffness=False)),
        ("12 capped runs in a batch", lambda: avservo.simulate_many([paper(duration=1999.0)] * 12)),
        (
            "link inertia 1e300",
            lambda: avservo.simulate(paper(duration=0.05, **{"robot.inertia_axial": [1e300] * 2})),
        ),
        ("armature 1e300", lambda: avservo.simulate(paper(duration=0.05, **{"robot.armature": [1e300] * 3}))),
        ("complex gains.kp", lambda: avservo.simulate(paper(duration=0.05, **{"gains.kp": 0.3 + 1j}))),
        ("bool duration", lambda: avservo.simulate(paper(duration=True))),
        ("str duration", lambda: avservo.simulate(paper(duration="0.05"))),
        ("dt=10**400", lambda: avservo.simulate(paper(dt=10**400))),
        (
            "max_torque=np.float32(5)",
            lambda: avservo.simulate(_with_sampling(paper(duration=0.01), max_torque=np.float32(5))),
        ),
        ("generator q0", lambda: avservo.simulate(paper(duration=0.05, q0=(v for v in [0.3, -0.6, 0.6])))),
    ]
    for name in ("paper", "ur5"):

        def ctl_nan(name=name):
            sc = P.base(name)
            c = avservo.AdaptiveController(sc)
            _, meas = P.controller(name)
            before = copy.deepcopy(c.estimates)
            try:
                c.step(0.0, meas["q"], meas["qd"] + 1e308, meas["x"], meas["xdot"], 1e-3)
            finally:
                for k, v in c.estimates.items():
                    assert np.array_equal(v, before[k]), f"{k} changed"

        out.append((f"{name} controller, huge qd", ctl_nan))
        out.append(
            (
                f"{name} controller.evaluate('abc')",
                lambda name=name: P.controller(name)[0].evaluate("abc", *[0] * 7),
            )
        )
    return out


def _with_sampling(sc, substeps: int = 2, max_torque: Any = None):
    import avservo

    sc.sampling = avservo.Sampling(
        substeps=substeps, actuators=None if max_torque is None else avservo.Actuators(max_torque=max_torque)
    )
    return sc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scale", type=float, default=1.0, help="multiply the number of cases")
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds before a case is a hang")
    ap.add_argument("--mem-mb", type=int, default=1500, help="address space a case may add (MB)")
    ap.add_argument("--only", default=None, help="comma-separated targets")
    ap.add_argument("--failures", default=None, help="write every case that was not good as JSON")
    args = ap.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    P = load_properties()
    import hypothesis.strategies as st

    k = args.scale
    table: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    failures: list[dict[str, Any]] = []

    def scenario_case(drawn):
        sc, path, value, invalid = drawn
        return P.mutate_and_run(sc, path, value, invalid)

    def urdf_case(drawn):
        def call():
            import avservo

            avservo.SerialChain.from_urdf(drawn[2])

        return P.classify(call, "urdf", False)

    def controller_case(kind):
        def case(drawn):
            import numpy as np

            which, value, invalid, method = drawn
            ctl, meas = P.controller(kind)
            before = {key: np.array(v, copy=True) for key, v in ctl.estimates.items()}
            a = {"t": 0.0, **meas, "dt": 1e-3}
            a[which] = copy.deepcopy(value)

            def call():
                if method == "step":
                    return vars(ctl.step(a["t"], a["q"], a["qd"], a["x"], a["xdot"], a["dt"]))
                e = ctl.estimates
                return vars(ctl.evaluate(a["t"], a["q"], a["qd"], a["x"], a["xdot"], *e.values()))

            out = P.classify(call, None, invalid)
            after = ctl.estimates
            if out[1] != "ran" and any(not np.array_equal(after[key], before[key]) for key in before):
                return "NaN/inf leak", "a failed call changed the estimates"
            return out

        return case

    def sweep_case(drawn):
        sc = P.base("paper")
        return P.classify(lambda: P.sweep_call(sc, drawn), sc, False)

    targets = {
        "paper scenario": [
            (P.mutation("paper"), scenario_case, int(700 * k)),
            (P.mutation("paper", sampled=True), scenario_case, int(300 * k)),
        ],
        "Section IV chains": [
            (P.mutation("paper-chain"), scenario_case, int(300 * k)),
            (P.mutation("ur5"), scenario_case, int(300 * k)),
            (P.mutation("ur5", sampled=True), scenario_case, int(150 * k)),
        ],
        "URDF": [(P.urdf_mutation(), urdf_case, int(250 * k))],
        "controllers": [
            (P.controller_input("paper"), controller_case("paper"), int(60 * k)),
            (P.controller_input("ur5"), controller_case("ur5"), int(60 * k)),
        ],
        "sweep": [(P.sweep_spec(), sweep_case, int(80 * k))],
    }
    only = set(args.only.split(",")) if args.only else None
    for name, parts in targets.items():
        if only and not any(o.lower() in name.lower() for o in only):
            continue
        for strategy, case, n in parts:
            run_target(name, strategy, case, max(1, n), args, table, failures)
    if not only or "probes" in only:
        counts = table["hand-written probes"]
        for pname, call, *_ in probes(P):
            kind, detail = in_child(
                lambda call=call: P.classify(call, P.base("paper", sampled=True), False),
                args.timeout,
                args.mem_mb * 1_000_000,
            )
            counts[kind] += 1
            counts["cases"] += 1
            print(f"probe {pname}: {kind} ({detail[:120]})", file=sys.stderr)
            if kind != "good":
                failures.append({"target": "probes", "class": kind, "detail": detail, "case": pname})
    _ = st
    print("| target | cases | " + " | ".join(COLUMNS) + " |")
    print("|---|---|" + "---|" * len(COLUMNS))
    for name, c in table.items():
        print(f"| {name} | {c['cases']} | " + " | ".join(str(c[col]) for col in COLUMNS) + " |")
    if args.failures:
        Path(args.failures).write_text(json.dumps(failures, indent=1))
    return 0 if all(c["good"] == c["cases"] for c in table.values()) else 1


if __name__ == "__main__":
    sys.exit(main())

"""The robustness campaign (issues 15 and 31): the properties of tests/test_properties.py and
the walk of every public setting of tests/test_campaign.py at a larger scale, each case in a
forked child with a memory cap and a time limit, and a table of what came out (good, unclear
error, wrong exception type, bad value accepted, NaN/inf leak, hang, panic, crash).

    python scripts/campaign.py                 # about 12,000 cases, ~15 min on 2 cores
    python scripts/campaign.py --scale 4       # 4x the property cases, 8 random values more per setting
    python scripts/campaign.py --only urdf,walk --failures failures.json

The case generation is hypothesis's, derandomized, and the walk's random values come from
``--seed``: the same command gives the same cases.
"""

from __future__ import annotations

import argparse
import collections
import copy
import importlib.util
import json
import os
import random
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


def load_test_module(name: str):
    if str(ROOT / "tests") not in sys.path:
        sys.path.insert(0, str(ROOT / "tests"))  # the tests' shared module, outcomes.py
    spec = importlib.util.spec_from_file_location(name, ROOT / "tests" / f"test_{name}.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    sys.modules[name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def load_properties():
    return load_test_module("properties")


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

    def realistic(**cam):
        sc = avservo.scenario("paper_realistic")
        sc.duration = 0.05
        for k, v in cam.items():
            setattr(sc.sampling.camera, k, v)
        return sc

    def paper_sampled():
        sc = paper(duration=0.01)
        sc.sampling = avservo.Sampling(control_rate_hz=1000.0)
        return sc

    def chain_sampled(**kw):
        sc = avservo.scenario("paper-chain")
        sc.duration = 0.01
        sc.sampling = avservo.Sampling(**kw)
        return sc

    def chain_field(path, value):
        sc = avservo.scenario("paper-chain")
        sc.duration = 0.01
        P.set_path(sc, path, value)
        return sc

    def rendered_window_0():
        sc = paper(duration=0.01)
        sc.sampling = avservo.Sampling(camera=avservo.RenderedCamera(window=0))
        return sc

    def big_urdf(n):
        link = (
            '<link name="l{i}"><inertial><mass value="1"/>'
            '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>'
        )
        joint = (
            '<joint name="j{i}" type="revolute"><parent link="l{p}"/><child link="l{i}"/>'
            '<axis xyz="0 0 1"/></joint>'
        )
        body = "".join(link.format(i=i) + joint.format(i=i, p=i - 1) for i in range(1, n))
        return '<robot name="big"><link name="l0"/>' + body + "</robot>"

    def mjcf_with_fifo():
        import tempfile

        d = tempfile.mkdtemp()
        os.mkfifo(os.path.join(d, "inc.xml"))
        path = os.path.join(d, "model.xml")
        with open(path, "w") as f:
            f.write('<mujoco><include file="inc.xml"/><worldbody/></mujoco>')
        return avservo.SerialChain.from_mjcf(path)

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
        # issue 31
        ("latency_frames=1e20", lambda: avservo.simulate(realistic(latency_frames=1e20))),
        ("latency=1e300", lambda: avservo.simulate(realistic(latency=1e300))),
        ("latency_frames=63", lambda: avservo.simulate(realistic(latency_frames=63))),
        ("latency='abc' beside latency_frames", lambda: avservo.simulate(realistic(latency="abc"))),
        ("chain sampling.control_rate_hz=0", lambda: avservo.simulate(chain_sampled(control_rate_hz=0))),
        ("chain sampling.control_rate_hz=-1", lambda: avservo.simulate(chain_sampled(control_rate_hz=-1))),
        ("chain sampling.encoders='abc'", lambda: avservo.simulate(chain_sampled(encoders="abc"))),
        (
            "redundancy.q_rest=lambda",
            lambda: avservo.simulate(chain_field("redundancy.q_rest", lambda: 1.0)),
            P.base("paper-chain"),
        ),
        (
            "redundancy.q_rest={1.0}",
            lambda: avservo.simulate(chain_field("redundancy.q_rest", {1.0})),
            P.base("paper-chain"),
        ),
        ("IBVS.name=5", lambda: avservo.simulate(paper_sampled(), controller=avservo.IBVS(name=5)), None),
        (
            "ComputedTorque.name=None",
            lambda: avservo.simulate(paper_sampled(), controller=avservo.ComputedTorque(name=None)),
            None,
        ),
        ("RenderedCamera(window=0)", lambda: rendered_window_0().validate(), rendered_window_0()),
        (
            "simulate_many(summary='no')",
            lambda: avservo.simulate_many([paper(duration=0.01)], summary="no"),
            None,
        ),
        ("link_lengths 1e308", lambda: avservo.simulate(paper(**{"robot.link_lengths": [1e308, 0.5, 0.5]}))),
        ("armature 1e308", lambda: avservo.simulate(paper(**{"robot.armature": [1e308] * 3}))),
        ("qd0 1e308", lambda: avservo.simulate(paper(qd0=[1e308, 0, 0]))),
        ("trajectory.omega 1e308", lambda: avservo.simulate(paper(**{"trajectory.omega": 1e308}))),
        ("masses 1e308", lambda: avservo.simulate(paper(**{"robot.masses": [1e308, 10]}))),
        ("project nan", lambda: avservo.PinholeCamera().project([np.nan, 0.1, 0.1]), None),
        ("project the optical centre", lambda: avservo.PinholeCamera().project([0, 0, 0]), None),
        (
            "Camera(distance=0.5).project behind",
            lambda: avservo.Camera(distance=0.5).project([1.0, 0, 0.5]),
            None,
        ),
        ("from_urdf of 50 MB", lambda: avservo.SerialChain.from_urdf(big_urdf(250_000)), "urdf"),
        (
            "from_urdf of 12 MB (60,000 links)",
            lambda: avservo.SerialChain.from_urdf(big_urdf(60_000)),
            "urdf",
        ),
        ("from_mjcf including a FIFO", lambda: mjcf_with_fifo(), None),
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
    ap.add_argument("--seed", type=int, default=0, help="the walk's random values")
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

    W = load_test_module("campaign")
    walk = W.cases(random.Random(args.seed), extra=int(round(2 * k)))

    def walk_case(case):
        return W.classify(case)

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
    if not only or "walk" in only:
        t0 = time.perf_counter()
        counts = table["settings walk"]
        for c in walk:
            kind, detail = in_child(lambda c=c: walk_case(c), args.timeout, args.mem_mb * 1_000_000)
            counts[kind] += 1
            counts["cases"] += 1
            if kind != "good":
                failures.append(
                    {"target": f"walk: {c.target}", "class": kind, "detail": detail, "case": repr(c)}
                )
        print(f"settings walk: {counts['cases']} cases in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    if not only or "probes" in only:
        counts = table["hand-written probes"]
        for pname, call, *where in probes(P):
            # the scenario whose fields a refusal may name (None: the call's arguments)
            sc = where[0] if where else P.base("paper", sampled=True)
            kind, detail = in_child(
                lambda call=call, sc=sc: P.classify(call, sc, False),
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

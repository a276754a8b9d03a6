"""Issue 15, the parts after Ctrl-C and strict numbers: memory estimates and MemoryError,
fail-fast caps of batches and sweeps, finite results (V included), and the standalone
controllers' finiteness check."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import avservo
from avservo import ConfigError, DivergenceError


@pytest.fixture
def limit():
    """Sets a memory limit for one test and restores the default afterwards."""
    yield avservo.set_memory_limit
    avservo.set_memory_limit(None)


def short(sc, duration=0.05):
    sc.duration = duration
    return sc


# --- memory -------------------------------------------------------------------------------


def test_default_limit_is_half_the_available_memory():
    avservo.set_memory_limit(None)
    avail = avservo._core.memory_available()
    assert avail > 0
    assert avservo.memory_limit() == pytest.approx(0.5 * avail, rel=0.05)


def test_estimate_is_rows_times_columns_times_8():
    sc = short(avservo.paper_scenario(), 0.1)  # 100 steps: 101 rows
    res = avservo.simulate(sc, check_stiffness=False)
    # the recorded arrays of the core's record: t, q, qd, x, xdot, x_d, xd_d, u, z, z_hat, s,
    # theta_d, theta_k, theta_z, V
    cols = 1 + 3 + 3 + 2 * 4 + 3 + 1 + 1 + 3 + 10 + 6 + 3 + 1
    assert len(res.t) == 101
    assert avservo.memory.estimate_bytes(sc) == 101 * cols * 8
    assert avservo.memory.estimate_bytes(sc, record_every=10) == (10 + 1) * cols * 8


def test_chain_and_sampled_estimates():
    sc = short(avservo.scenario("ur5"), 0.1)
    total, n, m, dims = avservo._core.chain_record_bytes(sc.to_core(), 1)
    assert (n, m) == (6, 1)
    assert total == 101 * (2 + 4 * n + 10 * m + sum(dims)) * 8
    sc.sampling = avservo.Sampling(control_rate_hz=1000.0)
    rows = 101
    assert avservo.memory.estimate_bytes(sc) == rows * (2 + 7 * n + 14 * m + sum(dims)) * 8


@pytest.mark.parametrize("kind", ["paper", "paper-sampled", "chain", "chain-sampled"])
def test_a_run_over_the_limit_is_refused_naming_estimate_limit_and_knob(limit, kind):
    if kind.startswith("paper"):
        sc = short(avservo.paper_scenario(), 0.5)
    else:
        sc = short(avservo.scenario("ur5"), 0.5)
    if kind.endswith("sampled"):
        sc.sampling = avservo.Sampling()
    need = avservo.memory.estimate_bytes(sc)
    limit(need / 2)
    with pytest.raises(ConfigError) as e:
        avservo.simulate(sc, check_stiffness=False)
    assert e.value.field == "duration"
    msg = str(e.value)
    assert "memory limit" in msg and "estimated" in msg and "set_memory_limit" in msg
    limit(need * 1.01)
    assert len(avservo.simulate(sc, check_stiffness=False).t) > 1


def test_record_every_is_the_knob_when_set(limit):
    sc = short(avservo.paper_scenario(), 0.5)
    limit(avservo.memory.estimate_bytes(sc, 2) / 2)
    with pytest.raises(ConfigError) as e:
        avservo.simulate_many([sc], record_every=2)
    assert e.value.field == "record_every"
    with pytest.raises(ConfigError) as e:
        avservo.simulate(short(avservo.scenario("ur5"), 0.5), record_every=2)
    assert e.value.field == "record_every"


def test_a_batch_counts_every_record_held_at_once(limit):
    scs = [short(avservo.paper_scenario(), 0.2) for _ in range(4)]
    one = avservo.memory.estimate_bytes(scs[0])
    limit(2.5 * one)  # each run fits, four do not
    with pytest.raises(ConfigError) as e:
        avservo.simulate_many(scs)
    assert e.value.field == "scenarios"
    assert "4 runs" in str(e.value)
    assert len(avservo.simulate_many(scs[:2])) == 2
    # chains go through simulate on a thread pool: counted too
    chains = [short(avservo.scenario("ur5"), 0.2) for _ in range(4)]
    limit(2.5 * avservo.memory.estimate_bytes(chains[0]))
    with pytest.raises(ConfigError) as e:
        avservo.simulate_many(chains)
    assert e.value.field == "scenarios"


def test_set_memory_limit_refuses_bad_values():
    for bad in (0, -1, "1e9", True, math.nan):
        with pytest.raises(ConfigError) as e:
            avservo.set_memory_limit(bad)
        assert e.value.field == "memory_limit"
    avservo.set_memory_limit(math.inf)
    assert avservo.memory_limit() == math.inf
    avservo.set_memory_limit(None)


MEMORY_CHILD = textwrap.dedent(
    """
    import resource, sys
    import avservo
    avservo.set_memory_limit(float("inf"))   # no estimate: the allocation itself must fail
    sc = avservo.{make}
    sc.duration = {duration}
    {sampling}
    resource.setrlimit(resource.RLIMIT_AS, ({cap}, {cap}))
    try:
        avservo.simulate(sc, check_stiffness=False)
    except MemoryError as e:
        print("MemoryError", e)
        sys.exit(0)
    sys.exit(3)
    """
)


@pytest.mark.parametrize(
    "make, duration, sampling",
    [
        ("paper_scenario()", 1900.0, ""),
        ("scenario('ur5')", 1900.0, ""),
        ("paper_scenario()", 900.0, "sc.sampling = avservo.Sampling(control_rate_hz=2000.0)"),
    ],
)
def test_an_allocation_failure_is_memory_error_not_an_abort(make, duration, sampling):
    import resource

    # the address space in use after import, plus 300 MB: the records (0.5-1.4 GB) cannot fit
    probe = subprocess.run(
        [sys.executable, "-c", "import avservo, resource; print(open('/proc/self/statm').read().split()[0])"],
        capture_output=True,
        text=True,
        check=True,
    )
    pages = int(probe.stdout.split()[0])
    cap = pages * resource.getpagesize() + 300_000_000
    code = MEMORY_CHILD.format(make=make, duration=duration, sampling=sampling, cap=cap)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, (r.returncode, r.stdout, r.stderr[-2000:])
    assert "out of memory" in r.stdout


# --- fail fast ------------------------------------------------------------------------------


def test_sweep_refuses_huge_samples_at_once():
    import time

    base = short(avservo.paper_scenario())
    t0 = time.perf_counter()
    for samples in (10**20, avservo.run.batch.MAX_RUNS + 1):
        with pytest.raises(ConfigError) as e:
            avservo.sweep(base, {"camera.distance": avservo.Uniform(-0.1, 0.1)}, samples=samples)
        assert e.value.field == "samples"
    assert time.perf_counter() - t0 < 1.0


def test_sweep_refuses_too_many_plant_steps_and_grid_points():
    base = avservo.paper_scenario()  # 20 s at 1 ms: 2e4 steps a run
    with pytest.raises(ConfigError) as e:
        avservo.sweep(base, {"camera.distance": avservo.Uniform(-0.1, 0.1)}, samples=600_000)
    assert e.value.field == "samples" and "plant steps" in str(e.value)
    grid = avservo.Grid(list(np.linspace(1.0, 2.0, 1001)))
    with pytest.raises(ConfigError) as e:
        avservo.sweep(base, {"camera.distance": grid, "camera.height": grid}, samples=None)
    assert e.value.field == "vary" and "runs" in str(e.value)


def test_simulate_many_refuses_too_many_plant_steps():
    sc = avservo.paper_scenario()
    sc.duration = 1e6  # 1e9 steps: within one run's cap
    with pytest.raises(ConfigError) as e:
        avservo.simulate_many([sc] * 11, summary=True)
    assert e.value.field == "scenarios" and "plant steps" in str(e.value)
    s2 = short(avservo.paper_scenario(), 1000.0)
    s2.sampling = avservo.Sampling(control_rate_hz=1000.0, substeps=1000)  # 1e9 steps
    with pytest.raises(ConfigError) as e:
        avservo.simulate_many([s2] * 11, summary=True)
    assert e.value.field == "scenarios"


# --- finite or failed -----------------------------------------------------------------------


def _all_finite(res):
    for name in ("t", "q", "qd", "x", "u", "lyapunov"):
        a = np.asarray(getattr(res, name), dtype=float)
        assert np.all(np.isfinite(a)), name


def _wide(monkeypatch, name):
    """The range ``name`` of avservo.ranges widened to every finite value >= 0, to reach the
    core's own checks behind it."""
    monkeypatch.setattr(avservo.ranges, name, avservo.ranges.Range(0.0, 1.7e308, "", zero=True))


def test_huge_armature_is_refused_by_its_range_and_stops_with_v_named_behind_it(monkeypatch):
    sc = short(avservo.paper_scenario())
    sc.robot.armature = [1e300] * 3
    with pytest.raises(ConfigError) as c:
        avservo.simulate(sc, check_stiffness=False)
    assert c.value.field == "robot.armature" and "1e6 kg m^2" in str(c.value)
    _wide(monkeypatch, "ARMATURE")  # the core's check of V, behind the range
    with pytest.raises(DivergenceError) as e:
        avservo.simulate(sc, check_stiffness=False)
    assert "Lyapunov function V" in e.value.cause and "not finite" in e.value.cause
    assert e.value.t == 0.0
    if e.value.partial is not None and len(e.value.partial.t):
        _all_finite(e.value.partial)
    # a large but representable V runs
    sc.robot.armature = [1e6] * 3
    _all_finite(avservo.simulate(sc, check_stiffness=False))


def test_huge_link_inertia_is_refused_or_stops_naming_v():
    sc = short(avservo.paper_scenario())
    sc.robot.inertia_transverse = [1e300, 1e300]
    with pytest.raises((DivergenceError, ConfigError)) as e:
        avservo.simulate(sc, check_stiffness=False)
    if isinstance(e.value, ConfigError):
        assert e.value.field == "robot.inertia_transverse"
    else:
        assert "Lyapunov function V" in e.value.cause


def test_huge_inertia_in_the_sampled_mode_names_v(monkeypatch):
    sc = short(avservo.paper_scenario())
    sc.robot.armature = [1e300] * 3
    sc.sampling = avservo.Sampling(control_rate_hz=1000.0)
    _wide(monkeypatch, "ARMATURE")
    with pytest.raises(DivergenceError) as e:
        avservo.simulate(sc, check_stiffness=False)
    assert "Lyapunov function V" in e.value.cause


def test_chain_huge_inertia_names_v():
    sc = short(avservo.scenario("paper-chain"))
    for link in sc.robot.links:
        link.inertia = np.eye(3) * 1e300
    with pytest.raises((DivergenceError, ConfigError)) as e:
        avservo.simulate(sc, check_stiffness=False)
    if isinstance(e.value, DivergenceError):
        assert "V" in e.value.cause or "non-finite" in e.value.cause


def _measurement(sc):
    ctl = avservo.AdaptiveController(sc)
    res = avservo.simulate(short(sc.copy(), 0.002), check_stiffness=False)
    return ctl, res


def _snapshot(ctl):
    return {k: np.array(v, copy=True) for k, v in ctl.estimates.items()}


@pytest.mark.parametrize("name", ["paper", "ur5"])
def test_controller_raises_on_nonfinite_output_and_keeps_its_estimates(name):
    sc = avservo.paper_scenario() if name == "paper" else avservo.scenario("ur5")
    ctl, res = _measurement(sc)
    q, qd = np.asarray(res.q[0]), np.asarray(res.qd[0])
    x = np.asarray(res.x[0]).reshape(-1)
    xdot = np.asarray(res.xdot[0]).reshape(-1)
    ctl.step(0.0, q, qd, x, xdot, 1e-3)
    before = _snapshot(ctl)
    bad_inputs = [
        (q, qd, x * np.nan, xdot, ConfigError),
        (q, qd, x, xdot + 1e308, DivergenceError),
        (q, qd + 1e308, x, xdot, DivergenceError),
        (q, qd + 1e200, x, xdot, DivergenceError),
    ]
    for bq, bqd, bx, bxd, kind in bad_inputs:
        with np.errstate(all="ignore"):
            with pytest.raises(kind) as e:
                ctl.step(0.001, bq, bqd, bx, bxd, 1e-3)
        if kind is DivergenceError:
            assert "not finite" in e.value.cause and "controller's" in e.value.cause
        after = _snapshot(ctl)
        for k in before:
            np.testing.assert_array_equal(after[k], before[k])
    # a step whose rates overflow the estimates (a huge dt) also leaves them unchanged
    with pytest.raises(DivergenceError):
        ctl.step(0.001, q, qd, x + 50.0, xdot + 1e4, 1e305)
    for k, v in _snapshot(ctl).items():
        np.testing.assert_array_equal(v, before[k])
    # and it still works
    out = ctl.step(0.001, q, qd, x, xdot, 1e-3)
    assert np.all(np.isfinite(out.u))


@pytest.mark.parametrize("name", ["paper", "ur5"])
def test_controller_evaluate_raises_on_huge_measurement(name):
    sc = avservo.paper_scenario() if name == "paper" else avservo.scenario("ur5")
    ctl, res = _measurement(sc)
    est = _snapshot(ctl)
    q, qd = np.asarray(res.q[0]), np.asarray(res.qd[0])
    x = np.asarray(res.x[0]).reshape(-1)
    xdot = np.asarray(res.xdot[0]).reshape(-1)
    with pytest.raises(DivergenceError) as e:
        ctl.evaluate(0.0, q, qd + 1e308, x, xdot, est["theta_d"], est["theta_k"], est["theta_z"])
    assert "not finite" in str(e.value)

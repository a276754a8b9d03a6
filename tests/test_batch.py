"""avservo.simulate_many: parallel batches in Rust, each run identical to avservo.simulate."""

from __future__ import annotations

import threading

import numpy as np
import pytest

import avservo
from avservo import _core
from avservo.run import batch
from avservo.run.result import ARRAY_FIELDS

DURATION = 0.5  # s: 501 steps per run, a few ms each


def _short(duration: float = DURATION) -> avservo.Scenario:
    sc = avservo.paper_scenario()
    sc.duration = duration
    return sc


def _divergent(duration: float = DURATION) -> avservo.Scenario:
    """The paper's literal L_k = L_z = 10 I: z_hat leaves (0, inf) at t = 0.019 s (README)."""
    sc = _short(duration)
    sc.gains.l_k = 10.0
    sc.gains.l_z = 10.0
    return sc


def _mixed() -> list[avservo.Scenario]:
    """Distinct scenarios (different plants, gains, start, step) with a divergent one inside."""
    out = []
    for i in range(5):
        sc = _short()
        sc.camera.distance = 2.0 + 0.05 * i
        sc.robot.link_lengths = [0.5, 0.5 - 0.01 * i, 0.5 + 0.01 * i]
        sc.gains.kp = 0.3 + 0.02 * i
        sc.q0 = [0.3 - 0.01 * i, -0.6, 0.6]
        out.append(sc)
    out[3].dt = 5e-4
    out.insert(2, _divergent())
    return out


def _bitwise_equal(a: avservo.SimResult, b: avservo.SimResult) -> bool:
    return all(
        getattr(a, f).dtype == getattr(b, f).dtype
        and getattr(a, f).shape == getattr(b, f).shape
        and getattr(a, f).tobytes() == getattr(b, f).tobytes()
        for f in ARRAY_FIELDS
    )


def _reference(sc: avservo.Scenario) -> avservo.SimResult | avservo.DivergenceError:
    # simulate_many runs what it is given; simulate() would first refuse the stiff one
    try:
        return avservo.simulate(sc, check_stiffness=False)
    except avservo.DivergenceError as e:
        return e


@pytest.fixture(scope="module")
def mixed() -> list[avservo.Scenario]:
    return _mixed()


@pytest.fixture(scope="module")
def reference(mixed) -> list[avservo.SimResult | avservo.DivergenceError]:
    return [_reference(sc) for sc in mixed]


def _check_same(got, want) -> None:
    assert len(got) == len(want)
    for i, (g, w) in enumerate(zip(got, want, strict=True)):
        assert type(g) is type(w), f"item {i}"
        if isinstance(w, avservo.DivergenceError):
            assert g.t == w.t and g.cause == w.cause and str(g) == str(w)
            assert isinstance(g.partial, avservo.SimResult)
            assert g.partial == w.partial and _bitwise_equal(g.partial, w.partial)
        else:
            assert g == w, f"item {i}"
            assert _bitwise_equal(g, w), f"item {i}"


# ----------------------------------------------------------------------- results and order


def test_results_in_input_order_and_identical_to_simulate(mixed, reference):
    got = avservo.simulate_many(mixed)
    _check_same(got, reference)
    # In input order: each result carries (a copy of) its own scenario and its own time grid.
    for g, sc in zip(got, mixed, strict=True):
        res = g.partial if isinstance(g, avservo.DivergenceError) else g
        assert res.scenario == sc and res.scenario is not sc
        assert res.t[1] == pytest.approx(sc.dt)
    complete = [g for g in got if isinstance(g, avservo.SimResult)]
    assert len(complete) == 5
    assert all(len(g) == round(g.scenario.duration / g.scenario.dt) + 1 for g in complete)
    # The runs differ from each other (otherwise the order would not be checked).
    assert len({g.x[-1].tobytes() for g in complete}) == len(complete)


@pytest.mark.parametrize("workers", [1, 2, 7])
def test_identical_whatever_the_number_of_workers(mixed, reference, workers):
    _check_same(avservo.simulate_many(mixed, workers=workers), reference)


def test_same_scenario_repeated_gives_identical_runs():
    sc = _short()
    got = avservo.simulate_many([sc] * 4, workers=2)
    assert all(_bitwise_equal(g, got[0]) for g in got)
    assert len({id(g.scenario) for g in got}) == 4  # each result has its own copy


def test_divergence_stays_in_its_slot(mixed):
    got = avservo.simulate_many(mixed, workers=2)
    err = got[2]
    assert isinstance(err, avservo.DivergenceError) and isinstance(err, RuntimeError)
    assert err.t == pytest.approx(0.019)
    assert "z_hat" in err.cause and "(0, inf)" in err.cause
    # The partial result holds the steps t_0 .. t_diverged.
    assert isinstance(err.partial, avservo.SimResult)
    assert err.partial.t[-1] == pytest.approx(err.t)
    assert len(err.partial) == round(err.t / mixed[2].dt) + 1
    assert np.all(np.isfinite(err.partial.x))
    # Its neighbours ran to the end.
    for i in (1, 3):
        assert isinstance(got[i], avservo.SimResult)
        assert got[i].t[-1] == pytest.approx(mixed[i].duration)


def test_only_divergent_runs():
    got = avservo.simulate_many([_divergent(), _divergent(0.1)], workers=2)
    assert all(isinstance(g, avservo.DivergenceError) for g in got)
    assert got[0].t == got[1].t == pytest.approx(0.019)


def test_input_is_not_modified_and_any_sequence_works(mixed):
    before = [sc.copy() for sc in mixed]
    got = avservo.simulate_many(tuple(mixed[:2]))
    assert mixed == before
    got[0].scenario.camera.distance = 9.0
    assert mixed[0].camera.distance != 9.0
    gen = avservo.simulate_many(sc for sc in mixed[:2])
    assert all(a == b for a, b in zip(got, gen, strict=True))


def test_empty_batch():
    assert avservo.simulate_many([]) == []
    s = avservo.simulate_many([], summary=True)
    assert set(s) == set(avservo.SUMMARY_FIELDS)
    assert all(len(v) == 0 for v in s.values())
    assert s["steps"].dtype == np.int64 and s["diverged"].dtype == bool


# -------------------------------------------------------------------------- record_every


@pytest.mark.parametrize("k", [1, 2, 7, 50, 501, 1000])
def test_record_every_keeps_every_kth_row(mixed, reference, k):
    got = avservo.simulate_many(mixed, workers=2, record_every=k)
    for g, full in zip(got, reference, strict=True):
        complete = not isinstance(full, avservo.DivergenceError)
        if not complete:
            assert isinstance(g, avservo.DivergenceError)
            assert g.t == full.t and g.cause == full.cause
            g, full = g.partial, full.partial
        # every k-th row from t = 0, and the last row of a complete run
        rows = list(range(0, len(full), k))
        if complete and rows[-1] != len(full) - 1:
            rows.append(len(full) - 1)
        assert len(g) == len(rows)
        for f in ARRAY_FIELDS:
            want = getattr(full, f)[rows]
            assert getattr(g, f).shape == want.shape, f
            assert getattr(g, f).tobytes() == want.tobytes(), f
    n = len(reference[0]) - 1 if isinstance(reference[0], avservo.SimResult) else None
    if n is not None:
        steps = sorted({*range(0, n + 1, k), n})
        assert got[0].t.tolist() == pytest.approx([i * 1e-3 for i in steps])


def test_record_every_bounds_memory():
    sc = _short(2.0)
    full = avservo.simulate_many([sc], record_every=1)[0]
    thin = avservo.simulate_many([sc], record_every=100)[0]
    assert len(thin) == 21 and len(full) == 2001
    assert sum(a.nbytes for a in thin.arrays().values()) * 90 < sum(a.nbytes for a in full.arrays().values())


def test_step_cap_names_the_scenario():
    sc = _short(2500.0)  # 2.5e6 steps: above the cap of 2e6 recorded rows
    with pytest.raises(avservo.ConfigError) as ei:
        avservo.simulate_many([_short(), sc])
    assert ei.value.field == "scenarios[1].duration"
    assert "record_every" in str(ei.value)


# ------------------------------------------------------------------------------- summary


def _summary_of(res: avservo.SimResult, tail_from: float) -> dict[str, float]:
    e = res.image_error
    tail = e[res.t >= tail_from - 1e-12]
    return {
        "final_error_px": e[-1],
        "peak_error_px": e.max(),
        "rms_error_px": np.sqrt(np.mean(e**2)),
        "tail_peak_error_px": tail.max() if tail.size else np.nan,
        "peak_torque_Nm": np.abs(res.u).max(),
        "steps": len(res),
    }


@pytest.mark.parametrize("tail_from", [0.25, 0.5])
def test_summary_matches_the_full_runs(mixed, reference, tail_from):
    s = avservo.simulate_many(mixed, workers=2, summary=True, tail_from=tail_from)
    assert list(s) == list(avservo.SUMMARY_FIELDS)
    n = len(mixed)
    assert all(len(v) == n for v in s.values())
    assert s["steps"].dtype == np.int64 and s["diverged"].dtype == bool
    for i, full in enumerate(reference):
        diverged = isinstance(full, avservo.DivergenceError)
        res = full.partial if diverged else full
        want = _summary_of(res, tail_from)
        for k in ("final_error_px", "peak_error_px", "peak_torque_Nm", "steps"):
            assert s[k][i] == want[k], (i, k)
        assert s["rms_error_px"][i] == pytest.approx(want["rms_error_px"], rel=1e-12)
        assert s["diverged"][i] == diverged
        if diverged:
            assert s["t_diverged"][i] == full.t and s["cause"][i] == full.cause
            assert np.isnan(s["tail_peak_error_px"][i])  # it stopped before tail_from
        else:
            assert np.isnan(s["t_diverged"][i]) and s["cause"][i] is None
            assert s["tail_peak_error_px"][i] == want["tail_peak_error_px"]
    # The complete runs converge: their tail error is small next to the initial 40.9 px.
    assert np.all(s["tail_peak_error_px"][~s["diverged"]] < 0.15 * s["peak_error_px"][~s["diverged"]])
    assert np.all(s["peak_error_px"] > 40.0)


def test_summary_mode_identical_for_any_workers_and_summarize_many(mixed):
    a = avservo.simulate_many(mixed, workers=1, summary=True)
    b = avservo.summarize_many(mixed, workers=2)
    assert a["cause"] == b["cause"]
    for k in avservo.SUMMARY_FIELDS:
        if k != "cause":
            assert np.array_equal(a[k], b[k], equal_nan=True), k


def _chains() -> list[avservo.Scenario]:
    """Continuous-time chains: two that converge, one that diverges at once (L_z 1e6 times
    the design's), and one with a Python null-space callback; then sampled-data loops: the
    paper's and ur5-triangle behind their realistic cameras (noise, latency, encoders, torque
    limits), and the paper's literal L_k = L_z = 10 I behind a 1 kHz hold, which diverges."""
    ur5 = avservo.scenario("ur5")
    ur5.duration = 0.3
    tri = avservo.scenario("ur5-triangle")
    tri.duration = 0.2
    bad = ur5.copy()
    bad.gains.l_z = np.asarray(bad.gains.l_z) * 1e6
    cb = ur5.copy()
    cb.redundancy = avservo.Redundancy(kind="callback", psi=lambda q: -0.5 * np.asarray(q))
    paper = avservo.scenario("paper_realistic")
    paper.duration = 0.3
    tri_cam = avservo.scenario("ur5-triangle-realistic")
    tri_cam.duration = 0.2
    paper_bad = _divergent(0.3)
    paper_bad.sampling = avservo.Sampling(control_rate_hz=1000)
    return [ur5, tri, bad, cb, paper, tri_cam, paper_bad]


def test_summaries_run_in_the_core_and_follow_the_runs(monkeypatch):
    """Chains (continuous time) and every sampled-data loop are summarised by the core's batch,
    as the paper's continuous-time runs are: no record, no Python per run; a null-space
    callback (Python at every stage) still runs through simulate. Every summary is the run's,
    by the definitions of the paper's batch."""
    scs = _chains()
    want = [_reference(sc) for sc in scs]
    ran: list[int] = []
    one = batch._simulate_one

    def counted(i, sc, every, tail_from=None):
        ran.append(i)
        return one(i, sc, every, tail_from)

    monkeypatch.setattr(batch, "_simulate_one", counted)
    s = avservo.summarize_many(scs, workers=2, tail_from=0.1)
    assert ran == [3]  # only the callback's
    for i, full in enumerate(want):
        diverged = isinstance(full, avservo.DivergenceError)
        res = full.partial if diverged else full
        ref = _summary_of(res, 0.1)
        for k in ("final_error_px", "peak_error_px", "peak_torque_Nm", "steps"):
            assert s[k][i] == ref[k], (i, k)
        assert s["rms_error_px"][i] == pytest.approx(ref["rms_error_px"], rel=1e-12)
        assert s["diverged"][i] == diverged
        if diverged:
            # the core's cause; simulate may append its diagnosis ("; likely cause: ...")
            assert s["t_diverged"][i] == full.t and full.cause.startswith(s["cause"][i])
        else:
            assert s["tail_peak_error_px"][i] == ref["tail_peak_error_px"] and s["cause"][i] is None
    assert s["diverged"].tolist() == [False, False, True, False, False, False, True]
    assert s["peak_torque_Nm"][5] <= 150.0  # the applied torque, within ur5-triangle-realistic's limits
    one_worker = avservo.summarize_many(scs, workers=1, tail_from=0.1)
    for k in avservo.SUMMARY_FIELDS:
        if k != "cause":
            assert np.array_equal(one_worker[k], s[k], equal_nan=True), k


def test_a_bad_chain_in_a_batch_of_summaries_is_named():
    scs = _chains()[:2]
    scs[1].q0 = [0.0] * 5  # a 6-joint arm
    with pytest.raises(avservo.ConfigError) as ei:
        avservo.summarize_many(scs)
    assert ei.value.field.startswith("scenarios[1].q0")
    with pytest.raises(avservo.ConfigError) as ei:
        _core.chain_summarize_many([scs[0]._to_core(), _chains()[3]._to_core()])
    assert ei.value.field == "scenarios[1].redundancy.kind" and "callback" in str(ei.value)
    sampled = _chains()[4:6]
    sampled[1].sampling.control_rate_hz = -5.0
    with pytest.raises(avservo.ConfigError) as ei:
        avservo.summarize_many(sampled)
    assert ei.value.field == "scenarios[1].sampling.control_rate_hz"


def test_summary_mode_ignores_the_step_cap():
    """Summaries keep no rows, so a run longer than the recording cap is fine."""
    sc = _divergent(2500.0)  # would be 2.5e6 rows; diverges at 0.019 s anyway
    s = avservo.simulate_many([sc], summary=True)
    assert s["diverged"][0] and s["steps"][0] == 20


# ---------------------------------------------------------------------------- bad inputs


def _field_of(call) -> str:
    with pytest.raises(avservo.ConfigError) as ei:
        call()
    assert isinstance(ei.value, ValueError)
    assert ei.value.field in str(ei.value)
    return ei.value.field


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"workers": 0}, "workers"),
        ({"workers": -2}, "workers"),
        ({"workers": 1.5}, "workers"),
        ({"workers": True}, "workers"),
        ({"record_every": 0}, "record_every"),
        ({"record_every": 2.0}, "record_every"),
        ({"record_every": "3"}, "record_every"),
        ({"tail_from": float("nan"), "summary": True}, "tail_from"),
        ({"chunk_size": 0}, "chunk_size"),
        ({"chunk_size": True}, "chunk_size"),
        ({"client": "tcp://localhost:8786"}, "client"),
    ],
)
def test_bad_arguments_name_the_field(kwargs, field):
    assert _field_of(lambda: avservo.simulate_many([_short(0.01)], **kwargs)) == field


def test_bad_scenario_list():
    sc = _short(0.01)
    assert _field_of(lambda: avservo.simulate_many([sc, "paper"])) == "scenarios[1]"
    assert _field_of(lambda: avservo.simulate_many([sc, sc, None])) == "scenarios[2]"
    assert _field_of(lambda: avservo.simulate_many(sc)) == "scenarios"
    assert _field_of(lambda: avservo.simulate_many(42)) == "scenarios"


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda s: setattr(s, "dt", -1e-3), "dt"),
        (lambda s: setattr(s, "duration", float("inf")), "duration"),
        (lambda s: setattr(s.gains, "kp", [[1.0, 2.0], [3.0, 1.0]]), "gains.kp"),
        (lambda s: setattr(s.camera, "distance", 0.0), "camera.distance"),
        (lambda s: setattr(s.robot, "masses", [1.0]), "robot.masses"),
        (lambda s: setattr(s, "q0", [0.0, 0.0]), "q0"),
    ],
)
def test_bad_scenario_inside_names_its_index(edit, field):
    scs = [_short(0.01) for _ in range(4)]
    edit(scs[2])
    with pytest.raises(avservo.ConfigError) as ei:
        avservo.simulate_many(scs)
    assert ei.value.field == f"scenarios[2].{field}"
    assert "scenarios[2]" in str(ei.value)
    # simulate() names the same field without the index.
    with pytest.raises(avservo.ConfigError) as single:
        avservo.simulate(scs[2])
    assert single.value.field == field


def test_bad_scenario_is_reported_before_anything_runs(monkeypatch):
    ran = []
    monkeypatch.setattr(batch, "_run_chunk_records", lambda *a: ran.append(a) or [])
    bad = _short(0.01)
    bad.dt = 0.0
    with pytest.raises(avservo.ConfigError):
        avservo.simulate_many([_short(0.01), bad])
    assert not ran


# ----------------------------------------------------------------------------------- GIL


@pytest.mark.parametrize("summary", [False, True])
def test_gil_is_released_during_the_batch(monkeypatch, summary):
    """While the Rust batch runs in a background thread, the main thread keeps running Python.

    The counter is read by the batch thread just before and just after the Rust call: if the
    GIL were held for the whole call, the main thread could not advance it in between.
    """
    counter = [0]
    marks: dict[str, int] = {}
    started, finished = threading.Event(), threading.Event()
    name = "_run_chunk_summary" if summary else "_run_chunk_records"
    real = getattr(batch, name)

    def wrapped(*args):
        marks["before"] = counter[0]
        started.set()
        try:
            return real(*args)
        finally:
            marks["after"] = counter[0]
            finished.set()

    monkeypatch.setattr(batch, name, wrapped)
    scs = [_short(4.0) for _ in range(8)]  # 8 x 4000 steps, ~0.1 s of Rust on one thread
    out: list = []
    th = threading.Thread(
        target=lambda: out.append(avservo.simulate_many(scs, workers=1, summary=summary, progress=False))
    )
    th.start()
    assert started.wait(30)
    while not finished.is_set():
        for _ in range(200):  # plain Python work ...
            counter[0] += 1
        finished.wait(1e-4)  # ... and a short wait, so the batch thread can take the GIL back
    th.join(30)
    assert out, "the batch did not finish"
    advanced = marks["after"] - marks["before"]
    assert advanced >= 2000, f"the main thread advanced only {advanced} during the Rust batch"
    assert len(out[0]["steps"] if summary else out[0]) == len(scs)


@pytest.mark.parametrize(("n", "size"), [(0, 3), (1, 3), (7, 3), (9, 3), (10, 16), (257, 16)])
def test_the_chunks_of_a_batch_partition_it(n, size):
    """Each scenario is in exactly one chunk, in order, none larger than the chunk size (an
    overlap would run a scenario twice and count it twice on the progress bar)."""
    from avservo.run.batch import _chunks

    parts = _chunks(n, size)
    assert [i for r in parts for i in r] == list(range(n))
    assert all(0 < len(r) <= size for r in parts)

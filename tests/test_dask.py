"""simulate_many and sweep on a Dask cluster (client=): a LocalCluster of two worker processes
on this machine stands in for a real cluster. Results must equal the local run exactly."""

from __future__ import annotations

import pickle
import subprocess
import sys

import numpy as np
import pytest

import avservo
from avservo.run.result import ARRAY_FIELDS

distributed = pytest.importorskip("distributed")

DURATION = 0.3  # s


def _short(duration: float = DURATION) -> avservo.Scenario:
    sc = avservo.paper_scenario()
    sc.duration = duration
    return sc


def _batch() -> list[avservo.Scenario]:
    out = []
    for i in range(9):
        sc = _short()
        sc.camera.distance = 1.9 + 0.03 * i
        sc.robot.masses = [10.0 + i, 10.0 - 0.5 * i]
        out.append(sc)
    bad = _short()
    bad.gains.l_k = 10.0
    bad.gains.l_z = 10.0  # diverges at t = 0.019 s
    out.insert(4, bad)
    return out


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    c = distributed.Client(cluster)
    try:
        yield c
    finally:
        c.close()
        cluster.close()


def _bitwise_equal(a: avservo.SimResult, b: avservo.SimResult) -> bool:
    return a == b and all(getattr(a, f).tobytes() == getattr(b, f).tobytes() for f in ARRAY_FIELDS)


def test_divergence_error_pickles():
    try:
        avservo.simulate(_batch()[4], check_stiffness=False)  # refused before the run otherwise
    except avservo.DivergenceError as e:
        err = e
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is avservo.DivergenceError
    assert back.t == err.t == pytest.approx(0.019) and back.cause == err.cause and str(back) == str(err)
    assert isinstance(back.partial, avservo.SimResult) and _bitwise_equal(back.partial, err.partial)
    cfg = pickle.loads(pickle.dumps(avservo.ConfigError("bad x", "x", "a number")))
    assert (cfg.field, cfg.expected, str(cfg)) == ("x", "a number", "bad x")


@pytest.mark.parametrize("chunk_size", [3, None])
def test_simulate_many_on_dask_equals_local(client, chunk_size):
    scs = _batch()
    local = avservo.simulate_many(scs)
    remote = avservo.simulate_many(scs, client=client, chunk_size=chunk_size, record_every=2)
    remote_full = avservo.simulate_many(scs, client=client, chunk_size=chunk_size)
    local_thin = avservo.simulate_many(scs, record_every=2)
    for got, want in ((remote_full, local), (remote, local_thin)):
        assert len(got) == len(want) == 10
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            assert type(g) is type(w), i
            if isinstance(w, avservo.DivergenceError):
                assert i == 4
                assert g.t == w.t and g.cause == w.cause and str(g) == str(w)
                assert _bitwise_equal(g.partial, w.partial)
                assert g.partial.scenario == scs[i]
            else:
                assert _bitwise_equal(g, w), i
                assert g.scenario == scs[i]


def test_several_chunks_run_as_separate_tasks(client):
    """chunk_size=2 makes 5 tasks for 10 runs, each a Rust batch on a worker process."""
    scs = _batch()
    with distributed.get_task_stream(client) as ts:
        got = avservo.simulate_many(scs, client=client, chunk_size=2, summary=True)
    tasks = [t for t in ts.data if "_run_chunk_summary" in str(t["key"])]
    assert len(tasks) == 5
    assert {t["worker"] for t in tasks} <= set(client.scheduler_info()["workers"])
    assert len(got["steps"]) == 10 and got["diverged"].tolist() == [i == 4 for i in range(10)]


def test_summary_on_dask_equals_local(client):
    scs = _batch()
    local = avservo.simulate_many(scs, summary=True, tail_from=0.2)
    remote = avservo.simulate_many(scs, summary=True, tail_from=0.2, client=client, chunk_size=3)
    assert list(remote) == list(local)
    assert remote["cause"] == local["cause"] and remote["diverged"][4]
    for k in local:
        if k != "cause":
            assert remote[k].dtype == local[k].dtype, k
            assert np.array_equal(remote[k], local[k], equal_nan=True), k


def test_sweep_on_dask_equals_local(client):
    pd = pytest.importorskip("pandas")
    vary = {
        "robot.link_lengths": avservo.Uniform(-0.2, 0.2),  # some of these diverge
        "camera.distance": avservo.Grid([-0.1, 0.1], mode="relative"),
    }
    local = avservo.sweep(_short(), vary, samples=8, seed=4, progress=False)
    remote = avservo.sweep(_short(), vary, samples=8, seed=4, client=client, chunk_size=3, progress=False)
    pd.testing.assert_frame_equal(remote, local, check_exact=True)
    assert len(local) == 16 and 0 < local["diverged"].sum() < 16
    as_dict = avservo.sweep(_short(), vary, samples=8, seed=4, client=client, as_frame=False)
    assert np.array_equal(as_dict["final_error_px"], local["final_error_px"].to_numpy())


def test_progress_bar_on_dask(client, capsys):
    pytest.importorskip("tqdm")
    avservo.simulate_many(_batch(), client=client, chunk_size=4, summary=True, progress=True)
    err = capsys.readouterr().err
    assert "10/10" in err


def test_bad_input_is_reported_before_submitting(client):
    bad = _short()
    bad.dt = -1.0
    with pytest.raises(avservo.ConfigError) as ei:
        avservo.simulate_many([_short(), bad], client=client)
    assert ei.value.field == "scenarios[1].dt"


def test_import_avservo_does_not_import_dask():
    code = (
        "import sys, avservo\n"
        "sc = avservo.paper_scenario(); sc.duration = 0.01\n"
        "avservo.simulate_many([sc]); avservo.sweep(sc, {'dt': avservo.Grid([1e-3])}, as_frame=False)\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"

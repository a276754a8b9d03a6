"""Batches split into chunks (behind a progress bar, or on Dask: tests/test_dask.py) return the
results of one batch, and the summaries of the runs outside the Rust batch (sampled or chain
scenarios, summarised in Python) follow their definitions as the Rust ones do."""

from __future__ import annotations

import numpy as np
import pytest

import avservo


def kinds(duration: float = 0.3) -> list:
    """The paper's scenario continuous (the Rust batch) and sampled, a chain continuous and
    sampled (the Python path)."""
    paper = avservo.paper_scenario()
    paper.duration = duration
    sampled = paper.copy()
    sampled.sampling = avservo.Sampling(control_rate_hz=2000, actuators=avservo.Actuators(max_torque=2000))
    chain = avservo.scenario("ur5-triangle")
    chain.duration = duration
    chain_sampled = chain.copy()
    chain_sampled.sampling = avservo.Sampling(control_rate_hz=4000)
    return [paper, sampled, chain, chain_sampled]


def test_a_batch_in_chunks_behind_a_progress_bar_equals_one_batch():
    pytest.importorskip("tqdm")
    scs = kinds() * 2
    scs[4].duration = 0.2  # not all the same
    whole = avservo.simulate_many(scs, progress=False)
    chunked = avservo.simulate_many(scs, progress=True, chunk_size=3)
    assert len(chunked) == len(scs)
    for i, (a, b) in enumerate(zip(chunked, whole, strict=True)):
        assert a == b, i
    s_whole = avservo.simulate_many(scs, summary=True, progress=False)
    s_chunked = avservo.simulate_many(scs, summary=True, progress=True, chunk_size=3)
    assert s_chunked["cause"] == s_whole["cause"]
    for k, v in s_whole.items():
        if k != "cause":
            assert np.array_equal(s_chunked[k], v, equal_nan=True), k


@pytest.mark.parametrize("tail_from", [0.0, 0.2])
def test_summaries_of_every_kind_follow_their_definitions(tail_from):
    scs = kinds()
    s = avservo.summarize_many(scs, tail_from=tail_from)
    for i, sc in enumerate(scs):
        r = avservo.simulate(sc)
        e = r.image_error  # the worst point's error at each row
        assert s["tail_peak_error_px"][i] == e[r.t >= tail_from - 1e-12].max(), i
        assert s["rms_error_px"][i] == pytest.approx(np.sqrt(np.mean(e * e)), rel=1e-12), i
        assert s["peak_error_px"][i] == e.max(), i

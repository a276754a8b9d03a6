"""A sample of scripts/adaptation_corpus.py (the whole corpus and its tables are in
docs/loop-design.md, "What the adaptation earns"): the paper's controller against its
non-adaptive variants behind the realistic camera, and what its estimates learn."""

from __future__ import annotations

import pytest
from scripts_dir import load


@pytest.fixture(scope="module")
def corpus():
    return load("adaptation_corpus")


@pytest.fixture(scope="module")
def rows(corpus):
    return [
        corpus.one(("preset", "puma560", corpus.CAMERA), 20.0),
        corpus.one(("arm", (1, "damped"), corpus.CAMERA), 20.0),
    ]


def test_the_paper_beats_its_non_adaptive_self_and_learns_the_dynamics(rows):
    for r in rows:
        paper, none = r["paper"], r["no_adaptation"]
        assert paper["final"] < none["final"] and paper["rms"] <= none["rms"], r
        learnt = paper["learnt"]
        assert learnt["dynamics_error_end_Nm"] < 0.5 * learnt["dynamics_error_start_Nm"], r
        for key in ("jacobian_error_start", "depth_error_start_m"):
            assert learnt[key] is not None and learnt[key] > 0, r
    assert "excite" in rows[1] and "final" in rows[1]["excite"], rows[1]


def test_the_tables_count_what_they_say(corpus, rows):
    text = corpus.tables(rows)
    assert "2 cases behind 60 Hz, 1 frame, 0.3 px; 2 ran with all three controllers." in text
    assert "| `no_adaptation` | 2 (100 %) | 2 (100 %) | 2 (100 %) |" in text
    assert "| dynamics (N m) |" in text and "% of 2 |" in text
    assert "Exciting path: 1 arms ran" in text
    assert "| the frames' fit (fit / start, median; share at most 0.5) |" in text


def test_the_kinematics_are_learnt_as_far_as_the_frames_teach(rows):
    for r in rows:
        # on the exciting path where the case has one (the criterion), else the default
        run = r.get("excite", r["paper"])
        learnt, frames = run["learnt"], run["frames"]
        # the composite adaptation learns the image Jacobian from the frames, which teach it
        assert learnt["jacobian_error_end"] < 0.5 * learnt["jacobian_error_start"], r
        assert frames["jacobian_error_fit"] < 0.5 * frames["jacobian_error_start"], r
        # the default path's frames teach it too; the online estimate counts the transient's
        # frames at the ramp's weight (docs/loop-design.md), so it ends above the batch fit
        d = r["paper"]["learnt"]
        assert d["jacobian_error_end"] < 0.6 * d["jacobian_error_start"], r

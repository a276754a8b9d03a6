"""A sample of the corpus of scripts/loop_corpus.py (the whole corpus and its table are in
docs/loop-design.md): the designed gains behind each kind of camera, and the verdict of the
check against the run."""

from __future__ import annotations

import pytest
from scripts_dir import load


@pytest.fixture(scope="module")
def corpus():
    return load("loop_corpus")


SAMPLE = [
    ("preset", "ur5", "hold (ideal sensors)"),
    ("preset", "ur5", "60 Hz, 1 frame, 0.3 px"),
    ("arm", (0, "plain"), "1000 Hz, no latency"),
    ("arm", (1, "damped"), "60 Hz, 1 frame, 0.3 px"),
    ("arm", (2, "geared"), "250 Hz, 1 frame, 0.3 px"),
    ("arm", (7, "top-heavy"), "60 Hz, 1 frame, 0.3 px"),
]


@pytest.fixture(scope="module")
def rows(corpus):
    return [corpus.one(c, 6.0) for c in SAMPLE]


def test_the_designed_gains_converge_behind_every_camera_of_the_sample(corpus, rows):
    for r in rows:
        d = r["designed"]
        assert d is not None and not d["refused"] and d["diverged"] is None, r
        assert corpus.converged(d), r


def test_a_damped_wrist_is_refused_naming_the_armature_and_the_fix_works(rows):
    damped = rows[3]
    assert any("armature" in n and "applied" in n for n in damped["notes"])


def test_the_check_refuses_the_off_design_runs_that_diverge(rows):
    for r in rows:
        off = r["off"]
        assert off["refused"] == (off["diverged"] is not None), r
    assert any(r["off"]["refused"] for r in rows)  # the sample has refusals to agree with


def test_the_table_counts_what_it_says(corpus, rows):
    text = corpus.tables(rows)
    assert "| 60 Hz, 1 frame, 0.3 px | 3 | 3 | 0 | 0 | 0 |" in text
    assert "Verdict against the run: 12 of 12 agree (100.0 %)" in text


def test_a_refusal_of_designed_gains_names_a_slower_design_that_converges(corpus):
    # arm 76 behind 60 frames/s: the design (on the nominal arm) passes, the check before the
    # run (on the true arm) finds a growing mode; the slower design the refusal names converges
    import avservo

    sc, _ = corpus._build("arm", (76, "plain"), "60 Hz, 1 frame, 0.3 px", 20.0)
    with pytest.raises(avservo.ConfigError) as err:
        avservo.simulate(sc)
    fix = corpus._SLOWER.search(str(err.value))
    assert fix is not None, str(err.value)
    alpha = float(fix.group(1))
    assert alpha == pytest.approx(0.6 * float(sc.gains.alpha), rel=1e-2)
    sc.gains = avservo.design_gains(sc, alpha=alpha)
    res = corpus._run(sc, True)
    assert corpus.converged(res), res

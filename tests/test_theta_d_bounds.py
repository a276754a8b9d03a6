"""``Scenario.theta_d_bounds``: theta_d_hat kept in the box of the physically plausible dynamic
parameters (the projection (24) applied to (41)), which stops the drift that the encoders'
quantisation drives (docs/loop-design.md), keeps V of (46) non-increasing, and changes nothing
where it does not bind."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scripts_dir import load

import avservo
from avservo.design.loop import _Loop

V_RTOL = 1e-9  # as tests/test_chain_scenario.py: V non-increasing up to rounding


def _drifting() -> avservo.Scenario:
    """The loop corpus's `paper-chain` behind its 1000 Hz camera with 16-bit encoders: with its
    designed gains theta_d drifts (|theta_d| 75 times the truth's by 18 s) until the loop
    diverges at 18.7 s."""
    sc, _ = load("loop_corpus")._build("preset", "paper-chain", "1000 Hz, no latency", 20.0)
    return sc


def test_the_box_stops_the_drift_behind_16_bit_encoders():
    sc = _drifting()
    with pytest.raises(avservo.DivergenceError) as err:
        avservo.simulate(sc)
    # the message says what drifted and names the box
    assert "theta_d had drifted out of the box" in str(err.value)
    assert "sc.theta_d_bounds = 1.0" in err.value.cause
    sc.theta_d_bounds = 1.0
    res = avservo.simulate(sc)
    e = res.image_error
    assert e[-1] < 1.0 and e[len(e) // 2 :].max() < 2.0, (e[-1], e[len(e) // 2 :].max())
    lo, hi = _Loop(sc).td_bounds
    assert np.all(res.theta_d >= lo) and np.all(res.theta_d <= hi)
    on = (res.theta_d <= lo + 1e-12) | (res.theta_d >= hi - 1e-12)
    assert on[len(e) // 2 :].any()  # the box binds: the drift is stopped there, not undone
    # the drift is held at the box (the unbounded run's theta_d passes 55 times the truth's
    # norm before it diverges): bounded, not learnt (the noise drove it, not the path)
    truth = np.asarray(res.truth["theta_d"])
    assert np.linalg.norm(res.theta_d, axis=1).max() < 3.0 * np.linalg.norm(truth)


def test_v_stays_non_increasing_with_the_box_binding():
    """theta_d(0) = 0 sits on the box's bound wherever one standard parameter makes a base
    parameter (its half-width is then |theta_nominal|): the projection acts from t = 0."""
    sc = avservo.scenario("ur5-triangle")
    sc.duration = 2.0
    sc.theta_d_bounds = 1.0
    res = avservo.simulate(sc)
    lo, hi = _Loop(sc).td_bounds
    assert np.all(res.theta_d >= lo) and np.all(res.theta_d <= hi)
    on = (res.theta_d <= lo + 1e-12) | (res.theta_d >= hi - 1e-12)
    assert on[1:].any(axis=0).sum() >= 3  # several parameters held on a bound along the run
    assert np.diff(res.lyapunov).max() <= V_RTOL * res.lyapunov[0]
    assert res.max_error_after(1.0).max() < 1.0
    # (24) on (41): on a bound, the rate never points out of the box (the clip after each
    # step alone would give the same rows; the law itself is projected, as the check reads it)
    ctl = avservo.AdaptiveController(sc)
    pushed = 0
    for k in range(1, len(res.t), 100):
        out = ctl.evaluate(
            res.t[k], res.q[k], res.qd[k], res.x[k], res.xdot[k],
            res.theta_d[k], res.theta_k[k], res.theta_z[k],
        )  # fmt: skip
        low, high = res.theta_d[k] <= lo + 1e-12, res.theta_d[k] >= hi - 1e-12
        assert np.all(out.theta_d_rate[low] >= 0.0) and np.all(out.theta_d_rate[high] <= 0.0)
        pushed += int(np.count_nonzero(out.theta_d_rate[low | high] == 0.0))
    assert pushed > 0  # held there by the projection


def test_a_box_that_never_binds_changes_no_bit():
    sc = avservo.scenario("ur5-triangle")
    sc.duration = 0.5
    wide = sc.copy()
    wide.theta_d_bounds = 1e6
    assert avservo.simulate(wide) == avservo.simulate(sc)
    smp = avservo.scenario("ur5-triangle-realistic")
    smp.duration = 0.3
    wide = smp.copy()
    wide.theta_d_bounds = 1e6
    a, b = avservo.simulate(wide), avservo.simulate(smp)
    np.testing.assert_array_equal(a.theta_d, b.theta_d)
    np.testing.assert_array_equal(a.u, b.u)


def test_the_box_is_refused_where_it_cannot_apply():
    def refused(sc, field, text):
        with pytest.raises(avservo.ConfigError, match=text) as err:
            sc.validate()
        assert err.value.field == field

    paper = avservo.paper_scenario()
    paper.theta_d_bounds = 1.0
    refused(paper, "theta_d_bounds", "does not apply to the paper's arm")
    sc = avservo.scenario("ur5-triangle")
    for bad in (0.0, -1.0, float("nan"), "wide"):
        sc.theta_d_bounds = bad
        refused(sc, "theta_d_bounds", "theta_d_bounds")
    sc.theta_d_bounds = 0.5  # the box around the nominal does not reach theta_d(0) = 0
    refused(sc, "theta_d_bounds", "holds the initial estimate")
    sc.theta_d_bounds = 1.0
    nd = len(avservo.simulate(dataclasses.replace(sc, duration=0.01)).theta_d[0])
    l_d = np.full((nd, nd), 1e-9) + np.eye(nd) * 1e-3
    sc.gains = dataclasses.replace(sc.gains, l_d=l_d.tolist())
    refused(sc, "gains.l_d", "diagonal")

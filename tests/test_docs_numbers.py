"""The numbers the docs pages print, as properties: a page's expected output checks that the page
still runs as printed; these say what each number means and fail by name when it stops being
true. Numbers other tests already pin are not repeated here (the paper run's 40.9 px start,
its < 1 px from 0.5 s on and its never increasing V: tests/core/closed_loop.rs; the limits
report: tests/test_limits.py; the panda's merged hand: tests/test_chain_lock.py; the 2 kHz hold
against the continuous run: tests/test_sampled.py)."""

from __future__ import annotations

import numpy as np
import pytest

import avservo


@pytest.fixture(scope="module")
def paper_run():
    return avservo.simulate(avservo.paper_scenario())


def test_paper_run_settles_below_one_pixel_at_0_37_s_and_ends_below_0_3_px(paper_run):
    # docs/tutorial-paper.md: "below 1 px from t = 0.372 s", "at 20 s: 0.27 px"; docs/index.md
    e, t = paper_run.image_error, paper_run.t
    first = t[np.argmax(e < 1.0)]
    assert 0.35 <= first <= 0.40, first
    assert np.all(e[t >= first] < 1.0)  # and it stays below
    assert e[-1] < 0.3


def test_paper_run_peak_torque_is_the_initial_transient(paper_run):
    # docs/tutorial-paper.md: "peak torque 7.81e+03 N m at t = 0 s"; docs/getting-started.md: 7812
    u = np.abs(paper_run.u).max(axis=1)
    assert u.argmax() == 0
    assert 7.7e3 < u[0] < 7.9e3
    assert u[paper_run.t >= 1.0].max() < 0.2 * u[0]  # a transient: it does not come back


def test_paper_depth_estimates_barely_move_and_stay_off_the_truth(paper_run):
    # docs/tutorial-paper.md: theta_z = [d, l2, l3] starts at [1.5, 0.4, 0.4], ends at
    # [1.53, 0.4, 0.4] against the true [2, 0.5, 0.5]: the image converges, the estimates need not
    tz = paper_run.theta_z
    np.testing.assert_array_equal(tz[0], [1.5, 0.4, 0.4])
    assert np.all(np.abs(tz[-1] / tz[0] - 1.0) < 0.03)
    assert np.all(np.abs(tz[-1] / paper_run.truth["theta_z"] - 1.0) > 0.2)
    assert paper_run.image_error[-1] < 0.3


def test_ur5_triangle_tracks_every_point_below_a_quarter_pixel_in_2_s():
    # docs/tutorial-points.md: the three points end at [0.19 0.17 0.2] px, the torque peaks first
    sc = avservo.scenario("ur5-triangle")
    sc.duration = 2.0
    res = avservo.simulate(sc)
    assert res.point_errors.shape == (2001, 3)
    assert np.all(res.point_errors[-1] < 0.25)
    assert np.abs(res.u).max(axis=1).argmax() == 0


def test_null_space_objectives_move_the_arm_not_the_image():
    # docs/tutorial-points.md: joint limits, manipulability and a callback on the PUMA with two
    # points all end near 0.4 px; what differs is the self-motion (2 redundant directions)
    sc = avservo.scenario("puma560-two-points")
    sc.duration = 2.0
    finals, qs = [], []
    for r in (
        avservo.Redundancy.joint_limits(gain=5.0),
        avservo.Redundancy.manipulability(gain=0.5, link=-1),
        avservo.Redundancy.callback(lambda q: -0.5 * np.asarray(q)),
    ):
        sc.redundancy = r
        res = avservo.simulate(sc)
        finals.append(res.point_errors[-1])
        qs.append(res.q[-1])
    finals = np.array(finals)
    assert np.all(finals < 0.5), finals
    assert np.ptp(finals, axis=0).max() < 0.15, finals
    for i in range(3):
        for j in range(i):
            assert np.abs(qs[i] - qs[j]).max() > 0.05, (i, j)


def test_the_papers_printed_gains_saturate_behind_a_fast_camera_while_computed_torque_settles():
    # docs/tutorial-realistic.md, the first table: behind 250 frames/s one frame late with a
    # 2000 N m limit, the paper's gains saturate 98.5 % of the updates and end at 21.4 px;
    # computed torque settles to 1 px at 0.64 s and ends at 0.2 px; IBVS ends at 1.2 px
    sc = avservo.paper_scenario()
    sc.sampling = avservo.Sampling(
        control_rate_hz=2000,
        camera=avservo.CameraSensor(rate_hz=250, latency_frames=1, noise_px=0.1),
        actuators=avservo.Actuators(max_torque=2000),
    )
    rows = {r["controller"]: r for r in avservo.compare(sc, ["paper", "ibvs", "computed_torque"]).rows}
    assert not any(r["diverged"] for r in rows.values())
    assert rows["paper"]["max_saturation"] > 0.9 and rows["paper"]["final_error_px"] > 10.0
    assert np.isnan(rows["paper"]["settling_time_s"])
    ct = rows["computed_torque"]
    assert ct["max_saturation"] == 0.0 and 0.5 < ct["settling_time_s"] < 0.8 and ct["final_error_px"] < 0.3
    assert rows["ibvs"]["final_error_px"] < 2.0


def test_ur5_triangle_torque_limits_bind_only_in_the_initial_transient():
    # docs/tutorial-realistic.md: the UR5's effort limits clip about 1 % of the updates of five
    # joints and the paper's controller still ends at 0.25 px: every clip is in the first 50 ms
    sc = avservo.scenario("ur5-triangle")
    sc.duration = 2.0
    sc.sampling = avservo.Sampling(
        control_rate_hz=2000, actuators=avservo.Actuators(max_torque=[150, 150, 150, 28, 28, 28])
    )
    res = avservo.simulate(sc)
    clipped = np.any(res.u != res.u_cmd, axis=1)
    assert clipped.any() and res.t[clipped].max() < 0.05
    assert np.all(res.saturation < 0.02) and np.count_nonzero(res.saturation > 0.004) == 5
    assert res.image_error[-1] < 0.3

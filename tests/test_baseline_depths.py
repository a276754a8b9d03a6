"""The depth each IBVS baseline puts into its interaction matrix, as the user names it
(python/avservo/config/baselines.py down to rust/baselines*.rs), against the depth of the model the
docs say it uses, computed here: ``"ibvs"`` the true depth, ``"ibvs_estimated_depth"`` the
nominal model's (the scenario's estimates) at the measured q, ``"ibvs_fixed_depth"`` the
nominal depth at the initial configuration held, ``fixed_depth=...`` a constant. The estimates
are off the truth in every scenario here, so a depth taken from the wrong model shows. The
control law at a given depth is tests/core/baseline_laws.rs."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import avservo


def paper():
    sc = avservo.paper_scenario()
    sc.duration = 1.0
    sc.sampling = avservo.Sampling(control_rate_hz=1000.0)
    return sc


def chain(name="puma560-two-points"):
    sc = avservo.scenario(name)
    sc.duration = 1.0
    sc.sampling = avservo.Sampling(control_rate_hz=1000.0)
    return sc


def paper_nominal_depth(sc, q):
    """The paper's estimates as a model: the estimated link lengths and camera distance."""
    robot = copy.deepcopy(sc.robot)
    robot.link_lengths = list(sc.estimate.link_lengths)
    cam = avservo.Camera(
        distance=sc.estimate.camera_distance, alpha_x=1.0, alpha_y=1.0, height=sc.camera.height
    )
    return np.array([cam.depth(robot.forward_kinematics(qi)) for qi in q])


def chain_nominal_depth(sc, q):
    """The estimate side of a chain scenario with ``estimate.initial`` applied (the names of
    the presets here: ``pointI.x|y|z`` offsets and ``camera.x|y|z``; the intrinsics do not move
    a depth)."""
    e = sc.estimate
    cam = copy.deepcopy(e.camera)
    points = copy.deepcopy(e.points)
    for name, v in e.initial.items():
        what, axis = name.split(".") if "." in name else (name, None)
        if axis is None:
            continue
        k = "xyz".index(axis)
        if what == "camera":
            cam.position = np.array(cam.position, dtype=float)
            cam.position[k] = v
        else:
            i = int(what.removeprefix("point"))
            points[i].offset = np.array(points[i].offset, dtype=float)
            points[i].offset[k] = v
    return np.array([[cam.depth(e.robot.point(qi, p.link, p.offset))[0] for p in points] for qi in q])


@pytest.mark.parametrize("make", [paper, chain], ids=["paper", "puma560-two-points"])
def test_each_ibvs_uses_the_depth_its_name_says(make):
    sc = make()
    nominal = paper_nominal_depth if make is paper else chain_nominal_depth
    rows = slice(0, None, 100)

    truth = avservo.simulate(sc, controller="ibvs")
    np.testing.assert_allclose(truth.z_hat, truth.z, rtol=1e-12)

    est = avservo.simulate(sc, controller="ibvs_estimated_depth")
    want = nominal(sc, est.q[rows]).reshape(est.z_hat[rows].shape)
    np.testing.assert_allclose(est.z_hat[rows], want, rtol=1e-12)
    assert np.abs(est.z_hat - est.z).min() > 1e-3  # the estimate is off the truth

    fixed = avservo.simulate(sc, controller="ibvs_fixed_depth")
    want0 = nominal(sc, fixed.q[:1]).reshape(fixed.z_hat[0].shape)
    np.testing.assert_allclose(fixed.z_hat, np.broadcast_to(want0, fixed.z_hat.shape), rtol=1e-12)

    given = avservo.simulate(sc, controller=avservo.IBVS(fixed_depth=0.9, name="ibvs_0.9"))
    np.testing.assert_array_equal(given.z_hat, 0.9)


def test_the_ibvs_inner_loops_default_gains_are_the_documented_ones():
    # computed torque: K_d = 50 1/s; PD + gravity on the paper's arm: 300 N m s/rad
    sc = paper()
    ct = avservo.IBVS()._to_core(sc)
    pd = avservo.IBVS(inner="pd_gravity")._to_core(sc)
    np.testing.assert_array_equal(ct["kd"], 50.0 * np.eye(3))
    np.testing.assert_array_equal(pd["kd"], 300.0 * np.eye(3))
    assert ct["lambda"] == 10.0 and ct["feedforward_cutoff_hz"] == np.inf

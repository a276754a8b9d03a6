"""The MuJoCo plant for generic chains (avservo.plants.mujoco.mjcf_chain): MuJoCo built from a SerialChain
agrees with avservo's chain model, and the Section IV controller on its own drives it.

1. At random states, for the UR5 preset (with the scenario's armature), the UR5 read from
   ``tests/data/ur5.urdf`` and a random 6-joint chain with friction: MuJoCo's mass matrix
   (mj_fullM, armature included), its bias forces (qfrc_bias, plus the viscous damping) and
   its site positions and Jacobians (mj_jacSite) equal avservo's ``inertia``, ``coriolis @ qd
   + gravity``, ``point`` and ``point_jacobian``. Measured at worst ~4e-15 (M), ~2e-14 (bias),
   ~3e-16 (sites); asserted 1e-11 relative to each quantity's scale.
2. MuJoCo refuses bodies violating the triangle inequality: the PUMA 560's classic link 1 is a
   ConfigError naming the link, not a MuJoCo crash.
3. ``ur5-triangle`` on MuJoCo at 1 kHz (zero-order hold, explicit Euler adaptation, RK4 at
   0.5 ms): measured 0.194 px at worst after t = 2 s over 3 s (asserted 0.25), V(3 s) = 0.61
   V(0) (asserted 0.7; V decreases at every row, though the hold does not guarantee it), and
   within 0.44 px of avservo's own continuous-time run (asserted 0.5; the gap is the early
   transient of the hold), 0.001 px at the end (asserted 0.01).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import avservo

mujoco = pytest.importorskip("mujoco", reason="the MuJoCo plant needs MuJoCo (pip install mujoco)")
from avservo.plants.mujoco import mjcf_chain  # noqa: E402


def _random_chain(seed: int) -> avservo.SerialChain:
    rng = np.random.default_rng(seed)
    joints, links = [], []
    for i in range(6):
        axis = rng.normal(size=3)
        a, b, c = rng.uniform(0.01, 0.1, 3)
        joints.append(
            avservo.Joint(
                f"j{i}",
                origin_xyz=rng.uniform(-0.3, 0.3, 3),
                origin_rotation=np.linalg.qr(rng.normal(size=(3, 3)))[0] * [1, 1, 1],
                axis=axis / np.linalg.norm(axis),
                armature=rng.uniform(0.0, 0.2),
                friction=rng.uniform(0.0, 0.5),
            )
        )
        links.append(
            avservo.Link(
                f"l{i}", rng.uniform(0.5, 3.0), rng.uniform(-0.1, 0.1, 3), np.diag([a + b, b + c, a + c])
            )
        )
    for j in joints:  # proper rotations only
        if np.linalg.det(j.origin_rotation) < 0:
            j.origin_rotation = j.origin_rotation @ np.diag([1.0, 1.0, -1.0])
    return avservo.SerialChain(joints, links)


def _urdf_ur5() -> avservo.SerialChain:
    ch = avservo.SerialChain.from_urdf(Path(__file__).parent / "data" / "ur5.urdf", tip_link="tool0")
    for j, a in zip(ch.joints, [0.4, 0.4, 0.4, 0.1, 0.1, 0.1], strict=True):
        j.armature = a
    return ch


CHAINS = {
    "ur5 preset": lambda: avservo.scenario("ur5-triangle").robot,
    "ur5 urdf": _urdf_ur5,
    "random": lambda: _random_chain(3),
}


@pytest.mark.parametrize("name", sorted(CHAINS))
def test_mujoco_model_agrees_with_the_chain(name):
    chain = CHAINS[name]()
    points = [(chain.dof - 1, (0.05, -0.02, 0.1)), (chain.dof - 2, (0.0, 0.1, 0.0))]
    model = mujoco.MjModel.from_xml_string(mjcf_chain(chain, points))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(11)
    n = chain.dof
    m_full = np.zeros((n, n))
    jac = np.zeros((3, n))
    friction = np.array([j.friction for j in chain.joints])
    for _ in range(20):
        q, qd = rng.uniform(-math.pi, math.pi, n), rng.uniform(-2.0, 2.0, n)
        data.qpos[:], data.qvel[:] = q, qd
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, m_full)
        m = chain.inertia(q)
        assert np.abs(m_full - m).max() <= 1e-11 * np.abs(m).max(), name
        bias = chain.coriolis(q, qd) @ qd + chain.gravity(q)
        # MuJoCo's damping is a passive force, not in qfrc_bias
        assert np.allclose(data.qfrc_passive, -friction * qd, rtol=0, atol=1e-12)
        assert np.abs(data.qfrc_bias - bias).max() <= 1e-11 * (1.0 + np.abs(bias).max()), name
        for i, (link, off) in enumerate(points):
            sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"point{i}")
            r = chain.point(q, link, off)
            assert np.abs(data.site_xpos[sid] - r).max() <= 1e-12 * (1.0 + np.abs(r).max())
            mujoco.mj_jacSite(model, data, jac, None, sid)
            j_ours = chain.point_jacobian(q, link, off)
            assert np.abs(jac - j_ours).max() <= 1e-11 * (1.0 + np.abs(j_ours).max())


def test_a_body_mujoco_cannot_model_is_a_config_error():
    with pytest.raises(avservo.ConfigError, match=r"robot\.links\[0\]"):
        mjcf_chain(avservo.puma560())


def test_controller_drives_mujoco():
    sc = avservo.scenario("ur5-triangle")
    sc.duration = 3.0
    sc.sampling = avservo.Sampling(control_rate_hz=1000.0, substeps=2)
    res = avservo.simulate(sc, plant="mujoco")
    assert res.x.shape == (3001, 3, 2)
    assert np.allclose(res.point_errors[0], 25.0)
    assert res.max_error_after(2.0).max() < 0.25, res.max_error_after(2.0)
    assert res.lyapunov[-1] < 0.7 * res.lyapunov[0]
    ours = avservo.simulate(sc)
    assert np.abs(res.x - ours.x).max() < 0.5
    assert np.abs(res.x[-1] - ours.x[-1]).max() < 0.01

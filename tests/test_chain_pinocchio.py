"""Independent cross-check of avservo's serial chains (URDF reader and writer, Rust kinematics and
dynamics) against Pinocchio's URDF parser and rigid-body algorithms.

Robots: the PUMA 560 preset (written with ``to_urdf``), the UR5 of ``tests/data/ur5.urdf`` (read
by both ``SerialChain.from_urdf`` and ``pin.buildModelFromUrdf``, so fixed joints, inertial
origins and the tool frame are parsed independently) and a random 7-joint chain (random joint
origins, axes, full inertia tensors, armature, friction, tilted gravity). At random states:

- link poses vs ``data.oMi``, the tool frame vs ``data.oMf``, point Jacobians vs
  ``computeFrameJacobian(..., LOCAL_WORLD_ALIGNED)`` of added operational frames;
- M vs ``crba`` (upper triangle symmetrized; armature included by Pinocchio via ``model.armature``),
  C vs ``computeCoriolisMatrix`` (both Christoffel-consistent), g vs ``computeGeneralizedGravity``;
- ``slotine_li(q, qd, v, a)`` and ``regressor @ parameters`` vs Pinocchio's ``M a + C(q, qd) v + g
  + F v``; and with zero friction ``slotine_li(q, v, v, a) == rnea(q, v, a) ==
  computeJointTorqueRegressor(q, v, a) @ params + armature * a``, where the inertial columns of our
  regressor equal Pinocchio's regressor (a linear map has one matrix);
- the standard parameters vs ``Inertia.toDynamicParameters()`` of every body;
- forward dynamics vs ``aba`` (with the friction torque moved into the input).

Tolerance: 1e-10 relative to each quantity's scale (see ``assert_close``).
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip(
    "pinocchio",
    reason="Pinocchio is not installed (`pip install pin`); the cross-check against it is skipped",
)

# A separate import block, so that its sorting does not depend on whether ruff's isort treats
# avservo as first- or third-party.
import avservo  # noqa: E402
from avservo.models.chain import SerialChain  # noqa: E402
from avservo.models.geometry import rpy_to_matrix  # noqa: E402
from avservo.models.parts import Joint, Link  # noqa: E402

RTOL = 1e-10
N_STATES = 25
SEED = 20251214
UR5_URDF = Path(__file__).parent / "data" / "ur5.urdf"


def assert_close(actual, expected, what):
    actual, expected = np.asarray(actual, float), np.asarray(expected, float)
    assert actual.shape == expected.shape, f"{what}: shape {actual.shape} != {expected.shape}"
    scale = max(float(np.abs(expected).max()), 1.0)
    err = float(np.abs(actual - expected).max())
    assert err <= RTOL * scale, f"{what}: max error {err:.3e} > {RTOL:.0e} x scale {scale:.3e}"


# --------------------------------------------------------------------------------------------
# robots
# --------------------------------------------------------------------------------------------


def random_inertia(rng, mass):
    dims = rng.uniform(0.05, 0.4, 3)
    d = (
        mass
        / 12.0
        * np.array([dims[1] ** 2 + dims[2] ** 2, dims[0] ** 2 + dims[2] ** 2, dims[0] ** 2 + dims[1] ** 2])
    )
    r = rpy_to_matrix(rng.uniform(-np.pi, np.pi, 3))
    return r @ np.diag(d) @ r.T


def random_chain(rng, n=7) -> SerialChain:
    joints, links = [], []
    for i in range(n):
        ax = rng.normal(size=3)
        joints.append(
            Joint(
                f"j{i + 1}",
                origin_xyz=rng.uniform(-0.3, 0.3, 3),
                origin_rotation=rpy_to_matrix(rng.uniform(-np.pi, np.pi, 3)),
                axis=ax / np.linalg.norm(ax),
                lower=-3.0,
                upper=3.0,
                armature=rng.uniform(0.0, 0.5),
                friction=rng.uniform(0.0, 0.3),
            )
        )
        m = rng.uniform(0.5, 5.0)
        links.append(Link(f"l{i + 1}", m, rng.uniform(-0.2, 0.2, 3), random_inertia(rng, m)))
    tip = np.eye(4)
    tip[:3, 3] = [0.05, -0.02, 0.1]
    return SerialChain(joints, links, [0.3, -0.2, -9.80665], "random7", {"tip": (n - 1, tip)})


def pin_model(chain: SerialChain, model):
    assert list(model.names)[1:] == chain.joint_names
    assert model.nq == model.nv == chain.dof  # one coordinate per joint (no continuous joints)
    model.armature[:] = [j.armature for j in chain.joints]
    model.gravity.linear = np.asarray(chain.gravity_acceleration, dtype=float)
    return model


def make_case(name):
    if name == "puma560":
        ch = avservo.puma560()
        model = pin.buildModelFromXML(ch.to_urdf())
        tool = "flange"
    elif name == "ur5":
        ch = SerialChain.from_urdf(UR5_URDF)
        model = pin.buildModelFromUrdf(str(UR5_URDF))
        tool = "tool0"
    else:
        ch = random_chain(np.random.default_rng(SEED))
        model = pin.buildModelFromXML(ch.to_urdf())
        tool = "tip"
    model = pin_model(ch, model)
    # an operational frame at a random offset on every link, for the point Jacobians
    rng = np.random.default_rng(SEED + 1)
    offsets = rng.uniform(-0.2, 0.2, (ch.dof, 3))
    for k in range(ch.dof):
        model.addFrame(pin.Frame(f"pt{k}", k + 1, pin.SE3(np.eye(3), offsets[k]), pin.FrameType.OP_FRAME))
    return ch, model, tool, offsets


@pytest.fixture(scope="module", params=["puma560", "ur5", "random7"])
def case(request):
    return make_case(request.param)


def states(n, count=N_STATES, seed=SEED):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (
            rng.uniform(-np.pi, np.pi, n),
            rng.normal(0.0, 1.5, n),
            rng.normal(0.0, 1.5, n),
            rng.normal(0.0, 3.0, n),
        )


def pin_mass(model, data, q):
    m = pin.crba(model, data, q)
    return np.triu(m) + np.triu(m, 1).T


# --------------------------------------------------------------------------------------------
# checks
# --------------------------------------------------------------------------------------------


def test_parameters_are_pinocchio_dynamic_parameters(case):
    ch, model, _, _ = case
    n = ch.dof
    theta = ch.parameters()
    assert theta.shape == (12 * n,)
    pin_theta = np.concatenate([model.inertias[i].toDynamicParameters() for i in range(1, n + 1)])
    assert_close(theta[: 10 * n], pin_theta, "inertial parameters")
    assert_close(theta[10 * n : 11 * n], model.armature, "armature")
    assert_close(theta[11 * n :], [j.friction for j in ch.joints], "friction")
    assert len(ch.parameter_names()) == 12 * n


def test_kinematics(case):
    ch, model, tool, offsets = case
    data = model.createData()
    tool_id = model.getFrameId(tool)
    for q, *_ in states(ch.dof):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        fk = ch.forward_kinematics(q)
        for i in range(ch.dof):
            assert_close(fk[i], data.oMi[i + 1].homogeneous, f"pose of link {i}")
        li, t = ch.frames[tool]
        assert_close(fk[li] @ t, data.oMf[tool_id].homogeneous, f"pose of {tool}")
        assert_close(ch.point(q, tool), data.oMf[tool_id].translation, f"point {tool}")
        for k in range(ch.dof):
            fid = model.getFrameId(f"pt{k}")
            jac = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            assert_close(ch.point_jacobian(q, k, offsets[k]), jac, f"point Jacobian on link {k}")
            pin.updateFramePlacement(model, data, fid)
            assert_close(ch.point(q, k, offsets[k]), data.oMf[fid].translation, f"point on link {k}")
        # the tool frame's Jacobian by name
        jac = pin.computeFrameJacobian(model, data, q, tool_id, pin.LOCAL_WORLD_ALIGNED)[:3]
        assert_close(ch.point_jacobian(q, tool), jac, f"Jacobian of {tool}")


def test_inertia_coriolis_gravity(case):
    ch, model, _, _ = case
    data = model.createData()
    fric = np.array([j.friction for j in ch.joints])
    theta = ch.parameters()
    for q, qd, v, a in states(ch.dof):
        m = pin_mass(model, data, q)
        c = pin.computeCoriolisMatrix(model, data, q, qd)
        g = pin.computeGeneralizedGravity(model, data, q)
        assert_close(ch.inertia(q), m, "M")
        assert_close(ch.coriolis(q, qd), c, "C")
        assert_close(ch.gravity(q), g, "g")
        expected = m @ a + c @ v + g + fric * v
        assert_close(ch.slotine_li(q, qd, v, a), expected, "M a + C(q, qd) v + g + F v")
        y = ch.dynamics_regressor(q, qd, v, a)
        assert y.shape == (ch.dof, 12 * ch.dof)
        assert_close(y @ theta, expected, "Y theta")


def test_inverse_dynamics_and_pinocchio_regressor(case):
    ch, model, _, _ = case
    n = ch.dof
    ch0 = copy.deepcopy(ch)
    for j in ch0.joints:
        j.friction = 0.0
    data = model.createData()
    pin_theta = np.concatenate([model.inertias[i].toDynamicParameters() for i in range(1, n + 1)])
    for q, _, v, a in states(n, seed=SEED + 7):
        tau = pin.rnea(model, data, q, v, a)  # armature included
        y_pin = pin.computeJointTorqueRegressor(model, data, q, v, a)
        assert_close(y_pin @ pin_theta + model.armature * a, tau, "Pinocchio regressor vs rnea")
        assert_close(ch0.slotine_li(q, v, v, a), tau, "slotine_li(q, v, v, a) vs rnea")
        y = ch.dynamics_regressor(q, v, v, a)
        assert_close(y[:, : 10 * n], y_pin, "inertial columns of Y vs Pinocchio's regressor")
        assert_close(y[:, 10 * n : 11 * n], np.diag(a), "armature columns")
        assert_close(y[:, 11 * n :], np.diag(v), "friction columns")


def test_forward_dynamics(case):
    ch, model, _, _ = case
    data = model.createData()
    fric = np.array([j.friction for j in ch.joints])
    for q, qd, u, _ in states(ch.dof, count=10, seed=SEED + 11):
        u = 10.0 * u
        m = pin_mass(model, data, q)
        expected = np.linalg.solve(m, u - pin.nonLinearEffects(model, data, q, qd) - fric * qd)
        assert_close(ch.forward_dynamics(q, qd, u), expected, "forward dynamics")
        assert_close(pin.aba(model, data, q, qd, u - fric * qd), expected, "Pinocchio aba (sanity)")


def test_urdf_round_trip_gives_the_same_pinocchio_model(case):
    """Our writer, read back by Pinocchio, gives Pinocchio's own model of the robot."""
    ch, model, _, _ = case
    other = pin_model(ch, pin.buildModelFromXML(ch.to_urdf()))
    d1, d2 = model.createData(), other.createData()
    for q, qd, _, a in states(ch.dof, count=5, seed=SEED + 13):
        assert_close(pin.rnea(other, d2, q, qd, a), pin.rnea(model, d1, q, qd, a), "rnea")
        pin.forwardKinematics(model, d1, q)
        pin.forwardKinematics(other, d2, q)
        for i in range(1, model.njoints):
            assert_close(d2.oMi[i].homogeneous, d1.oMi[i].homogeneous, f"oMi[{i}]")

"""SerialChain (avservo.models): URDF parsing and writing, fixed-joint composition and inertia
merging, the errors of bad URDFs, DH tables (standard vs modified) and naming points on the chain.

The URDF-level checks compare against a small NumPy forward kinematics written here from the
URDF conventions (``T = T_parent * origin * Rot(axis, q)``), so they do not depend on the Rust
core; the round trips also compare the core's FK and M(q).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import avservo
from avservo import ConfigError
from avservo.models.chain import SerialChain
from avservo.models.geometry import matrix_to_rpy, rpy_to_matrix
from avservo.models.parts import Joint, Link

DATA = Path(__file__).parent / "data"
UR5_URDF = DATA / "ur5.urdf"
RNG_SEED = 20251214


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def rot_axis(axis, q):
    """Rodrigues' rotation about a unit axis."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(q) * k + (1 - math.cos(q)) * k @ k


def pose(rot=None, xyz=(0.0, 0.0, 0.0)):
    t = np.eye(4)
    t[:3, :3] = np.eye(3) if rot is None else rot
    t[:3, 3] = xyz
    return t


def numpy_fk(chain: SerialChain, q):
    """Link poses (n, 4, 4) from the chain's data (independent of the Rust core)."""
    t = np.eye(4)
    out = []
    for j, qi in zip(chain.joints, q, strict=True):
        t = t @ pose(j.origin_rotation, j.origin_xyz) @ pose(rot_axis(j.axis, qi))
        out.append(t)
    return np.array(out)


def random_rotation(rng):
    return rpy_to_matrix(rng.uniform(-np.pi, np.pi, 3))


def random_inertia(rng, mass):
    """A physical inertia about the centre of mass: a box's, rotated."""
    dims = rng.uniform(0.05, 0.4, 3)
    d = (
        mass
        / 12.0
        * np.array([dims[1] ** 2 + dims[2] ** 2, dims[0] ** 2 + dims[2] ** 2, dims[0] ** 2 + dims[1] ** 2])
    )
    r = random_rotation(rng)
    return r @ np.diag(d) @ r.T


def random_chain(rng, n=7, name="random7") -> SerialChain:
    joints, links = [], []
    for i in range(n):
        ax = rng.normal(size=3)
        joints.append(
            Joint(
                f"j{i + 1}",
                origin_xyz=rng.uniform(-0.3, 0.3, 3),
                origin_rotation=random_rotation(rng),
                axis=ax / np.linalg.norm(ax),
                lower=-rng.uniform(1, 3),
                upper=rng.uniform(1, 3),
                armature=rng.uniform(0, 0.5),
                friction=rng.uniform(0, 0.3),
            )
        )
        m = rng.uniform(0.5, 5.0)
        links.append(Link(f"l{i + 1}", m, rng.uniform(-0.2, 0.2, 3), random_inertia(rng, m)))
    frames = {"tip": (n - 1, pose(random_rotation(rng), rng.uniform(-0.1, 0.1, 3)))}
    return SerialChain(
        joints, links, gravity_acceleration=np.array([0.1, -0.2, -9.80665]), name=name, frames=frames
    )


def assert_same_chain(a: SerialChain, b: SerialChain, tol=1e-12):
    da, db = a.to_core(), b.to_core()
    assert da["joint_names"] == db["joint_names"]
    for k in ("origin_rotation", "origin_xyz", "axis", "armature", "friction", "inertia"):
        np.testing.assert_allclose(da[k], db[k], rtol=0, atol=tol, err_msg=k)
    for k in ("lower", "upper"):
        np.testing.assert_array_equal(np.isinf(da[k]), np.isinf(db[k]), err_msg=k)
        fin = np.isfinite(da[k])
        np.testing.assert_allclose(da[k][fin], db[k][fin], rtol=0, atol=tol, err_msg=k)
    assert [lk.name for lk in a.links] == [lk.name for lk in b.links]
    assert set(a.frames) == set(b.frames)
    for name, (i, t) in a.frames.items():
        j, u = b.frames[name]
        assert i == j
        np.testing.assert_allclose(t, u, rtol=0, atol=tol, err_msg=name)


def urdf(body: str, name="t") -> str:
    return f'<?xml version="1.0"?>\n<robot name="{name}">\n{body}\n</robot>\n'


def link(name, mass=1.0, xyz="0 0 0", rpy="0 0 0", inertia="0.1 0 0 0.2 0 0.3"):
    ixx, ixy, ixz, iyy, iyz, izz = inertia.split()
    return (
        f'<link name="{name}"><inertial><mass value="{mass}"/><origin xyz="{xyz}" rpy="{rpy}"/>'
        f'<inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/>'
        "</inertial></link>"
    )


def joint(name, parent, child, jtype="revolute", xyz="0 0 0", rpy="0 0 0", axis="0 0 1", extra=""):
    lim = '<limit lower="-2" upper="2" effort="1" velocity="1"/>' if jtype == "revolute" else ""
    ax = f'<axis xyz="{axis}"/>' if axis is not None else ""
    return (
        f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}" rpy="{rpy}"/>{ax}{lim}{extra}</joint>'
    )


# --------------------------------------------------------------------------------------------
# rotations
# --------------------------------------------------------------------------------------------


def test_rpy_round_trip_including_gimbal_lock():
    rng = np.random.default_rng(RNG_SEED)
    cases = [rpy_to_matrix(rng.uniform(-np.pi, np.pi, 3)) for _ in range(200)]
    for p in (np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-9, -np.pi / 2 + 1e-7, np.pi / 2 + 1e-12):
        for _ in range(5):
            r, y = rng.uniform(-np.pi, np.pi, 2)
            cases.append(rpy_to_matrix([r, p, y]))
    cases += [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    for r in cases:
        np.testing.assert_allclose(rpy_to_matrix(matrix_to_rpy(r)), r, rtol=0, atol=1e-14)


def test_rpy_convention_is_urdf():
    # R = Rz(yaw) Ry(pitch) Rx(roll): roll alone rotates y into z
    np.testing.assert_allclose(rpy_to_matrix([np.pi / 2, 0, 0]) @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    r, p, y = 0.3, -0.7, 1.9
    np.testing.assert_allclose(
        rpy_to_matrix([r, p, y]),
        rot_axis([0, 0, 1], y) @ rot_axis([0, 1, 0], p) @ rot_axis([1, 0, 0], r),
        atol=1e-15,
    )


# --------------------------------------------------------------------------------------------
# the UR5 file
# --------------------------------------------------------------------------------------------


def test_ur5_urdf_structure():
    ch = SerialChain.from_urdf(UR5_URDF)
    assert ch.name == "ur5" and ch.base_link == "base_link" and ch.dof == 6
    assert ch.joint_names == [
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "wrist_3_joint",
    ]
    assert ch.link_names == [
        "shoulder_link",
        "upper_arm_link",
        "forearm_link",
        "wrist_1_link",
        "wrist_2_link",
        "wrist_3_link",
    ]
    # fixed links after the last joint become frames; "base" (fixed to the root) is dropped
    assert set(ch.frames) == {"ee_link", "tool0"}
    i, t = ch.frames["tool0"]
    assert i == 5
    np.testing.assert_allclose(t, pose(rpy_to_matrix([-3.14159265 / 2, 0, 0]), [0, 0.0823, 0]), atol=1e-15)
    np.testing.assert_allclose(ch.limits[2], [-3.14159265, 3.14159265])
    np.testing.assert_allclose([lk.mass for lk in ch.links], [3.7, 8.393, 2.275, 1.219, 1.219, 0.1879])
    np.testing.assert_allclose(ch.links[1].com, [0, 0, 0.28])
    # same string or path
    assert_same_chain(ch, SerialChain.from_urdf(UR5_URDF.read_text()))
    assert_same_chain(ch, SerialChain.from_urdf(str(UR5_URDF)))
    # tip_link given as a frame or as the last moving link: same chain
    assert_same_chain(ch, SerialChain.from_urdf(UR5_URDF, tip_link="tool0"))
    assert_same_chain(ch, SerialChain.from_urdf(UR5_URDF, tip_link="wrist_3_link"))


def test_ur5_zero_pose_matches_dh_table():
    """At q = 0 the ur_description model reaches the same tool position as its UR DH table
    (a = [0, -0.425, -0.39225, 0, 0, 0], d = [0.089159, 0, 0, 0.10915, 0.09465, 0.0823]) up to
    the 180 deg rotation between base_link and the UR 'Base' frame (the xacro's own pi is 3.14159265)."""
    ch = SerialChain.from_urdf(UR5_URDF)
    t = numpy_fk(ch, np.zeros(6))
    i, tool = ch.frames["tool0"]
    p = (t[i] @ tool)[:3, 3]
    # DH at q = 0, UR Base frame: x = a2 + a3 = -0.81725, y = -(d4 + d6) = -0.19145, z = d1 - d5
    np.testing.assert_allclose([-p[0], -p[1], p[2]], [-0.81725, -0.19145, 0.089159 - 0.09465], atol=1e-7)


# --------------------------------------------------------------------------------------------
# round trips
# --------------------------------------------------------------------------------------------


def _roundtrip_cases():
    rng = np.random.default_rng(RNG_SEED)
    return {"ur5": SerialChain.from_urdf(UR5_URDF), "random7": random_chain(rng)}


@pytest.mark.parametrize("case", ["ur5", "random7"])
def test_to_urdf_from_urdf_round_trip(case):
    ch = _roundtrip_cases()[case]
    back = SerialChain.from_urdf(ch.to_urdf())
    assert_same_chain(ch, back)
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, ch.dof)
        np.testing.assert_allclose(numpy_fk(back, q), numpy_fk(ch, q), rtol=0, atol=1e-12)


@pytest.mark.parametrize("case", ["ur5", "random7"])
def test_round_trip_core_fk_and_inertia(case):
    ch = _roundtrip_cases()[case]
    back = SerialChain.from_urdf(ch.to_urdf(), gravity=ch.gravity_acceleration)
    rng = np.random.default_rng(2)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, ch.dof)
        fk = ch.forward_kinematics(q)
        np.testing.assert_allclose(fk, numpy_fk(ch, q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(back.forward_kinematics(q), fk, rtol=0, atol=1e-12)
        m = ch.inertia(q)
        np.testing.assert_allclose(back.inertia(q), m, rtol=0, atol=1e-12 * np.abs(m).max())


def test_infinite_limits_round_trip_as_revolute():
    ch = random_chain(np.random.default_rng(3), n=2)
    ch.joints[0].lower, ch.joints[0].upper = -math.inf, math.inf
    text = ch.to_urdf()
    assert "continuous" not in text  # Pinocchio's continuous joints have 2 coordinates
    back = SerialChain.from_urdf(text)
    assert back.limits[0].tolist() == [-math.inf, math.inf]
    assert_same_chain(ch, back)


def test_continuous_joint_is_unlimited_and_dynamics_read():
    text = urdf(
        link("base")
        + link("a")
        + joint(
            "j", "base", "a", "continuous", extra='<dynamics damping="0.25" armature="0.75" friction="9"/>'
        )
    )
    ch = SerialChain.from_urdf(text)
    assert ch.limits.tolist() == [[-math.inf, math.inf]]
    assert ch.joints[0].friction == 0.25 and ch.joints[0].armature == 0.75


def test_axis_default_and_normalised():
    text = urdf(
        link("base")
        + link("a")
        + link("b")
        + joint("j1", "base", "a", axis=None)
        + joint("j2", "a", "b", axis="0 3 4")
    )
    ch = SerialChain.from_urdf(text)
    np.testing.assert_allclose(ch.joints[0].axis, [1, 0, 0])
    np.testing.assert_allclose(ch.joints[1].axis, [0, 0.6, 0.8])


# --------------------------------------------------------------------------------------------
# fixed joints and inertials
# --------------------------------------------------------------------------------------------

FIXED_URDF = urdf(
    '<link name="world"/>'
    + link("base", mass=7.0)
    + joint("world_fix", "world", "base", "fixed", xyz="0.1 0.2 0.3", rpy="0.1 0.2 0.3")
    + link("l1", mass=2.0, xyz="0.1 0 0", inertia="0.01 0 0 0.02 0 0.03")
    + joint("j1", "base", "l1", xyz="0 0 0.5", rpy="0 0 0.4", axis="0 0 1")
    + link(
        "mid", mass=1.5, xyz="0 0.05 0", rpy="0.3 -0.2 0.1", inertia="0.004 0.0001 0.0002 0.005 0.0003 0.006"
    )
    + joint("fix_mid", "l1", "mid", "fixed", xyz="0.4 0 0", rpy="1.5707963267948966 0 0")
    + link("sensor", mass=0.5, xyz="0.01 0.02 0.03", inertia="0.001 0 0 0.001 0 0.001")
    + joint("fix_sensor", "l1", "sensor", "fixed", xyz="0 0.1 0", rpy="0 0.5 0")
    + link("l2", mass=1.0, xyz="0 0 0.2", rpy="0 0 0.7", inertia="0.02 0.001 0 0.03 0 0.015")
    + joint("j2", "mid", "l2", xyz="0 0 0.1", rpy="0 0.3 0", axis="0 1 0")
    + '<link name="flange_mount"/><link name="tool"/>'
    + joint("fix_f", "l2", "flange_mount", "fixed", xyz="0 0 0.3", rpy="0 0 1.0")
    + joint("fix_t", "flange_mount", "tool", "fixed", xyz="0.05 0 0", rpy="0.2 0 0")
)


def test_fixed_joints_composed_into_origins_and_frames():
    ch = SerialChain.from_urdf(FIXED_URDF)
    assert ch.base_link == "world" and ch.joint_names == ["j1", "j2"] and ch.link_names == ["l1", "l2"]
    assert set(ch.frames) == {"mid", "sensor", "flange_mount", "tool"}
    assert ch.frames["mid"][0] == 0 and ch.frames["tool"][0] == 1
    rng = np.random.default_rng(4)
    for _ in range(10):
        q1, q2 = rng.uniform(-2, 2, 2)
        # by hand, link by link of the URDF
        t_base = pose(rpy_to_matrix([0.1, 0.2, 0.3]), [0.1, 0.2, 0.3])
        t_l1 = t_base @ pose(rpy_to_matrix([0, 0, 0.4]), [0, 0, 0.5]) @ pose(rot_axis([0, 0, 1], q1))
        t_mid = t_l1 @ pose(rpy_to_matrix([np.pi / 2, 0, 0]), [0.4, 0, 0])
        t_l2 = t_mid @ pose(rpy_to_matrix([0, 0.3, 0]), [0, 0, 0.1]) @ pose(rot_axis([0, 1, 0], q2))
        t_tool = (
            t_l2
            @ pose(rpy_to_matrix([0, 0, 1.0]), [0, 0, 0.3])
            @ pose(rpy_to_matrix([0.2, 0, 0]), [0.05, 0, 0])
        )
        fk = numpy_fk(ch, [q1, q2])
        np.testing.assert_allclose(fk[0], t_l1, atol=1e-14)
        np.testing.assert_allclose(fk[1], t_l2, atol=1e-14)
        i, t = ch.frames["tool"]
        np.testing.assert_allclose(fk[i] @ t, t_tool, atol=1e-14)
        i, t = ch.frames["mid"]
        np.testing.assert_allclose(fk[i] @ t, t_mid, atol=1e-14)


def _world_inertial(t_link, mass, xyz, rpy, inertia6):
    ixx, ixy, ixz, iyy, iyz, izz = inertia6
    ic = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    r = t_link[:3, :3] @ rpy_to_matrix(rpy)
    c = t_link[:3, :3] @ np.asarray(xyz) + t_link[:3, 3]
    return mass, c, r @ ic @ r.T


def _combine(parts):
    m = sum(p[0] for p in parts)
    c = sum(p[0] * p[1] for p in parts) / m
    i = sum(p[2] + p[0] * ((p[1] - c) @ (p[1] - c) * np.eye(3) - np.outer(p[1] - c, p[1] - c)) for p in parts)
    return m, c, i


def test_fixed_links_inertia_merged_into_moving_parent():
    ch = SerialChain.from_urdf(FIXED_URDF)
    q = np.array([0.7, -1.1])
    fk = numpy_fk(ch, q)
    t_l1 = fk[0]
    t_mid = t_l1 @ pose(rpy_to_matrix([np.pi / 2, 0, 0]), [0.4, 0, 0])
    t_sensor = t_l1 @ pose(rpy_to_matrix([0, 0.5, 0]), [0, 0.1, 0])
    # body 1 = l1 + mid + sensor, compared in world coordinates
    expected = _combine(
        [
            _world_inertial(t_l1, 2.0, [0.1, 0, 0], [0, 0, 0], [0.01, 0, 0, 0.02, 0, 0.03]),
            _world_inertial(
                t_mid, 1.5, [0, 0.05, 0], [0.3, -0.2, 0.1], [0.004, 0.0001, 0.0002, 0.005, 0.0003, 0.006]
            ),
            _world_inertial(t_sensor, 0.5, [0.01, 0.02, 0.03], [0, 0, 0], [0.001, 0, 0, 0.001, 0, 0.001]),
        ]
    )
    lk = ch.links[0]
    r = t_l1[:3, :3]
    assert lk.mass == pytest.approx(4.0, abs=1e-14)
    np.testing.assert_allclose(r @ lk.com + t_l1[:3, 3], expected[1], atol=1e-14)
    np.testing.assert_allclose(r @ lk.inertia @ r.T, expected[2], atol=1e-14)
    # link 2: its own inertial with rpy = (0, 0, 0.7), nothing merged (tool links have none)
    m2, c2, i2 = _world_inertial(fk[1], 1.0, [0, 0, 0.2], [0, 0, 0.7], [0.02, 0.001, 0, 0.03, 0, 0.015])
    r2 = fk[1][:3, :3]
    assert ch.links[1].mass == m2
    np.testing.assert_allclose(r2 @ ch.links[1].com + fk[1][:3, 3], c2, atol=1e-14)
    np.testing.assert_allclose(r2 @ ch.links[1].inertia @ r2.T, i2, atol=1e-14)


def test_inertial_rpy_rotates_the_tensor():
    text = urdf(
        link("base")
        + link("a", mass=2.0, xyz="0.1 0.2 0.3", rpy="0 0 1.5707963267948966", inertia="1 0 0 2 0 3")
        + joint("j", "base", "a")
    )
    lk = SerialChain.from_urdf(text).links[0]
    np.testing.assert_allclose(lk.com, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(lk.inertia, np.diag([2.0, 1.0, 3.0]), atol=1e-15)  # x and y swapped
    p = lk.parameters()  # about the link origin: [m, m c, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]
    c = np.array([0.1, 0.2, 0.3])
    io = np.diag([2.0, 1.0, 3.0]) + 2.0 * (c @ c * np.eye(3) - np.outer(c, c))
    np.testing.assert_allclose(
        p, [2.0, 0.2, 0.4, 0.6, io[0, 0], io[0, 1], io[1, 1], io[0, 2], io[1, 2], io[2, 2]]
    )


def test_zero_mass_link_allowed_when_explicit():
    text = urdf(link("base") + link("a", mass=0.0, inertia="0 0 0 0 0 0") + joint("j", "base", "a"))
    ch = SerialChain.from_urdf(text)
    assert ch.links[0].mass == 0.0


# --------------------------------------------------------------------------------------------
# choosing the chain
# --------------------------------------------------------------------------------------------

TREE_URDF = urdf(
    link("base")
    + link("torso")
    + joint("waist", "base", "torso")
    + link("l_arm")
    + joint("l_shoulder", "torso", "l_arm")
    + link("l_hand")
    + joint("l_wrist", "l_arm", "l_hand")
    + link("r_arm")
    + joint("r_shoulder", "torso", "r_arm")
    + link("finger")
    + joint("l_finger", "l_hand", "finger", "prismatic")
)


def test_tip_link_chooses_a_branch_and_locks_the_rest():
    # the branch r_shoulder leaves the chain at torso, before the tip: it is locked (at 0) and
    # r_arm merged into torso, as the prismatic finger after the tip is merged into l_hand
    ch = SerialChain.from_urdf(TREE_URDF, tip_link="l_hand")
    assert ch.joint_names == ["waist", "l_shoulder", "l_wrist"]
    assert [lk.mass for lk in ch.links] == [2.0, 1.0, 2.0]
    assert ch.frames["r_arm"][0] == 0 and ch.frames["finger"][0] == 2
    # with root_link past the branch point the right arm hangs from the fixed root: dropped
    ch = SerialChain.from_urdf(TREE_URDF, tip_link="l_hand", root_link="torso")
    assert ch.joint_names == ["l_shoulder", "l_wrist"] and ch.base_link == "torso"
    assert [lk.mass for lk in ch.links] == [1.0, 2.0] and "r_arm" not in ch.frames
    ch = SerialChain.from_urdf(TREE_URDF, tip_link="l_hand", root_link="l_arm")
    assert ch.joint_names == ["l_wrist"]
    with pytest.raises(ConfigError, match=r"joint 'l_finger' \(type prismatic\)"):
        SerialChain.from_urdf(TREE_URDF, tip_link="finger", root_link="l_arm")
    # locking a joint of the path takes it out of the chain
    ch = SerialChain.from_urdf(TREE_URDF, tip_link="finger", root_link="l_arm", locked={"l_finger": 0.1})
    assert ch.joint_names == ["l_wrist"] and ch.frames["finger"][0] == 0
    ch = SerialChain.from_urdf(TREE_URDF, tip_link="torso")
    assert ch.joint_names == ["waist"]  # both arms locked onto the torso
    assert ch.links[0].mass == 5.0 and {"l_arm", "l_hand", "r_arm", "finger"} <= set(ch.frames)


def test_need_tip_link_lists_the_leaves():
    with pytest.raises(ConfigError, match="tip_link") as e:
        SerialChain.from_urdf(TREE_URDF)
    assert "finger" in str(e.value) and "r_arm" in str(e.value)
    assert e.value.field == "tip_link"


BAD_URDFS = {
    "prismatic": (
        urdf(
            link("base")
            + link("a")
            + link("b")
            + joint("j1", "base", "a")
            + joint("slider", "a", "b", "prismatic")
        ),
        "joint 'slider' (type prismatic)",
        {"tip_link": "b"},
    ),
    "floating": (
        urdf(
            link("base")
            + link("a")
            + link("b")
            + joint("free", "base", "a", "floating")
            + joint("j", "a", "b")
        ),
        "joint 'free' (type floating)",
    ),
    "planar": (
        urdf(link("base") + link("a") + joint("flat", "base", "a", "planar")),
        "joint 'flat' (type planar)",
    ),
    "unknown type": (
        urdf(link("base") + link("a") + joint("odd", "base", "a", "spherical")),
        "joint 'odd' (type spherical)",
    ),
    "branch": (
        urdf(
            link("base")
            + link("a")
            + link("b")
            + link("c")
            + joint("j1", "base", "a")
            + joint("j2", "a", "b")
            + joint("side", "a", "c")
        ),
        "branches at link 'a' into chains of revolute joints ('j2' (1 joints), 'side' (1 joints))",
    ),
    "missing inertial": (
        urdf(link("base") + '<link name="bare"/>' + joint("j", "base", "bare")),
        "link 'bare'",
    ),
    "missing mass": (
        urdf(
            link("base")
            + '<link name="a"><inertial><inertia ixx="1"/></inertial></link>'
            + joint("j", "base", "a")
        ),
        "link 'a' <inertial>",
    ),
    "negative mass": (
        urdf(link("base") + link("a", mass=-1) + joint("j", "base", "a")),
        "link 'a' <mass>",
    ),
    "bad origin number": (
        urdf(link("base") + link("a") + joint("j", "base", "a", xyz="0 0 abc")),
        "joint 'j' (type revolute) <origin xyz>",
    ),
    "short rpy": (
        urdf(link("base") + link("a") + joint("j", "base", "a", rpy="0 0")),
        "joint 'j' (type revolute) <origin rpy>",
    ),
    "bad inertia number": (
        urdf(link("base") + link("a", inertia="1 0 0 x 0 1") + joint("j", "base", "a")),
        "link 'a' <inertia> iyy",
    ),
    "bad limit": (
        urdf(
            link("base")
            + link("a")
            + '<joint name="j" type="revolute"><parent link="base"/><child link="a"/>'
            + '<limit lower="1" upper="-1" effort="1" velocity="1"/></joint>'
        ),
        "joint 'j' (type revolute) <limit>",
    ),
    "nan axis": (
        urdf(link("base") + link("a") + joint("j", "base", "a", axis="0 nan 1")),
        "<axis xyz>",
    ),
    "zero axis": (
        urdf(link("base") + link("a") + joint("j", "base", "a", axis="0 0 0")),
        "<axis xyz>",
    ),
    "negative damping": (
        urdf(link("base") + link("a") + joint("j", "base", "a", extra='<dynamics damping="-1"/>')),
        "damping",
    ),
    "multiple parents": (
        urdf(link("base") + link("a") + link("b") + joint("j1", "base", "b") + joint("j2", "a", "b")),
        "link 'b'",
    ),
    "cycle": (
        urdf(
            link("base")
            + link("c")
            + joint("j0", "base", "c")
            + link("a")
            + link("b")
            + joint("j1", "a", "b")
            + joint("j2", "b", "a")
        ),
        "cycle",
    ),
    "undefined link": (
        urdf(link("base") + joint("j", "base", "ghost")),
        "ghost",
    ),
    "only fixed joints": (
        urdf(link("base") + link("a") + joint("f", "base", "a", "fixed")),
        "no revolute joint",
    ),
    "not a robot": ("<model/>", "<robot>"),
    "not xml": ("<robot><link name='a'></robot>", "not well-formed"),
}


@pytest.mark.parametrize("case", list(BAD_URDFS))
def test_bad_urdf_raises_config_error_naming_the_element(case):
    text, needle, *kwargs = BAD_URDFS[case]
    with pytest.raises(ConfigError) as e:
        SerialChain.from_urdf(text, **(kwargs[0] if kwargs else {}))
    assert needle in str(e.value), str(e.value)
    assert isinstance(e.value, ValueError) and e.value.field


def test_unknown_tip_and_root_links():
    with pytest.raises(ConfigError, match="no link 'nope'") as e:
        SerialChain.from_urdf(UR5_URDF, tip_link="nope")
    assert e.value.field == "tip_link"
    with pytest.raises(ConfigError, match="root_link"):
        SerialChain.from_urdf(UR5_URDF, root_link="nope")
    with pytest.raises(ConfigError, match="not below the root link"):
        SerialChain.from_urdf(UR5_URDF, root_link="forearm_link", tip_link="shoulder_link")


def test_missing_file():
    with pytest.raises(ConfigError, match="cannot read"):
        SerialChain.from_urdf(DATA / "does_not_exist.urdf")


# --------------------------------------------------------------------------------------------
# points and validation
# --------------------------------------------------------------------------------------------


def test_resolve_point():
    ch = SerialChain.from_urdf(FIXED_URDF)
    off = np.array([0.01, 0.02, 0.03])
    for key in (1, -1, "l2", "j2"):
        i, o = ch.resolve_point(key, off)
        assert i == 1
        np.testing.assert_array_equal(o, off)
    i, o = ch.resolve_point("tool", off)
    _, t = ch.frames["tool"]
    assert i == 1
    np.testing.assert_allclose(o, t[:3, :3] @ off + t[:3, 3], atol=1e-15)
    i, o = ch.resolve_point("mid")
    assert i == 0
    np.testing.assert_allclose(o, ch.frames["mid"][1][:3, 3])
    for bad in ("nowhere", 2, -3, 1.5, None):
        with pytest.raises(ConfigError) as e:
            ch.resolve_point(bad)
        assert e.value.field == "link"
    with pytest.raises(ConfigError, match="nowhere.*|.*tool"):
        ch.resolve_point("nowhere")
    with pytest.raises(ConfigError) as e:
        ch.resolve_point(0, [1, 2])
    assert e.value.field == "offset"


def test_point_and_jacobian_of_a_frame():
    ch = SerialChain.from_urdf(FIXED_URDF)
    q = np.array([0.3, -0.8])
    off = np.array([0.02, -0.01, 0.05])
    fk = numpy_fk(ch, q)
    i, t = ch.frames["tool"]
    expected = (fk[i] @ t @ np.r_[off, 1.0])[:3]
    np.testing.assert_allclose(ch.point(q, "tool", off), expected, atol=1e-14)
    # finite differences of the point
    jac = ch.point_jacobian(q, "tool", off)
    h = 1e-6
    fd = np.column_stack(
        [(ch.point(q + h * e, "tool", off) - ch.point(q - h * e, "tool", off)) / (2 * h) for e in np.eye(2)]
    )
    np.testing.assert_allclose(jac, fd, atol=1e-8)


def test_q_length_validated():
    ch = SerialChain.from_urdf(FIXED_URDF)
    with pytest.raises(ConfigError) as e:
        ch.inertia([0.0, 0.0, 0.0])
    assert e.value.field == "q"
    with pytest.raises(ConfigError) as e:
        ch.coriolis([0.0, 0.0], [0.0])
    assert e.value.field == "qd"


def test_to_core_validation():
    ch = random_chain(np.random.default_rng(5), n=2)
    ch.joints[1].origin_rotation = np.diag([1.0, 1.0, -1.0])
    with pytest.raises(ConfigError) as e:
        ch.to_core()
    assert e.value.field == "chain.joints[1].origin_rotation"
    ch = random_chain(np.random.default_rng(5), n=2)
    ch.links[0].mass = -1.0
    with pytest.raises(ConfigError) as e:
        ch.to_core()
    assert e.value.field == "chain.links[0].mass"


# --------------------------------------------------------------------------------------------
# DH
# --------------------------------------------------------------------------------------------

PUMA_STD = np.array(
    [
        [0.0, 0.0, 0.0, np.pi / 2],
        [0.0, 0.0, 0.4318, 0.0],
        [0.0, 0.15005, 0.0203, -np.pi / 2],
        [0.0, 0.4318, 0.0, np.pi / 2],
        [0.0, 0.0, 0.0, -np.pi / 2],
        [0.0, 0.0, 0.0, 0.0],
    ]
)


def _dh_tx_rx(a, alpha):
    return pose(rot_axis([1, 0, 0], alpha), [a, 0, 0])


def test_dh_standard_and_modified_describe_the_same_robot():
    """Standard rows (theta, d, a, alpha) equal the modified rows (theta_i, d_i, a_{i-1},
    alpha_{i-1}) followed by Tx(a_n) Rx(alpha_n); DH frame i of the standard table is
    Tx(a_i) Rx(alpha_i) in modified frame i, which is how the inertials are converted."""
    rng = np.random.default_rng(6)
    n = 6
    rows = PUMA_STD.copy()
    rows[:, 0] = rng.uniform(-1, 1, n)  # theta offsets too
    mod = np.column_stack([rows[:, 0], rows[:, 1], np.r_[0.0, rows[:-1, 2]], np.r_[0.0, rows[:-1, 3]]])
    masses = rng.uniform(1, 10, n)
    coms = rng.uniform(-0.1, 0.1, (n, 3))
    inertias = np.array([random_inertia(rng, m) for m in masses])
    conv = [_dh_tx_rx(rows[i, 2], rows[i, 3]) for i in range(n)]
    coms_mod = np.array([conv[i][:3, :3] @ coms[i] + conv[i][:3, 3] for i in range(n)])
    inertias_mod = np.array([conv[i][:3, :3] @ inertias[i] @ conv[i][:3, :3].T for i in range(n)])
    arm = rng.uniform(0, 1, n)
    std = SerialChain.from_dh(rows, "standard", masses, coms, inertias, armature=arm)
    mdh = SerialChain.from_dh(mod, "modified", masses, coms_mod, inertias_mod, armature=arm)
    np.testing.assert_allclose(mdh.frames["flange"][1], np.eye(4), atol=1e-15)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, n)
        fs, fm = std.forward_kinematics(q), mdh.forward_kinematics(q)
        np.testing.assert_allclose(
            fs[-1] @ std.frames["flange"][1], fm[-1] @ _dh_tx_rx(rows[-1, 2], rows[-1, 3]), atol=1e-12
        )
        for i in range(n):  # every standard DH frame
            np.testing.assert_allclose(fs[i] @ std.frames[f"dh{i + 1}"][1], fm[i] @ conv[i], atol=1e-12)
        # same point, same dynamics
        np.testing.assert_allclose(std.point(q, "dh4", coms[3]), mdh.point(q, 3, coms_mod[3]), atol=1e-12)
        np.testing.assert_allclose(std.inertia(q), mdh.inertia(q), atol=1e-11)
        np.testing.assert_allclose(std.gravity(q), mdh.gravity(q), atol=1e-11)


def test_dh_standard_against_hand_product():
    rng = np.random.default_rng(7)
    ch = SerialChain.from_dh(
        PUMA_STD, masses=np.ones(6), armature=np.ones(6), limits=np.tile([-2.0, 2.0], (6, 1))
    )
    assert ch.limits.tolist() == [[-2.0, 2.0]] * 6
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 6)
        t = np.eye(4)
        for (th, d, a, al), qi in zip(PUMA_STD, q, strict=True):
            t = t @ pose(rot_axis([0, 0, 1], th + qi)) @ pose(xyz=[0, 0, d]) @ _dh_tx_rx(a, al)
        fk = ch.forward_kinematics(q)
        np.testing.assert_allclose(fk[-1] @ ch.frames["flange"][1], t, atol=1e-12)


def test_dh_errors():
    with pytest.raises(ConfigError) as e:
        SerialChain.from_dh(PUMA_STD, convention="craig")
    assert e.value.field == "convention"
    with pytest.raises(ConfigError) as e:
        SerialChain.from_dh(PUMA_STD[:, :3])
    assert e.value.field == "rows"
    with pytest.raises(ConfigError) as e:
        SerialChain.from_dh(PUMA_STD, masses=np.ones(5))
    assert e.value.field == "masses"
    with pytest.raises(ConfigError) as e:
        SerialChain.from_dh(PUMA_STD, limits=np.tile([2.0, -2.0], (6, 1)))
    assert e.value.field == "limits"


# --------------------------------------------------------------------------------------------
# presets and exports
# --------------------------------------------------------------------------------------------


def test_presets_round_trip_through_urdf():
    ch = avservo.ur5()
    assert "flange" in ch.frames
    back = SerialChain.from_urdf(ch.to_urdf(), gravity=ch.gravity_acceleration)
    assert_same_chain(ch, back)


@pytest.mark.parametrize("preset", ["puma560", "paper_arm"])
def test_presets_with_textbook_inertias_are_refused_by_from_urdf(preset):
    """The PUMA 560 table and the paper's arm give link 1 no mass and a lone moment about its
    joint axis (no rigid body has that: zero mass with nonzero inertia), so their URDF is refused;
    the presets themselves stay usable (the Rust core only requires a PSD tensor)."""
    ch = getattr(avservo.models.arms, preset)()
    ch.check()
    with pytest.raises(ConfigError, match="link 'link1' <inertia>: a zero mass with a nonzero inertia"):
        SerialChain.from_urdf(ch.to_urdf())


def test_exports():
    assert avservo.SerialChain is SerialChain
    assert avservo.Joint is Joint and avservo.Link is Link
    assert avservo.puma560 is avservo.models.arms.puma560 and avservo.ur5 is avservo.models.arms.ur5
    assert avservo.paper_arm_chain is avservo.models.arms.paper_arm


def test_base_parameters_reproduce_the_regressor():
    ch = SerialChain.from_urdf(UR5_URDF)
    ch.joints[2].armature, ch.joints[4].friction = 0.3, 0.1
    bp = ch.base_parameters(samples=100, seed=3)
    pb = len(bp.independent)
    assert 0 < pb < 12 * ch.dof and len(bp.names) == pb and bp.k.shape == (pb, 12 * ch.dof)
    theta = ch.parameters()
    np.testing.assert_allclose(bp.values, bp.k @ theta, rtol=1e-12, atol=1e-12)
    rng = np.random.default_rng(8)
    for _ in range(5):
        q, qd, v, a = (rng.normal(size=6) for _ in range(4))
        y = ch.dynamics_regressor(q, qd, v, a)
        tau = y @ theta
        scale = np.abs(tau).max()
        np.testing.assert_allclose(y[:, bp.independent] @ bp.values, tau, rtol=0, atol=1e-9 * scale)


def test_missing_core_functions_give_a_clear_error(monkeypatch):
    import avservo._core as core

    monkeypatch.delattr(core, "chain_fk", raising=False)
    ch = SerialChain.from_urdf(UR5_URDF)
    with pytest.raises(RuntimeError, match="chain_fk"):
        ch.forward_kinematics(np.zeros(6))


# --------------------------------------------------------------------------------------------
# input hardening: what is a path, what is text; FIFOs; physically impossible inertials
# --------------------------------------------------------------------------------------------

SMALL_URDF = urdf(link("base") + link("a") + joint("j", "base", "a"))


@pytest.mark.parametrize(
    "source",
    [
        SMALL_URDF,
        "\ufeff" + SMALL_URDF,
        "\ufeff  \n" + SMALL_URDF,
        SMALL_URDF.encode(),
        b"\xef\xbb\xbf" + SMALL_URDF.encode(),
        bytearray(b"\xef\xbb\xbf\n" + SMALL_URDF.encode()),
    ],
    ids=["str", "str+bom", "str+bom+space", "bytes", "bytes+bom", "bytearray+bom"],
)
def test_xml_text_with_or_without_bom(source):
    assert SerialChain.from_urdf(source).joint_names == ["j"]


def test_paths_as_str_bytes_and_pathlike(tmp_path):
    f = tmp_path / "robot.urdf"
    f.write_bytes(b"\xef\xbb\xbf" + SMALL_URDF.encode())
    for src in (f, str(f), bytes(f)):
        assert SerialChain.from_urdf(src).joint_names == ["j"]


def test_not_a_regular_file_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="is not a regular file \\(a directory\\)") as e:
        SerialChain.from_urdf(tmp_path)
    assert e.value.field == "urdf"
    if Path("/dev/null").exists():
        with pytest.raises(ConfigError, match="not a regular file \\(a character device\\)"):
            SerialChain.from_urdf("/dev/null")
    with pytest.raises(ConfigError, match="cannot read"):
        SerialChain.from_urdf(str(tmp_path / "nothing.urdf"))
    with pytest.raises(ConfigError, match="cannot read"):
        SerialChain.from_urdf("robot\0.urdf")
    with pytest.raises(ConfigError) as e:
        SerialChain.from_urdf(12)
    assert e.value.field == "urdf"


@pytest.mark.skipif(not hasattr(__import__("os"), "mkfifo"), reason="no FIFOs on this platform")
def test_fifo_is_refused_without_blocking(tmp_path):
    """Opening a FIFO with no writer blocks forever; the loader must refuse it first. Run in a
    child process with a timeout, so that a regression fails instead of hanging the suite."""
    import os
    import subprocess
    import sys

    fifo = tmp_path / "robot.urdf"
    os.mkfifo(fifo)
    code = (
        "import sys, avservo\n"
        "try:\n"
        "    avservo.SerialChain.from_urdf(sys.argv[1])\n"
        "except avservo.ConfigError as e:\n"
        "    print(e)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(fifo)], capture_output=True, text=True, timeout=60, check=True
    )
    assert "is not a regular file (a FIFO)" in out.stdout, out.stdout + out.stderr


PHYSICAL_CASES = {
    # inertia (ixx ixy ixz iyy iyz izz), mass, needle (None: accepted)
    "triangle broken": ("0.1 0 0 0.1 0 0.3", 1.0, "break the triangle inequality (0.3 > 0.1 + 0.1)"),
    "triangle broken, rotated": ("0.2 0.05 0 0.2 0 0.41", 1.0, "break the triangle inequality"),
    "negative moment": ("0.1 0 0 -0.01 0 0.1", 1.0, "a negative principal moment"),
    "indefinite": ("0.1 0.2 0 0.1 0 0.1", 1.0, "a negative principal moment"),
    "zero mass, nonzero inertia": ("0 0 0 0 0 0.5", 0.0, "a zero mass with a nonzero inertia tensor"),
    "equality (a thin rod)": ("0.1 0 0 0.2 0 0.3", 1.0, None),
    "equality within 1e-9": (f"0.1 0 0 0.2 0 {0.3 * (1 + 1e-10)!r}", 1.0, None),
    "point mass": ("0 0 0 0 0 0", 2.0, None),
}


@pytest.mark.parametrize("case", list(PHYSICAL_CASES))
def test_physically_impossible_inertials_are_refused(case):
    inertia, mass, needle = PHYSICAL_CASES[case]
    text = urdf(
        link("base")
        + link("a")
        + joint("j1", "base", "a")
        + link("b", mass, inertia=inertia)
        + joint("j2", "a", "b")
    )
    if needle is None:
        assert SerialChain.from_urdf(text).dof == 2
        return
    with pytest.raises(ConfigError) as e:
        SerialChain.from_urdf(text)
    assert "link 'b' <inertia>" in str(e.value) and needle in str(e.value), str(e.value)
    # also in a link merged into the chain (fixed), but not in one fixed to the base (dropped)
    fixed = urdf(
        link("base")
        + link("a")
        + joint("j1", "base", "a")
        + link("b", mass, inertia=inertia)
        + joint("f", "a", "b", "fixed")
    )
    with pytest.raises(ConfigError, match="link 'b' <inertia>"):
        SerialChain.from_urdf(fixed)
    dropped = urdf(
        link("base")
        + link("a")
        + joint("j1", "base", "a")
        + link("b", mass, inertia=inertia)
        + joint("f", "base", "b", "fixed")
    )
    assert SerialChain.from_urdf(dropped).dof == 1


# --- bounded parsing: a size limit and a time limit ---------------------------------------------


def _long_chain(n: int) -> str:
    link = (
        '<link name="l{i}"><inertial><mass value="1"/>'
        '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
    )
    joint = (
        '<joint name="j{i}" type="revolute"><parent link="l{p}"/><child link="l{i}"/>'
        '<origin xyz="0 0 0.1"/><axis xyz="0 0 1"/></joint>'
    )
    body = "".join(link.format(i=i) + joint.format(i=i, p=i - 1) for i in range(1, n + 1))
    return '<robot name="long"><link name="l0"/>' + body + "</robot>"


def test_a_urdf_beyond_the_size_limit_is_refused_before_it_is_parsed(tmp_path, monkeypatch):
    import avservo.models.files

    text = _long_chain(50)
    monkeypatch.setattr(avservo.models.files, "MAX_MODEL_BYTES", len(text) - 1)
    for source in (text, text.encode()):
        with pytest.raises(ConfigError, match="MAX_MODEL_BYTES") as e:
            SerialChain.from_urdf(source)
        assert e.value.field == "urdf"
    path = tmp_path / "long.urdf"
    path.write_text(text)
    with pytest.raises(ConfigError, match="MAX_MODEL_BYTES"):
        SerialChain.from_urdf(str(path))
    monkeypatch.setattr(avservo.models.files, "MAX_MODEL_BYTES", len(text))  # adjustable
    assert SerialChain.from_urdf(str(path)).dof == 50


def test_the_default_size_limit_refuses_a_50_mb_urdf_at_once():
    import time

    text = _long_chain(1)[: -len("</robot>")] + " " * (50 * 2**20) + "</robot>"
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match="MiB"):
        SerialChain.from_urdf(text)
    assert time.perf_counter() - t0 < 1.0


def test_a_urdf_that_takes_too_long_is_refused(monkeypatch):
    import avservo.models.files

    monkeypatch.setattr(avservo.models.files, "MAX_MODEL_SECONDS", 1e-9)
    with pytest.raises(ConfigError, match="MAX_MODEL_SECONDS") as e:
        SerialChain.from_urdf(_long_chain(200))
    assert e.value.field == "urdf"


def test_reading_a_long_chain_takes_time_linear_in_its_links():
    """The walk that finds cycles visits each link once (it used to walk up from every link:
    quadratic in a long chain)."""
    import time

    def seconds(n: int) -> float:
        text = _long_chain(n)
        t0 = time.perf_counter()
        SerialChain.from_urdf(text, tip_link=f"l{n}")
        return time.perf_counter() - t0

    small, large = min(seconds(300) for _ in range(2)), min(seconds(2400) for _ in range(2))
    assert large < 8 * small * 2.0, f"300 links: {small:.3f} s, 2400 links: {large:.3f} s"


def test_to_core_converts_a_chain_once_until_a_number_changes(monkeypatch):
    """The chain's methods call the core with ``to_core()`` at every call: a chain whose numbers
    are those of its last conversion gets a copy of it, and any edit (an attribute set, an
    array changed in place, a list for an array) converts again, with the same result as a
    fresh chain's."""
    arm = SerialChain.from_urdf(avservo.data_path("ur5.urdf"))
    calls = []
    convert = SerialChain._converted
    monkeypatch.setattr(SerialChain, "_converted", lambda self: calls.append(1) or convert(self))

    def same(a, b):
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)

    first = arm.to_core()
    again = arm.to_core()
    assert len(calls) == 1
    same(first, again)
    again["inertia"][2][0] = -1.0  # a copy: editing it reaches neither the chain nor the memo
    assert arm.to_core()["inertia"][2][0] == first["inertia"][2][0] and len(calls) == 1
    fresh = SerialChain.from_urdf(avservo.data_path("ur5.urdf"))
    for edit in (
        lambda c: setattr(c.links[2], "mass", c.links[2].mass * 1.3),
        lambda c: c.links[2].com.__setitem__(0, c.links[2].com[0] + 0.01),
        lambda c: setattr(c.joints[1], "origin_xyz", list(c.joints[1].origin_xyz)),
        lambda c: setattr(c.joints[4], "friction", 0.25),
    ):
        before = len(calls)
        edit(arm)
        edit(fresh)
        d = arm.to_core()
        assert len(calls) == before + 1
        same(d, convert(fresh))
    arm.links[2].mass = float("nan")
    with pytest.raises(avservo.ConfigError, match=r"chain.links\[2\].mass"):
        arm.to_core()

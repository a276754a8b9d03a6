"""SerialChain.from_urdf: lock, don't drop. Everything that hangs off the chain (a gripper's hand and
fingers on prismatic joints, sensors, a revolute side branch off a mid link, the joints beyond the
tip) is locked and merged into the chain link it hangs from, as Pinocchio's ``buildReducedModel``
does; ``armature`` and ``locked`` are validated; the automatic tip never takes a gripper's jaw.

The dynamics are compared with Pinocchio's reduced model (``buildReducedModel`` + ``crba``,
``computeGeneralizedGravity``, ``computeCoriolisMatrix``, ``rnea``) at random states, to 1e-12
relative to each quantity's scale, on a synthetic URDF written here and on the vendor Panda URDF
(``tests/data/panda.urdf``, with its hand and two prismatic fingers).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from avservo import ConfigError
from avservo.models.chain import SerialChain
from avservo.models.geometry import rpy_to_matrix

DATA = Path(__file__).parent / "data"
PANDA_URDF = DATA / "panda.urdf"
RTOL = 1e-12
SEED = 20251217


# --------------------------------------------------------------------------------------------
# a synthetic arm with a gripper, written from random physical inertials
# --------------------------------------------------------------------------------------------


def _fmt(v):
    return " ".join(repr(float(x)) for x in np.atleast_1d(v))


def _inertial(rng, name, mass=None):
    m = rng.uniform(0.2, 3.0) if mass is None else mass
    dims = rng.uniform(0.02, 0.3, 3)
    d = (
        m
        / 12.0
        * np.array([dims[1] ** 2 + dims[2] ** 2, dims[0] ** 2 + dims[2] ** 2, dims[0] ** 2 + dims[1] ** 2])
    )
    r = rpy_to_matrix(rng.uniform(-np.pi, np.pi, 3))
    i = r @ np.diag(d) @ r.T  # a full tensor in the <inertial> frame, itself rotated by rpy below
    return (
        f'<link name="{name}"><inertial><origin xyz="{_fmt(rng.uniform(-0.1, 0.1, 3))}" '
        f'rpy="{_fmt(rng.uniform(-np.pi, np.pi, 3))}"/><mass value="{float(m)!r}"/>'
        f'<inertia ixx="{float(i[0, 0])!r}" ixy="{float(i[0, 1])!r}" ixz="{float(i[0, 2])!r}" '
        f'iyy="{float(i[1, 1])!r}" iyz="{float(i[1, 2])!r}" izz="{float(i[2, 2])!r}"/></inertial></link>'
    )


def _joint(rng, name, parent, child, jtype="revolute", axis=None, limits=(-2.5, 2.5), extra=""):
    ax = rng.normal(size=3) if axis is None else np.asarray(axis, float)
    lim = f'<limit lower="{limits[0]!r}" upper="{limits[1]!r}" effort="1" velocity="1"/>' if limits else ""
    return (
        f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{_fmt(rng.uniform(-0.3, 0.3, 3))}" rpy="{_fmt(rng.uniform(-np.pi, np.pi, 3))}"/>'
        f'<axis xyz="{_fmt(ax)}"/>{lim}{extra}</joint>'
    )


def gripper_arm_urdf(seed=SEED) -> str:
    """world -> base (fixed) -> j1 -> l1 -> j2 -> l2 (mid link: a revolute side branch ``side_j``
    carrying ``side`` and a fixed ``side_sensor``) -> j3 -> l3 (a fixed ``sensor``) -> j4 -> l4
    -> hand (fixed) with two prismatic fingers (``finger_r`` mimics ``finger_l``) and a revolute
    ``camera_pan`` whose limits exclude 0 (so its default lock is its lower limit)."""
    rng = np.random.default_rng(seed)
    body = (
        '<link name="world"/>'
        + _inertial(rng, "base")
        + '<joint name="world_fix" type="fixed"><parent link="world"/><child link="base"/>'
        + '<origin xyz="0.1 -0.2 0.3" rpy="0.2 -0.1 0.4"/></joint>'
        + _inertial(rng, "l1")
        + _joint(rng, "j1", "base", "l1", axis=[0, 0, 1])
        + _inertial(rng, "l2")
        + _joint(rng, "j2", "l1", "l2", axis=[0, 1, 0], extra='<dynamics damping="0.3"/>')
        + _inertial(rng, "side")
        + _joint(rng, "side_j", "l2", "side", limits=(-1.0, 1.0))
        + _inertial(rng, "side_sensor", mass=0.05)
        + '<joint name="side_sensor_fix" type="fixed"><parent link="side"/><child link="side_sensor"/>'
        + '<origin xyz="0.05 0 0.02" rpy="0 0.3 0"/></joint>'
        + _inertial(rng, "l3")
        + _joint(rng, "j3", "l2", "l3")
        + _inertial(rng, "sensor", mass=0.1)
        + '<joint name="sensor_fix" type="fixed"><parent link="l3"/><child link="sensor"/>'
        + '<origin xyz="0 0.1 0" rpy="0.5 0 0"/></joint>'
        + _inertial(rng, "l4")
        + _joint(rng, "j4", "l3", "l4", extra='<dynamics damping="0.1" armature="0.05"/>')
        + _inertial(rng, "hand", mass=0.7)
        + '<joint name="hand_fix" type="fixed"><parent link="l4"/><child link="hand"/>'
        + '<origin xyz="0 0 0.1" rpy="0 0 -0.785"/></joint>'
        + _inertial(rng, "finger_l", mass=0.02)
        + _joint(rng, "finger_l", "hand", "finger_l", "prismatic", axis=[0, 1, 0], limits=(0.0, 0.04))
        + _inertial(rng, "finger_r", mass=0.02)
        + _joint(
            rng,
            "finger_r",
            "hand",
            "finger_r",
            "prismatic",
            axis=[0, -1, 0],
            limits=(0.0, 0.04),
            extra='<mimic joint="finger_l"/>',
        )
        + _inertial(rng, "camera", mass=0.15)
        + _joint(rng, "camera_pan", "hand", "camera", limits=(0.2, 0.9))
    )
    # a link name may equal a joint name in URDF; finger_l/finger_r use that
    return f'<?xml version="1.0"?>\n<robot name="gripper_arm">{body}</robot>\n'


# --------------------------------------------------------------------------------------------
# Pinocchio's reduced model
# --------------------------------------------------------------------------------------------


def pin_reduced(pin, model, chain: SerialChain, lock_values: dict[str, float]):
    """Pinocchio's model with every joint but the chain's locked at ``lock_values`` (0 if absent)."""
    q_ref = pin.neutral(model)
    lock_ids = []
    for jid in range(1, model.njoints):
        name = model.names[jid]
        if name in chain.joint_names:
            continue
        lock_ids.append(jid)
        if name in lock_values:
            assert model.joints[jid].nq == 1
            q_ref[model.joints[jid].idx_q] = lock_values[name]
    reduced = pin.buildReducedModel(model, lock_ids, q_ref)
    assert list(reduced.names)[1:] == chain.joint_names
    assert reduced.nq == reduced.nv == chain.dof
    reduced.armature[:] = [j.armature for j in chain.joints]
    reduced.gravity.linear = np.asarray(chain.gravity_acceleration, dtype=float)
    return reduced


def worst_vs_pinocchio(pin, chain: SerialChain, model, states=20, seed=SEED):
    """Largest deviation of M, g, the Slotine-Li torque and rnea from Pinocchio's, each relative to
    max(|Pinocchio's value|, 1), over random states."""
    data = model.createData()
    rng = np.random.default_rng(seed)
    n = chain.dof
    fric = np.array([j.friction for j in chain.joints])
    lim = chain.limits
    worst = dict.fromkeys(("M", "g", "slotine_li", "rnea"), 0.0)

    def dev(key, a, b):
        worst[key] = max(worst[key], float(np.abs(a - b).max()) / max(float(np.abs(b).max()), 1.0))

    for _ in range(states):
        q = rng.uniform(np.maximum(lim[:, 0], -np.pi), np.minimum(lim[:, 1], np.pi))
        qd, v, a = rng.normal(0, 1.5, n), rng.normal(0, 1.5, n), rng.normal(0, 3.0, n)
        m = pin.crba(model, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        dev("M", chain.inertia(q), m)
        g = pin.computeGeneralizedGravity(model, data, q).copy()
        dev("g", chain.gravity(q), g)
        c = pin.computeCoriolisMatrix(model, data, q, qd).copy()
        dev("slotine_li", chain.slotine_li(q, qd, v, a), m @ a + c @ v + g + fric * v)
        dev("rnea", chain.slotine_li(q, v, v, a), pin.rnea(model, data, q, v, a) + fric * v)
    return worst


@pytest.fixture(scope="module")
def pin():
    return pytest.importorskip(
        "pinocchio", reason="Pinocchio is not installed (`pip install pin`); the cross-check is skipped"
    )


SYNTH_CASES = {
    # tip, locked values given (the others at their defaults)
    "tip l4, defaults": ("l4", {}),
    "tip l4, locked": ("l4", {"side_j": -0.7, "finger_l": 0.031, "camera_pan": 0.55}),
    "tip l3, j4 locked beyond": ("l3", {"j4": 1.1, "side_j": 0.4, "finger_l": 0.012}),
    "tip hand, j3 locked on the path": ("hand", {"j3": -0.6}),
}


@pytest.mark.parametrize("case", list(SYNTH_CASES))
def test_synthetic_gripper_arm_matches_pinocchio_reduced_model(pin, case):
    tip, locked = SYNTH_CASES[case]
    text = gripper_arm_urdf()
    arm = np.random.default_rng(1).uniform(0.0, 0.2, 4 - ("j4" in locked) - ("j3" in locked))
    chain = SerialChain.from_urdf(
        text, tip_link=tip, locked=locked, gravity=(0.3, -0.2, -9.80665), armature=arm
    )
    # the values Pinocchio must lock at: ours, with the defaults spelled out
    values = {"side_j": 0.0, "finger_l": 0.0, "camera_pan": 0.2, **locked}
    values["finger_r"] = values["finger_l"]  # <mimic joint="finger_l"/>, multiplier 1
    model = pin_reduced(pin, pin.buildModelFromXML(text), chain, values)
    worst = worst_vs_pinocchio(pin, chain, model)
    assert max(worst.values()) <= RTOL, worst
    # the locked links are frames at their locked pose, on the link they hang from
    i_hand = chain.frames["hand"][0] if "hand" in chain.frames else chain.link_names.index("l4")
    for name in ("finger_l", "finger_r", "camera"):
        assert chain.frames[name][0] == i_hand
    assert chain.frames["side"][0] == chain.link_names.index("l2")
    # armature: the URDF's (j4) plus the argument
    if "j4" in chain.joint_names:
        i4 = chain.joint_names.index("j4")
        assert chain.joints[i4].armature == pytest.approx(0.05 + arm[i4], abs=1e-15)


def test_a_planted_bug_is_caught(pin, monkeypatch):
    """The comparison is sharp: merging a locked link's inertia without its rotation fails it."""
    import avservo.models.urdf_tree as ch_mod  # where the URDF walk merges the inertias

    text = gripper_arm_urdf()
    locked = {"side_j": -0.7, "finger_l": 0.031, "camera_pan": 0.55}
    good = SerialChain.from_urdf(text, tip_link="l4", locked=locked)
    real = ch_mod.inertial_to_params

    def unrotated(mass, com, inertia):  # drops the rotation of every tensor merged into a link
        return real(mass, com, np.diag(np.diag(inertia)))

    monkeypatch.setattr(ch_mod, "inertial_to_params", unrotated)
    bad = SerialChain.from_urdf(text, tip_link="l4", locked=locked)
    monkeypatch.undo()
    values = {**locked, "finger_r": 0.031}
    model = pin_reduced(pin, pin.buildModelFromXML(text), good, values)
    assert max(worst_vs_pinocchio(pin, good, model, states=3).values()) <= RTOL
    assert worst_vs_pinocchio(pin, bad, model, states=3)["M"] > 1e-6


def test_panda_with_hand_matches_pinocchio_reduced_model(pin):
    chain = SerialChain.from_urdf(PANDA_URDF, locked={"panda_finger_joint1": 0.03}, armature=0.1)
    assert chain.joint_names == [f"panda_joint{i}" for i in range(1, 8)]  # the jaws are not joints
    assert {"panda_hand", "panda_hand_tcp", "panda_leftfinger", "panda_rightfinger"} <= set(chain.frames)
    # link 7 carries the hand (0.73 kg) and both fingers (0.015 kg each)
    assert chain.links[-1].mass == pytest.approx(0.735522 + 0.73 + 0.03, abs=1e-12)
    values = {"panda_finger_joint1": 0.03, "panda_finger_joint2": 0.03}  # joint2 mimics joint1
    model = pin_reduced(pin, pin.buildModelFromUrdf(str(PANDA_URDF)), chain, values)
    worst = worst_vs_pinocchio(pin, chain, model)
    assert max(worst.values()) <= RTOL, worst
    # and the finger positions: the frame of the left finger at its locked pose
    data = model.createData()
    q = np.array([0.1, -0.4, 0.3, -1.9, 0.2, 1.5, 0.7])
    pin.framesForwardKinematics(model, data, q)
    fid = model.getFrameId("panda_leftfinger")
    np.testing.assert_allclose(chain.frame_pose(q, "panda_leftfinger"), data.oMf[fid].homogeneous, atol=1e-14)


# --------------------------------------------------------------------------------------------
# the automatic tip
# --------------------------------------------------------------------------------------------


def urdf(body: str) -> str:
    return f'<?xml version="1.0"?>\n<robot name="t">{body}</robot>\n'


def link(name, mass=1.0):
    return (
        f'<link name="{name}"><inertial><mass value="{mass}"/>'
        '<inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>'
    )


def joint(name, parent, child, jtype="revolute", extra="", limits=True):
    lim = '<limit lower="-2" upper="2" effort="1" velocity="1"/>' if limits and jtype != "continuous" else ""
    return (
        f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>{lim}{extra}</joint>'
    )


def arm(n=3, body=""):
    """base -> a1 ... an, plus ``body``."""
    out = link("base")
    parent = "base"
    for i in range(1, n + 1):
        out += link(f"a{i}") + joint(f"q{i}", parent, f"a{i}")
        parent = f"a{i}"
    return urdf(out + body)


def test_auto_tip_locks_prismatic_jaws():
    body = (
        link("palm")
        + joint("palm_fix", "a3", "palm", "fixed")
        + link("fl", 0.1)
        + joint("jaw_l", "palm", "fl", "prismatic")
        + link("fr", 0.1)
        + joint("jaw_r", "palm", "fr", "prismatic", extra='<mimic joint="jaw_l" multiplier="-1"/>')
    )
    ch = SerialChain.from_urdf(arm(3, body), locked={"jaw_l": 0.5})
    assert ch.joint_names == ["q1", "q2", "q3"] and ch.links[-1].mass == pytest.approx(2.2)
    # jaw_r follows jaw_l through its <mimic>, clipped into its limits [-2, 2]
    np.testing.assert_allclose(ch.frames["fr"][1][:3, 3], [0, 0, 0.2 - 0.5], atol=1e-15)
    np.testing.assert_allclose(ch.frames["fl"][1][:3, 3], [0, 0, 0.2 + 0.5], atol=1e-15)
    ch = SerialChain.from_urdf(arm(3, body), locked={"jaw_l": 1.5, "jaw_r": 0.25})  # given: not mimicked
    np.testing.assert_allclose(ch.frames["fr"][1][:3, 3], [0, 0, 0.45], atol=1e-15)


def test_auto_tip_refuses_to_drop_the_joints_after_a_prismatic_axis():
    """A linear axis (a torso lift) with revolute joints after it is not a jaw: the automatic
    chain would end before it and lock them without a word. Refused, naming both fixes, each
    of which works."""
    body = link("s") + joint("lift", "a2", "s", "prismatic") + link("b1") + joint("r1", "s", "b1")
    body += link("b2") + joint("r2", "b1", "b2")
    with pytest.raises(ConfigError) as err:
        SerialChain.from_urdf(arm(2, body))
    msg = str(err.value)
    assert (
        err.value.field == "tip_link" and "'lift', a prismatic joint with 2 revolute joints after it" in msg
    )
    assert "locked={'lift': value}" in msg and "tip_link='a2'" in msg
    assert SerialChain.from_urdf(arm(2, body), locked={"lift": 0.3}).joint_names == ["q1", "q2", "r1", "r2"]
    assert SerialChain.from_urdf(arm(2, body), tip_link="a2").joint_names == ["q1", "q2"]


def test_auto_tip_locks_revolute_fingers():
    """Two revolute fingers of two joints each after a 3-joint arm: an end effector, locked."""
    body = (
        link("f1a")
        + joint("f1_base", "a3", "f1a")
        + link("f1b")
        + joint("f1_tip", "f1a", "f1b")
        + link("f2a")
        + joint("f2_base", "a3", "f2a")
        + link("f2b")
        + joint("f2_tip", "f2a", "f2b")
    )
    ch = SerialChain.from_urdf(arm(3, body))
    assert ch.joint_names == ["q1", "q2", "q3"] and ch.links[-1].mass == pytest.approx(5.0)
    # ... but not after a 2-joint arm: as long as the chain before them, so ambiguous
    short = arm(2, body.replace('"a3"', '"a2"'))
    with pytest.raises(ConfigError, match="ambiguous") as e:
        SerialChain.from_urdf(short)
    assert e.value.field == "tip_link" and "f1b" in str(e.value) and "f2b" in str(e.value)
    assert SerialChain.from_urdf(short, tip_link="f1b").joint_names == ["q1", "q2", "f1_base", "f1_tip"]


def test_auto_tip_never_takes_a_mimicked_jaw():
    """A Robotiq-like jaw: one actuated revolute joint that others mimic; it is locked, not a joint."""
    body = (
        link("knuckle")
        + joint("finger_joint", "a3", "knuckle")
        + link("inner")
        + joint("inner_knuckle", "a3", "inner", extra='<mimic joint="finger_joint"/>')
    )
    ch = SerialChain.from_urdf(arm(3, body), locked={"finger_joint": 0.3})
    assert ch.joint_names == ["q1", "q2", "q3"]
    # the mimic follows its master's locked value (multiplier 1)
    np.testing.assert_allclose(ch.frames["inner"][1][:3, :3], rpy_to_matrix([0, 0, 0.3]), atol=1e-15)
    # a mimic joint whose master is a joint of the chain is not rigid: refused unless given
    body = link("pass") + joint("coupled", "a3", "pass", extra='<mimic joint="q2"/>')
    with pytest.raises(ConfigError, match="mimics 'q2', a joint of the chain") as e:
        SerialChain.from_urdf(arm(3, body), tip_link="a3")
    assert e.value.field == "locked['coupled']"
    ch = SerialChain.from_urdf(arm(3, body), tip_link="a3", locked={"coupled": 0.0})
    assert ch.joint_names == ["q1", "q2", "q3"]


def test_auto_tip_single_chain_and_continuous():
    text = arm(2, link("a3") + joint("q3", "a2", "a3", "continuous"))
    assert SerialChain.from_urdf(text).joint_names == ["q1", "q2", "q3"]


# --------------------------------------------------------------------------------------------
# locked and armature: forms and errors
# --------------------------------------------------------------------------------------------

LOCK_TEXT = arm(
    3,
    link("fl", 0.1)
    + joint("jaw", "a3", "fl", "prismatic")
    + link("f", 0.1)
    + '<joint name="fix" type="fixed"><parent link="a3"/><child link="f"/></joint>'
    + link("fb")
    + joint("free", "a1", "fb", "floating"),
)


def test_floating_branch_locked_at_identity():
    ch = SerialChain.from_urdf(LOCK_TEXT)
    assert ch.joint_names == ["q1", "q2", "q3"] and ch.frames["fb"][0] == 0
    np.testing.assert_allclose(
        ch.frames["fb"][1], np.diag([1.0, 1, 1, 1]) + np.pad([[0.1]], ((2, 1), (3, 0)))
    )


@pytest.mark.parametrize(
    "locked, field, needle",
    [
        ({"nope": 0.0}, "locked['nope']", "no joint 'nope'"),
        ({"jaw": 3.0}, "locked['jaw']", "within the joint's limits [-2.0, 2.0]"),
        ({"jaw": "0.1"}, "locked['jaw']", "a finite number"),
        ({"jaw": True}, "locked['jaw']", "a finite number"),
        ({"jaw": 1j}, "locked['jaw']", "a finite number"),
        ({"jaw": float("nan")}, "locked['jaw']", "a finite number"),
        ({"fix": 0.0}, "locked['fix']", "not a fixed one"),
        ({"free": 0.0}, "locked['free']", "not a floating one"),
        ([("jaw", 0.1)], "locked", "a {joint_name: value} dict"),
    ],
)
def test_bad_locked(locked, field, needle):
    with pytest.raises(ConfigError) as e:
        SerialChain.from_urdf(LOCK_TEXT, locked=locked)
    assert e.value.field == field and needle in str(e.value), str(e.value)


def test_armature_forms():
    base = SerialChain.from_urdf(LOCK_TEXT)
    assert [j.armature for j in base.joints] == [0.0] * 3
    for arg, expected in [
        (0.5, [0.5] * 3),
        (np.float32(0.25), [0.25] * 3),
        (2, [2.0] * 3),
        ([0.1, 0.2, 0.3], [0.1, 0.2, 0.3]),
        (np.array([1, 2, 3]), [1.0, 2.0, 3.0]),
        ({"q2": 0.7}, [0.0, 0.7, 0.0]),
    ]:
        ch = SerialChain.from_urdf(LOCK_TEXT, armature=arg)
        assert [j.armature for j in ch.joints] == pytest.approx(expected), arg
        np.testing.assert_allclose(
            ch.inertia(np.zeros(3)) - base.inertia(np.zeros(3)), np.diag(expected), atol=1e-14
        )
    # added to the URDF's own <dynamics armature>
    text = LOCK_TEXT.replace(
        '<joint name="q1" type="revolute">', '<joint name="q1" type="revolute"><dynamics armature="1.5"/>'
    )
    assert SerialChain.from_urdf(text, armature={"q1": 0.5}).joints[0].armature == 2.0


@pytest.mark.parametrize(
    "arg, field, needle",
    [
        (-1.0, "armature", "a number >= 0"),
        (True, "armature", "a number >= 0"),
        ("0.5", "armature", "a number >= 0"),
        (1j, "armature", "a number >= 0"),
        (float("inf"), "armature", "a number >= 0"),
        ([0.1, 0.2], "armature", "a sequence of 3 numbers >= 0"),
        (np.zeros((3, 1)), "armature", "shape (3, 1)"),
        ([0.1, -0.2, 0.3], "armature[1]", "a number >= 0"),
        ([0.1, None, 0.3], "armature[1]", "a number >= 0"),
        ({"jaw": 0.1}, "armature['jaw']", "not a joint of the chain"),
        ({"q1": -0.1}, "armature['q1']", "a finite number >= 0"),
        ({"q1": "x"}, "armature['q1']", "a finite number >= 0"),
    ],
)
def test_bad_armature(arg, field, needle):
    with pytest.raises(ConfigError) as e:
        SerialChain.from_urdf(LOCK_TEXT, armature=arg)
    assert e.value.field == field and needle in str(e.value), str(e.value)

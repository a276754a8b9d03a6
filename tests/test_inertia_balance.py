"""``inertia="balance"`` of SerialChain.from_urdf and from_mjcf: an inertia whose principal
moments break the triangle inequality (vendor files do, by 0.4-7 %) is refused by default, with
a message that names the option, and repaired by the smallest change when asked.

The rule, by hand: with principal moments ``I_1 <= I_2 <= I_3`` and ``I_3 > I_1 + I_2``, each
moment moves by ``s = (I_3 - I_1 - I_2 + 1e-12 * (I_1 + I_2 + I_3)) / 3`` (the two smaller up,
the largest down) along the same principal axes, so that ``I_1 + I_2 - I_3 = 1e-12 * trace``.
Every expected value below is written out from that formula, not computed by avservo.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from avservo import ConfigError
from avservo.models.chain import SerialChain
from avservo.models.geometry import rpy_to_matrix
from avservo.models.inertia import INERTIA_BALANCE_MARGIN, InertiaRepairWarning

MARGIN = 1e-12  # INERTIA_BALANCE_MARGIN, written out (checked in test_the_margin_is_documented)
RPY = (0.3, -0.2, 0.7)  # the <inertial> frame of the broken link, so the tensor is not diagonal


def _inertia_attrs(t) -> str:
    """The six ``<inertia>`` attributes of a 3x3 tensor (exact repr of each entry)."""
    t = np.asarray(t, dtype=float)
    names = {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2), "iyy": (1, 1), "iyz": (1, 2), "izz": (2, 2)}
    return " ".join(f'{k}="{float(t[ij])!r}"' for k, ij in names.items())


def arm(tensor, sensor=None, rpy=RPY) -> str:
    """A 2-joint URDF whose link ``b`` (mass 2, centre of mass (0.1, -0.05, 0.02), inertial frame
    rotated by ``rpy``) carries ``tensor``; ``sensor``: a tensor for a link fixed to ``b``."""
    r = " ".join(repr(float(x)) for x in rpy)
    fixed = ""
    if sensor is not None:
        fixed = (
            '<link name="sensor"><inertial><origin xyz="0 0.02 0.05"/><mass value="0.3"/>'
            f"<inertia {_inertia_attrs(sensor)}/></inertial></link>"
            '<joint name="sensor_joint" type="fixed"><parent link="b"/><child link="sensor"/>'
            '<origin xyz="0.2 0 0" rpy="0 0.5 0"/></joint>'
        )
    return f"""<?xml version="1.0"?>
<robot name="broken">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0 0 0.1"/><mass value="3"/>
    <inertia ixx="0.05" ixy="0.001" ixz="0" iyy="0.04" iyz="0" izz="0.02"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <link name="b"><inertial><origin xyz="0.1 -0.05 0.02" rpy="{r}"/><mass value="2"/>
    <inertia {_inertia_attrs(tensor)}/></inertial></link>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 0.1 0.2"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  {fixed}
</robot>
"""


def write(tmp_path, text, name="arm.urdf"):
    path = tmp_path / name
    path.write_text(text)
    return path


# Broken tensors (in the <inertial> frame), their principal moments ascending, and the repair by
# hand: (tensor, moments, s, the repaired tensor, the repaired moments, the violation in %).
S3 = (2.06 - 2.0 + MARGIN * 4.06) / 3  # ~0.02
S04 = (0.3012 - 0.3 + MARGIN * 0.6012) / 3  # ~0.0004
SP = (3.09 - 3.0 + MARGIN * 6.09) / 3  # ~0.03
CASES = {
    # 1, 1, 2.06: the largest breaks the inequality by 3 %
    "3 %": (
        np.diag([1.0, 1.0, 2.06]),
        (1.0, 1.0, 2.06),
        S3,
        np.diag([1.0 + S3, 1.0 + S3, 2.06 - S3]),
        (1.0 + S3, 1.0 + S3, 2.06 - S3),
        "3",
    ),
    # 0.1, 0.2, 0.3012 written with the largest moment first (ixx): by 0.4 %
    "0.4 %, largest on x": (
        np.diag([0.3012, 0.1, 0.2]),
        (0.1, 0.2, 0.3012),
        S04,
        np.diag([0.3012 - S04, 0.1 + S04, 0.2 + S04]),
        (0.1 + S04, 0.2 + S04, 0.3012 - S04),
        "0.4",
    ),
    # a product of inertia: the x-y block [[1.5, -0.5], [-0.5, 1.5]] has moments 1 and 2 about
    # (1, 1)/sqrt 2 and (1, -1)/sqrt 2; izz 3.09 > 1 + 2 by 3 %. The repair adds s to the whole
    # x-y block's diagonal (the product stays) and takes s off izz.
    "3 %, with a product": (
        np.array([[1.5, -0.5, 0.0], [-0.5, 1.5, 0.0], [0.0, 0.0, 3.09]]),
        (1.0, 2.0, 3.09),
        SP,
        np.array([[1.5 + SP, -0.5, 0.0], [-0.5, 1.5 + SP, 0.0], [0.0, 0.0, 3.09 - SP]]),
        (1.0 + SP, 2.0 + SP, 3.09 - SP),
        "3",
    ),
}


def test_the_margin_is_documented():
    assert INERTIA_BALANCE_MARGIN == MARGIN
    # the hand values are the expected ones to the margin's size
    np.testing.assert_allclose(CASES["3 %"][4], (1.02, 1.02, 2.04), rtol=0, atol=1e-11)
    np.testing.assert_allclose(CASES["0.4 %, largest on x"][4], (0.1004, 0.2004, 0.3008), rtol=0, atol=1e-11)
    np.testing.assert_allclose(CASES["3 %, with a product"][4], (1.03, 2.03, 3.06), rtol=0, atol=1e-11)


# --------------------------------------------------------------------------------------------
# check (the default): refused, naming the link and the option
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("case", list(CASES))
def test_check_refuses_naming_the_option(tmp_path, case):
    tensor, moments, *_, pct = CASES[case]
    path = write(tmp_path, arm(tensor))
    for call in (
        lambda: SerialChain.from_urdf(path),
        lambda: SerialChain.from_urdf(path, inertia="check"),
    ):
        with pytest.raises(ConfigError) as e:
            call()
        msg = str(e.value)
        assert isinstance(e.value, ValueError)
        assert e.value.field == "urdf link 'b' <inertia>", e.value.field
        assert msg.startswith("invalid URDF: link 'b' <inertia>: principal moments"), msg
        assert "break the triangle inequality" in msg and f"by {pct} %" in msg, msg
        assert 'pass inertia="balance" to SerialChain.from_urdf to repair it' in msg, msg
        assert "or fix the file" in msg and "balanceinertia" in msg, msg


def test_check_names_a_fixed_link_by_its_own_name(tmp_path):
    ok = np.diag([0.001, 0.002, 0.0025])
    path = write(tmp_path, arm(ok, sensor=np.diag([0.001, 0.001, 0.00206])))
    with pytest.raises(ConfigError, match=r"link 'sensor' <inertia>.*inertia=\"balance\"") as e:
        SerialChain.from_urdf(path)
    assert e.value.field == "urdf link 'sensor' <inertia>"


@pytest.mark.parametrize("bad", ["foo", "Balance", "", None, True, 1, ["balance"]])
def test_an_invalid_inertia_keyword_is_refused(tmp_path, bad):
    path = write(tmp_path, arm(np.diag([0.1, 0.2, 0.25])))
    for call in (
        lambda: SerialChain.from_urdf(path, inertia=bad),
        lambda: SerialChain.from_mjcf("<mujoco/>", inertia=bad),  # refused before MuJoCo is needed
    ):
        with pytest.raises(ConfigError) as e:
            call()
        assert e.value.field == "inertia"
        msg = str(e.value)
        assert msg.startswith('invalid inertia: expected "check"') and '"balance"' in msg, msg
        assert f"got {bad!r}" in msg, msg


# --------------------------------------------------------------------------------------------
# balance: repaired by the smallest change, and said so
# --------------------------------------------------------------------------------------------


def _load_balanced(path, needle):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        chain = SerialChain.from_urdf(path, inertia="balance")
    ours = [w for w in caught if issubclass(w.category, InertiaRepairWarning)]
    assert len(ours) == len(caught) == 1, [str(w.message) for w in caught]
    assert issubclass(InertiaRepairWarning, UserWarning)
    assert needle in str(ours[0].message), str(ours[0].message)
    assert ours[0].filename == __file__  # it points at the caller of from_urdf
    return chain, str(ours[0].message)


@pytest.mark.parametrize("case", list(CASES))
def test_balance_repairs_by_the_smallest_change(tmp_path, case):
    tensor, moments, s, fixed, fixed_moments, pct = CASES[case]
    chain, msg = _load_balanced(write(tmp_path, arm(tensor)), "urdf link 'b' <inertia>")
    # the warning: the link, the old and new principal moments, the relative change
    old = ", ".join(f"{m:.6g}" for m in moments)
    new = ", ".join(f"{m:.6g}" for m in fixed_moments)
    assert msg.startswith("SerialChain.from_urdf(inertia=\"balance\"): urdf link 'b' <inertia>"), msg
    assert f"principal moments {old} kg m^2" in msg and f"by {pct} %" in msg, msg
    assert f"balanced to {new} kg m^2" in msg, msg
    rel = s * math.sqrt(3.0) / float(np.linalg.norm(tensor))  # |dI|_F / |I|_F: s on each of 3 axes
    assert f"relative change {100 * rel:.3g} %" in msg, msg

    # the record
    (rec,) = chain.repairs
    assert rec.where == "urdf link 'b' <inertia>" and rec.link == "b"
    np.testing.assert_allclose(rec.moments_before, moments, rtol=1e-14)
    np.testing.assert_allclose(rec.moments_after, fixed_moments, rtol=1e-14)
    assert rec.relative_change == pytest.approx(rel, rel=1e-12)
    assert np.array_equal(rec.inertia_before, tensor)  # as written in the file
    np.testing.assert_allclose(rec.inertia_after, fixed, rtol=0, atol=1e-15)

    # the chain: link b's tensor is the hand-repaired one, rotated from the <inertial> frame;
    # mass and centre of mass as written, link a untouched
    r = rpy_to_matrix(RPY)
    lb = chain.links[1]
    np.testing.assert_allclose(lb.inertia, r @ fixed @ r.T, rtol=0, atol=1e-14)
    assert lb.mass == 2.0
    np.testing.assert_allclose(lb.com, [0.1, -0.05, 0.02], rtol=0, atol=1e-16)
    reference = SerialChain.from_urdf(write(tmp_path, arm(np.diag([0.1, 0.2, 0.25])), "ok.urdf"))
    assert np.array_equal(chain.links[0].inertia, reference.links[0].inertia)

    # the triangle inequality holds, with the margin; the moments moved by s each (+s, +s, -s)
    w = np.linalg.eigvalsh(lb.inertia)
    trace = sum(moments)
    assert w[0] + w[1] - w[2] == pytest.approx(MARGIN * trace, rel=1e-3)
    assert float(np.trace(lb.inertia)) == pytest.approx(trace + s, rel=1e-15)

    # the principal axes are kept: the repaired tensor commutes with the original (symmetric
    # matrices commute exactly when they share their eigenvectors), and where the moments are
    # distinct each axis is the same
    before = r @ tensor @ r.T
    np.testing.assert_allclose(before @ lb.inertia, lb.inertia @ before, rtol=0, atol=1e-13)
    if len(set(moments)) == 3:
        _, v0 = np.linalg.eigh(before)
        _, v1 = np.linalg.eigh(lb.inertia)
        np.testing.assert_allclose(np.abs(np.sum(v0 * v1, axis=0)), 1.0, rtol=0, atol=1e-12)


def test_the_rule_beats_any_other_repair(tmp_path):
    """Lowering only the largest moment, raising only the smaller two, or MuJoCo's mean all
    change the moments more (in the Euclidean norm and in the largest single change)."""
    chain, _ = _load_balanced(write(tmp_path, arm(CASES["3 %"][0])), "link 'b'")
    w0 = np.array([1.0, 1.0, 2.06])
    ours = np.array(chain.repairs[0].moments_after) - w0
    others = {
        "lower the largest": np.array([0.0, 0.0, -0.06]),
        "raise the smaller two": np.array([0.03, 0.03, 0.0]),
        "the mean (MuJoCo)": np.full(3, 4.06 / 3) - w0,
    }
    for name, d in others.items():
        assert np.linalg.norm(ours) < np.linalg.norm(d), name
        assert np.abs(ours).max() <= np.abs(d).max() + 1e-15, name


def test_a_fixed_link_is_repaired_under_its_own_name(tmp_path):
    s = (0.00206 - 0.002 + MARGIN * 0.00406) / 3
    chain, msg = _load_balanced(
        write(tmp_path, arm(np.diag([0.1, 0.2, 0.25]), sensor=np.diag([0.001, 0.001, 0.00206]))),
        "urdf link 'sensor' <inertia>",
    )
    (rec,) = chain.repairs
    assert rec.link == "sensor" and chain.dof == 2
    np.testing.assert_allclose(rec.moments_after, (0.001 + s, 0.001 + s, 0.00206 - s), rtol=1e-13)
    # the same chain as from the file fixed by hand
    by_hand = SerialChain.from_urdf(
        arm(np.diag([0.1, 0.2, 0.25]), sensor=np.diag([0.001 + s, 0.001 + s, 0.00206 - s]))
    )
    for a, b in zip(chain.links, by_hand.links, strict=True):
        assert a.mass == b.mass
        np.testing.assert_allclose(a.com, b.com, rtol=0, atol=1e-15)
        np.testing.assert_allclose(a.inertia, b.inertia, rtol=0, atol=1e-15)


def test_a_link_fixed_to_the_root_is_neither_checked_nor_repaired(tmp_path):
    text = arm(np.diag([0.1, 0.2, 0.25])).replace(
        "</robot>",
        '<link name="stand"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0"'
        ' izz="2.06"/></inertial></link><joint name="stand_joint" type="fixed"><parent link="base"/>'
        '<child link="stand"/></joint></robot>',
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for mode in ("check", "balance"):
            assert SerialChain.from_urdf(text, inertia=mode).repairs == ()


PHYSICAL = {
    "diagonal": np.diag([0.1, 0.2, 0.25]),
    "a thin rod (equality)": np.diag([0.1, 0.2, 0.3]),
    "equality within the tolerance": np.diag([0.1, 0.2, 0.3 * (1 + 1e-10)]),
    "products": np.array([[0.05, 0.004, -0.002], [0.004, 0.04, 0.003], [-0.002, 0.003, 0.03]]),
    "a point mass": np.zeros((3, 3)),
}


@pytest.mark.parametrize("case", list(PHYSICAL))
def test_a_physical_inertia_is_untouched_bit_for_bit(tmp_path, case):
    path = write(tmp_path, arm(PHYSICAL[case], sensor=np.diag([0.001, 0.002, 0.0025])))
    checked = SerialChain.from_urdf(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning at all
        balanced = SerialChain.from_urdf(path, inertia="balance")
    assert balanced.repairs == () and checked.repairs == ()
    for a, b in zip(checked.links, balanced.links, strict=True):
        assert a.mass == b.mass
        assert np.array_equal(a.com, b.com)
        assert np.array_equal(a.inertia, b.inertia)


@pytest.mark.parametrize("case", list(CASES))
def test_the_balanced_chain_has_a_symmetric_positive_definite_mass_matrix(tmp_path, case):
    chain, _ = _load_balanced(write(tmp_path, arm(CASES[case][0])), "link 'b'")
    rng = np.random.default_rng(7)
    for q in [np.zeros(2), *rng.uniform(-3, 3, (20, 2))]:
        m = chain.inertia(q)
        np.testing.assert_allclose(m, m.T, rtol=0, atol=1e-14)
        assert np.linalg.eigvalsh(m)[0] > 0.0
        np.linalg.cholesky(m)
    chain.check()


@pytest.mark.parametrize(
    "inertia, needle",
    [
        ("0.1 0 0 -0.01 0 0.1", "a negative principal moment"),
        ("0.1 0.2 0 0.1 0 0.1", "a negative principal moment"),
    ],
)
def test_balance_still_refuses_a_negative_moment(tmp_path, inertia, needle):
    xx, xy, xz, yy, yz, zz = (float(v) for v in inertia.split())
    tensor = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    path = write(tmp_path, arm(tensor))
    with pytest.raises(ConfigError) as e:
        SerialChain.from_urdf(path, inertia="balance")
    msg = str(e.value)
    assert e.value.field == "urdf link 'b' <inertia>" and needle in msg, msg
    assert 'inertia="balance" repairs only the triangle inequality' in msg, msg


def test_balance_still_refuses_a_zero_mass_with_inertia(tmp_path):
    text = arm(np.diag([1.0, 1.0, 2.06])).replace('<mass value="2"/>', '<mass value="0"/>')
    with pytest.raises(ConfigError, match="a zero mass with a nonzero inertia tensor"):
        SerialChain.from_urdf(text, inertia="balance")


# --------------------------------------------------------------------------------------------
# MJCF: MuJoCo refuses such a body; balance repairs it before MuJoCo compiles the model
# --------------------------------------------------------------------------------------------


def mjcf(diag="1 1 2.06", full="1.5 1.5 3.09 -0.5 0 0", static="0.1 0.2 0.25") -> str:
    """Two hinges: body ``a`` with ``diaginertia``, body ``b`` with ``fullinertia`` (M11 M22 M33
    M12 M13 M23), and a body ``stand`` fixed to the world."""
    return f"""<mujoco model="broken"><compiler angle="radian"/><worldbody>
  <body name="stand" pos="0 0 0.1"><inertial pos="0 0 0" mass="4" diaginertia="{static}"/></body>
  <body name="a" pos="0 0 0.3"><joint name="ja" axis="0 0 1"/>
    <inertial pos="0.02 0 0.1" quat="0.9 0.1 0.3 -0.2" mass="3" diaginertia="{diag}"/>
    <body name="b" pos="0 0.1 0.2"><joint name="jb" axis="0 1 0"/>
      <inertial pos="0.1 -0.05 0.02" mass="2" fullinertia="{full}"/></body></body>
</worldbody></mujoco>"""


def test_mjcf_check_refuses_naming_the_body_and_the_option():
    pytest.importorskip("mujoco")
    with pytest.raises(ConfigError) as e:
        SerialChain.from_mjcf(mjcf(full="0.02 0.03 0.015 0.002 -0.001 0.003"))
    msg = str(e.value)
    assert e.value.field == "mjcf body 'a' <inertial>", e.value.field
    assert msg.startswith("invalid MJCF: body 'a' <inertial>: principal moments 1, 1, 2.06 kg m^2"), msg
    assert "(2.06 > 1 + 1) by 3 %" in msg and "which MuJoCo refuses" in msg, msg
    assert 'pass inertia="balance" to SerialChain.from_mjcf to repair it' in msg, msg


def test_mjcf_balance_repairs_diaginertia_and_fullinertia(tmp_path):
    pytest.importorskip("mujoco")
    path = write(tmp_path, mjcf(static="1 1 2.06"), "arm.xml")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        chain = SerialChain.from_mjcf(path, inertia="balance")
    msgs = [str(w.message) for w in caught if issubclass(w.category, InertiaRepairWarning)]
    assert len(msgs) == len(caught) == 3, msgs
    for name in ("stand", "a", "b"):  # the body fixed to the world too: MuJoCo needs it
        assert any(f"mjcf body '{name}' <inertial>" in m for m in msgs), msgs
    by_body = {r.link: r for r in chain.repairs}
    assert [r.link for r in chain.repairs] == ["stand", "a", "b"]
    np.testing.assert_allclose(by_body["a"].moments_after, CASES["3 %"][4], rtol=1e-14)
    np.testing.assert_allclose(by_body["a"].inertia_after, CASES["3 %"][3], rtol=0, atol=1e-15)
    np.testing.assert_allclose(by_body["b"].moments_after, CASES["3 %, with a product"][4], rtol=1e-14)
    np.testing.assert_allclose(
        by_body["b"].inertia_after, CASES["3 %, with a product"][3], rtol=0, atol=1e-15
    )

    # the chain equals the one of the file fixed by hand (the moments written out), mass and
    # centre of mass as written
    s3, sp = S3, SP
    fixed = mjcf(
        diag=f"{1 + s3!r} {1 + s3!r} {2.06 - s3!r}",
        full=f"{1.5 + sp!r} {1.5 + sp!r} {3.09 - sp!r} -0.5 0 0",
        static=f"{1 + s3!r} {1 + s3!r} {2.06 - s3!r}",
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        by_hand = SerialChain.from_mjcf(fixed)
    assert by_hand.repairs == ()
    for x, y in zip(chain.links, by_hand.links, strict=True):
        assert x.mass == y.mass
        np.testing.assert_allclose(x.com, y.com, rtol=0, atol=1e-15)
        np.testing.assert_allclose(x.inertia, y.inertia, rtol=0, atol=1e-14)
    for lk in chain.links:
        w = np.linalg.eigvalsh(lk.inertia)
        assert w[0] + w[1] - w[2] > 0.0
    for q in np.random.default_rng(3).uniform(-3, 3, (10, 2)):
        m = chain.inertia(q)
        np.testing.assert_allclose(m, m.T, rtol=0, atol=1e-14)
        np.linalg.cholesky(m)


def test_mjcf_a_model_mujoco_compiles_is_untouched(tmp_path):
    pytest.importorskip("mujoco")
    text = mjcf(diag="0.1 0.2 0.3", full="0.02 0.03 0.015 0.002 -0.001 0.003")  # a rod: equality
    checked = SerialChain.from_mjcf(text)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        balanced = SerialChain.from_mjcf(text, inertia="balance")
    assert balanced.repairs == ()
    for x, y in zip(checked.links, balanced.links, strict=True):
        assert x.mass == y.mass and np.array_equal(x.com, y.com) and np.array_equal(x.inertia, y.inertia)


@pytest.mark.parametrize("full", ["1.5 1.5 3.09 -0.5 0 0", "0.02 0.03 0.015 0.002 -0.001 0.003"])
def test_mjcf_balance_leaves_a_negative_moment_to_mujoco(full):
    """Body ``a``'s negative moment is not repaired (body ``b`` is, when broken): MuJoCo's own
    refusal of it comes through."""
    pytest.importorskip("mujoco")
    with pytest.raises(ConfigError, match="MuJoCo cannot load it") as e:
        SerialChain.from_mjcf(mjcf(diag="-0.1 1 1", full=full), inertia="balance")
    assert e.value.field == "mjcf" and "mass and inertia" in str(e.value) and "'a'" in str(e.value)

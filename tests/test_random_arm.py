"""avservo.random_arm: seeded random 6- and 7-joint arms with real arms' lengths and inertials."""

from __future__ import annotations

import numpy as np
import pytest

import avservo
from avservo.models.random_arm import FAMILIES, random_arm


def test_random_arms_are_physical_and_seeded():
    for k in range(6):
        arm = random_arm(k)
        arm.check()
        assert arm.dof in (6, 7) and all(j.armature == 0 for j in arm.joints)
        assert "flange" in arm.frames
        np.testing.assert_array_equal(
            arm.inertia(np.zeros(arm.dof)), random_arm(k).inertia(np.zeros(arm.dof))
        )


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_every_family_has_its_joints_and_real_masses(family):
    for k in range(5):
        arm = random_arm(k, family)
        assert arm.dof == FAMILIES[family] and arm.name == f"random-{family}-{k}"
        masses = [lk.mass for lk in arm.links]
        assert 0.1 <= min(masses) and max(masses) <= 12.0
        assert masses[-1] <= 0.8  # the last link is light: the stiff one without armature
        assert np.isfinite(arm.limits).all()


def test_a_generator_can_be_passed():
    a = random_arm(np.random.default_rng(3))
    b = random_arm(np.random.default_rng(3))
    np.testing.assert_array_equal(a.inertia(np.ones(a.dof)), b.inertia(np.ones(b.dof)))
    with pytest.raises(ValueError, match="family"):
        random_arm(0, "scara")


def test_variants_keep_the_arm_and_add_what_vendor_models_carry():
    from avservo.models.random_arm import VARIANTS

    plain = random_arm(11)
    assert all(j.friction == 0.0 and j.armature == 0.0 for j in plain.joints)
    q = np.linspace(-0.5, 0.5, plain.dof)
    for v in VARIANTS:
        arm = random_arm(11, variant=v)
        assert arm.joint_names == plain.joint_names
        for a, b in zip(arm.joints, plain.joints, strict=True):  # the same geometry
            np.testing.assert_array_equal(a.origin_xyz, b.origin_xyz)
            np.testing.assert_array_equal(a.origin_rotation, b.origin_rotation)
        fric = np.array([j.friction for j in arm.joints])
        arm_ = np.array([j.armature for j in arm.joints])
        if v == "damped":
            assert np.all((fric >= 1.0) & (fric <= 10.0)) and np.all(arm_ == 0.0)
        elif v == "geared":
            assert np.all((arm_ >= 1e-3) & (arm_ <= 0.5)) and np.all((fric >= 0.01) & (fric <= 0.5))
        elif v == "top-heavy":
            assert np.all(fric == 0.0) and np.all(arm_ == 0.0)
            m_plain = np.linalg.eigvalsh(plain.inertia(q))
            assert not np.allclose(np.linalg.eigvalsh(arm.inertia(q)), m_plain)
        else:
            np.testing.assert_array_equal(arm.inertia(q), plain.inertia(q))
    with pytest.raises(avservo.ConfigError) as err:
        random_arm(0, variant="heavy")
    assert err.value.field == "variant"

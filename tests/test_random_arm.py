"""avservo.random_arm: seeded random 6- and 7-joint arms with real arms' lengths and inertials."""

from __future__ import annotations

import numpy as np
import pytest

from avservo.random_arm import FAMILIES, random_arm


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

"""Independent cross-check of avservo's arm model against Pinocchio.

A Pinocchio model of the paper's 3-DOF anthropomorphic arm (spec `paper-scenario.md`) is built
from the physical fields of an `avservo.Anthropomorphic3` object only (so the check follows any
user edit of those fields); Pinocchio's rigid-body algorithms then give M, C, g, the inverse
dynamics and the forward kinematics, which must match avservo's closed forms to 1e-10 relative to each
quantity's natural scale (see `assert_close`; observed errors are ~1e-14 at worst):

- M(q) vs `pin.crba` (upper triangle symmetrized; Pinocchio adds `model.armature` itself);
- C(q, qd) vs `pin.computeCoriolisMatrix`: for this arm Pinocchio's Coriolis matrix *is* the
  Christoffel one (Pinocchio implements a Christoffel-consistent factorization, and the spec's
  closed forms agree with it exactly), so the full matrices are compared, plus the Coriolis vector
  C qd vs `nonLinearEffects - computeGeneralizedGravity` and the skew symmetry of Mdot - 2C, with
  Mdot from Pinocchio's analytic RNEA derivatives (independent of its Coriolis routine);
- g(q) vs `pin.computeGeneralizedGravity`;
- forward kinematics and the Jacobian vs a tip frame (`framesForwardKinematics`, frame Jacobian);
- the Slotine-Li identity Y_d(q, qd, v, a) theta_d = M a + C(q, qd) v + g with Pinocchio's M, C, g,
  and Y_d(q, qd, qd, a) theta_d = `pin.rnea(q, qd, a)`.
Everything runs for the paper's arm and for an arm with unequal, altered parameters (so that
coincidences of equal lengths, masses or armatures cannot hide a bug). The Pinocchio model is
itself checked against the spec's closed forms of M and g.
"""

import numpy as np
import pytest

pin = pytest.importorskip(
    "pinocchio",
    reason="Pinocchio is not installed (`pip install pin`); the cross-check against it is skipped",
)

# A separate import block, so that its sorting does not depend on whether ruff's isort treats
# avservo as first- or third-party.
import avservo  # noqa: E402

RTOL = 1e-10
N_RANDOM_STATES = 50
SEED = 20240607
TIP_FRAME = "tip"

ROBOTS = {
    "paper": {},
    # Unequal, altered values (every field changed, including gravity), so that e.g. swapping
    # l2 and l3, m2 and m3, or armature entries, or hard-coding 9.81 cannot go unnoticed.
    "altered": {
        "link_lengths": [0.3, 0.7, 0.45],
        "link1_inertia": 0.8,
        "masses": [3.0, 7.0],
        "com": [0.2, 0.4],
        "inertia_transverse": [0.11, 0.37],
        "inertia_axial": [0.02, 0.05],
        "armature": [0.1, 2.0, 3.0],
        "gravity_acceleration": 9.80665,
    },
}


# --------------------------------------------------------------------------------------------
# Pinocchio model of the arm
# --------------------------------------------------------------------------------------------


def _rot_x(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def build_pin_model(robot, link1_mass=0.0, link1_com_height=0.0, with_armature=True):
    """Pinocchio model of `robot` (an avservo.Anthropomorphic3), read from its physical fields only.

    - joint 1: revolute about the base z axis, at the origin;
    - joint 2: at height l1; its frame is joint 1's rotated by +90 deg about x, so local x = base x
      (the arm's plane at q1 = 0 is x-z), local y = base z and the joint axis local z = -base y.
      Rotating by q2 about local z maps the link direction x to cos(q2) x + sin(q2) z_base, so q2 > 0
      raises the upper arm and the tip is r = [c1 (l2 c2 + l3 c23), s1 (...), l1 + l2 s2 + l3 s23];
    - joint 3: at l2 along link 2's local x, about the parallel local z;
    - frame "tip" (OP_FRAME) at l3 along link 3's local x.
    Links 2, 3: rods along local x, mass m, centre of mass at c on local x, inertia about the centre of
    mass diag(I_a, I_t, I_t). Link 1: inertia I1 about z only, plus an optional point mass on the z axis
    (`link1_mass` at height `link1_com_height`), which must change nothing in joint space.
    """
    l1, l2, l3 = (float(x) for x in robot.link_lengths)
    m2, m3 = (float(x) for x in robot.masses)
    c2, c3 = (float(x) for x in robot.com)
    it2, it3 = (float(x) for x in robot.inertia_transverse)
    ia2, ia3 = (float(x) for x in robot.inertia_axial)

    model = pin.Model()
    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "joint1")
    model.appendBodyToJoint(
        j1,
        pin.Inertia(
            float(link1_mass),
            np.array([0.0, 0.0, float(link1_com_height)]),
            np.diag([0.0, 0.0, float(robot.link1_inertia)]),
        ),
        pin.SE3.Identity(),
    )
    j2 = model.addJoint(
        j1, pin.JointModelRZ(), pin.SE3(_rot_x(np.pi / 2), np.array([0.0, 0.0, l1])), "joint2"
    )
    model.appendBodyToJoint(
        j2, pin.Inertia(m2, np.array([c2, 0.0, 0.0]), np.diag([ia2, it2, it2])), pin.SE3.Identity()
    )
    j3 = model.addJoint(j2, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([l2, 0.0, 0.0])), "joint3")
    model.appendBodyToJoint(
        j3, pin.Inertia(m3, np.array([c3, 0.0, 0.0]), np.diag([ia3, it3, it3])), pin.SE3.Identity()
    )
    model.addFrame(
        pin.Frame(TIP_FRAME, j3, pin.SE3(np.eye(3), np.array([l3, 0.0, 0.0])), pin.FrameType.OP_FRAME)
    )

    # Armature (reflected rotor inertia). Pinocchio's crba adds it to M's diagonal and rnea adds
    # armature * a to the torque (checked in test_pinocchio_armature_handling), so nothing is added
    # by hand here; nonLinearEffects / computeGeneralizedGravity / computeCoriolisMatrix do not
    # involve accelerations and are unaffected by it.
    model.armature = np.array([float(x) for x in robot.armature]) if with_armature else np.zeros(3)
    model.gravity.linear = np.array([0.0, 0.0, -float(robot.gravity_acceleration)])
    return model


class PinArm:
    """Pinocchio evaluations of the arm's model quantities (all results are copies)."""

    def __init__(self, model):
        self.model = model
        self.data = model.createData()
        self.tip = model.getFrameId(TIP_FRAME)

    def mass_matrix(self, q):
        m = np.array(pin.crba(self.model, self.data, q), copy=True)
        return np.triu(m) + np.triu(m, 1).T  # crba fills the upper triangle only

    def coriolis_matrix(self, q, qd):
        return np.array(pin.computeCoriolisMatrix(self.model, self.data, q, qd), copy=True)

    def gravity(self, q):
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, q), copy=True)

    def coriolis_vector(self, q, qd):
        nle = np.array(pin.nonLinearEffects(self.model, self.data, q, qd), copy=True)
        return nle - self.gravity(q)

    def rnea(self, q, qd, a):
        return np.array(pin.rnea(self.model, self.data, q, qd, a), copy=True)

    def mass_matrix_dot(self, q, qd):
        """dM/dt = sum_k dM/dq_k qd_k, from Pinocchio's analytic RNEA derivatives (no Coriolis matrix).

        At zero velocity rnea(q, 0, e_j) = M(q) e_j + armature_j e_j + g(q), so
        d rnea / dq - d g / dq = d(M e_j)/dq exactly.
        """
        dg_dq = np.array(pin.computeGeneralizedGravityDerivatives(self.model, self.data, q), copy=True)
        mdot = np.empty((3, 3))
        for j in range(3):
            dtau_dq = pin.computeRNEADerivatives(self.model, self.data, q, np.zeros(3), np.eye(3)[j])[0]
            mdot[:, j] = (np.array(dtau_dq, copy=True) - dg_dq) @ qd
        return mdot

    def tip_position(self, q):
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array(self.data.oMf[self.tip].translation, copy=True)

    def tip_jacobian(self, q):
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        jac = pin.getFrameJacobian(self.model, self.data, self.tip, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return np.array(jac[:3, :], copy=True)


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------


def assert_close(actual, expected, scale=0.0, rtol=RTOL, what=""):
    """max |actual - expected| <= rtol * max(max |expected|, scale).

    `scale` is the quantity's natural size for the robot and state (see `Scales`): some entries
    vanish identically (M12, g1) and at special configurations whole quantities do (C = 0 and g = 0
    with the arm straight up), where a purely element-wise relative test would demand exact zeros.
    """
    actual = np.asarray(actual, dtype=float)
    expected = np.asarray(expected, dtype=float)
    assert actual.shape == expected.shape, f"{what}: shape {actual.shape} != {expected.shape}"
    ref = max(float(np.max(np.abs(expected))), float(scale), 1e-300)
    err = float(np.max(np.abs(actual - expected)))
    assert err <= rtol * ref, (
        f"{what}: max error {err:.3e} > {rtol:.0e} * {ref:.3e}\n{actual}\nvs\n{expected}"
    )


def _spec_base_parameters(robot):
    """theta_d from the spec's list (paper-scenario.md, 'Parameterisations'), from the physical fields."""
    _, l2, _ = (float(x) for x in robot.link_lengths)
    m2, m3 = (float(x) for x in robot.masses)
    c2, c3 = (float(x) for x in robot.com)
    it2, it3 = (float(x) for x in robot.inertia_transverse)
    ia2, ia3 = (float(x) for x in robot.inertia_axial)
    a1, a2, a3 = (float(x) for x in robot.armature)
    return np.array(
        [
            float(robot.link1_inertia) + a1,
            ia2,
            ia3,
            it2 + m2 * c2**2 + m3 * l2**2,
            it3 + m3 * c3**2,
            m3 * l2 * c3,
            m2 * c2 + m3 * l2,
            m3 * c3,
            a2,
            a3,
        ]
    )


class Scales:
    """Natural magnitudes of the model's quantities, from the spec's base parameters."""

    def __init__(self, robot):
        th = _spec_base_parameters(robot)
        self.length = float(np.sum(np.abs(np.asarray(robot.link_lengths, dtype=float))))
        self.inertia = float(np.max(np.abs(th)))
        # dM/dq entries are combinations of theta_2..theta_6 (the armature and I1 are constant).
        self.coupling = float(np.sum(np.abs(th[1:6])))
        self.gravity = abs(float(robot.gravity_acceleration)) * float(abs(th[6]) + abs(th[7]))

    def coriolis(self, qd):
        return self.coupling * float(np.max(np.abs(qd)))

    def torque(self, qd, v, a):
        return max(
            self.inertia * float(np.max(np.abs(a))),
            self.coriolis(qd) * float(np.max(np.abs(v))),
            self.gravity,
        )


def _states():
    """Seeded random states (q, qd, v, a) plus a few hand-picked configurations."""
    rng = np.random.default_rng(SEED)
    states = []
    for _ in range(N_RANDOM_STATES):
        q = rng.uniform(-np.pi, np.pi, 3)
        qd, v, a = (rng.normal(0.0, 2.0, 3) for _ in range(3))
        states.append((q, qd, v, a))
    for q in (
        [0.0, 0.0, 0.0],
        [0.3, -0.6, 0.6],
        [0.0, np.pi / 2, 0.0],
        [1.0, 0.2, -np.pi],
        [-2.0, -np.pi / 2, 1.3],
    ):
        qd, v, a = (rng.normal(0.0, 2.0, 3) for _ in range(3))
        states.append((np.array(q), qd, v, a))
    return states


STATES = _states()


@pytest.fixture(params=sorted(ROBOTS), scope="module")
def robot(request):
    return avservo.Anthropomorphic3(**ROBOTS[request.param])


@pytest.fixture(scope="module")
def arm(robot):
    return PinArm(build_pin_model(robot))


@pytest.fixture(scope="module")
def scales(robot):
    return Scales(robot)


# --------------------------------------------------------------------------------------------
# Sanity of the Pinocchio model itself
# --------------------------------------------------------------------------------------------


def test_pinocchio_model_matches_spec_closed_forms(robot, arm, scales):
    """The Pinocchio model reproduces the spec's r(q) and the closed forms of M(q) and g(q).

    This validates the Pinocchio model (axis signs, frames, inertias) independently of avservo;
    if it failed while avservo agreed with these formulas, the Pinocchio model would be at fault.
    """
    th = _spec_base_parameters(robot)
    l1, l2, l3 = (float(x) for x in robot.link_lengths)
    g0 = float(robot.gravity_acceleration)
    for q, *_ in STATES:
        s1, c1 = np.sin(q[0]), np.cos(q[0])
        s2, c2 = np.sin(q[1]), np.cos(q[1])
        s23, c23 = np.sin(q[1] + q[2]), np.cos(q[1] + q[2])
        c3 = np.cos(q[2])
        rho = l2 * c2 + l3 * c23
        r = [c1 * rho, s1 * rho, l1 + l2 * s2 + l3 * s23]
        assert_close(arm.tip_position(q), r, scales.length, what="Pinocchio tip vs spec r")
        m = np.zeros((3, 3))
        m[0, 0] = (
            th[0] + th[1] * s2**2 + th[2] * s23**2 + th[3] * c2**2 + th[4] * c23**2 + 2 * th[5] * c2 * c23
        )
        m[1, 1] = th[3] + th[4] + 2 * th[5] * c3 + th[8]
        m[1, 2] = m[2, 1] = th[4] + th[5] * c3
        m[2, 2] = th[4] + th[9]
        assert_close(arm.mass_matrix(q), m, what="Pinocchio crba vs spec M")
        g = [0.0, g0 * (th[6] * c2 + th[7] * c23), g0 * th[7] * c23]
        assert_close(arm.gravity(q), g, scales.gravity, what="Pinocchio g vs spec g")


def test_pinocchio_armature_handling(robot, arm, scales):
    """Pinocchio's crba adds model.armature to M's diagonal and rnea adds armature * a; the
    velocity-only terms (nonLinearEffects, computeCoriolisMatrix) do not depend on it."""
    bare = PinArm(build_pin_model(robot, with_armature=False))
    armature = np.array([float(x) for x in robot.armature])
    for q, qd, _, a in STATES[:10]:
        assert_close(arm.mass_matrix(q), bare.mass_matrix(q) + np.diag(armature), what="crba armature")
        tau_scale = scales.torque(qd, qd, a)
        assert_close(arm.rnea(q, qd, a), bare.rnea(q, qd, a) + armature * a, tau_scale, what="rnea armature")
        cs = scales.coriolis(qd)
        assert_close(arm.coriolis_vector(q, qd), bare.coriolis_vector(q, qd), cs, what="nle armature")
        assert_close(arm.coriolis_matrix(q, qd), bare.coriolis_matrix(q, qd), cs, what="C armature")


def test_link1_mass_on_axis_changes_nothing(robot, arm, scales):
    """A point mass of link 1 on the joint-1 axis never moves: M, C, g and rnea are unchanged."""
    heavy = PinArm(build_pin_model(robot, link1_mass=4.0, link1_com_height=0.2))
    for q, qd, _, a in STATES[:10]:
        cs = scales.coriolis(qd)
        assert_close(heavy.mass_matrix(q), arm.mass_matrix(q), what="M with link-1 mass")
        assert_close(heavy.coriolis_matrix(q, qd), arm.coriolis_matrix(q, qd), cs, what="C with link-1 mass")
        assert_close(heavy.gravity(q), arm.gravity(q), scales.gravity, what="g with link-1 mass")
        tau_scale = scales.torque(qd, qd, a)
        assert_close(heavy.rnea(q, qd, a), arm.rnea(q, qd, a), tau_scale, what="rnea with link-1 mass")


def test_pinocchio_mdot_matches_finite_differences(arm, scales):
    """PinArm.mass_matrix_dot (analytic RNEA derivatives) vs central differences of crba (loose)."""
    h = 1e-6
    for q, qd, *_ in STATES[:10]:
        fd = (arm.mass_matrix(q + h * qd) - arm.mass_matrix(q - h * qd)) / (2 * h)
        assert_close(arm.mass_matrix_dot(q, qd), fd, scales.coriolis(qd), rtol=1e-7, what="Mdot vs FD")


# --------------------------------------------------------------------------------------------
# avservo vs Pinocchio
# --------------------------------------------------------------------------------------------


def test_base_parameters_match_spec(robot):
    assert_close(robot.base_parameters(), _spec_base_parameters(robot), what="base_parameters")


def test_forward_kinematics_and_jacobian(robot, arm, scales):
    for q, *_ in STATES:
        assert_close(
            robot.forward_kinematics(q), arm.tip_position(q), scales.length, what="forward_kinematics"
        )
        assert_close(robot.jacobian(q), arm.tip_jacobian(q), scales.length, what="jacobian")


def test_inertia_matrix(robot, arm):
    for q, *_ in STATES:
        assert_close(robot.inertia(q), arm.mass_matrix(q), what="M(q)")


def test_gravity(robot, arm, scales):
    for q, *_ in STATES:
        assert_close(robot.gravity(q), arm.gravity(q), scales.gravity, what="g(q)")


def test_coriolis(robot, arm, scales):
    """avservo's C (Christoffel) vs Pinocchio.

    Pinocchio's computeCoriolisMatrix implements a Christoffel-consistent factorization, so for this
    fixed-base arm of revolute joints it is the Christoffel matrix C_ij = sum_k Gamma_ijk(q) qd_k of
    the spec's M (verified: it matches avservo's to machine precision, max ~1e-15 relative), and the
    full matrices are compared. The Coriolis vector C qd is also checked against
    nonLinearEffects - computeGeneralizedGravity, and Mdot = C + C^T (i.e. Mdot - 2C skew-symmetric,
    the paper's Property 2) with Mdot from Pinocchio's analytic RNEA derivatives, which do not use
    computeCoriolisMatrix.
    """
    for q, qd, v, _ in STATES:
        cs = scales.coriolis(qd)
        c = np.asarray(robot.coriolis(q, qd), dtype=float)
        assert_close(c, arm.coriolis_matrix(q, qd), cs, what="C(q, qd) matrix")
        assert_close(c @ qd, arm.coriolis_vector(q, qd), cs * float(np.max(np.abs(qd))), what="C(q, qd) qd")
        mdot = arm.mass_matrix_dot(q, qd)
        assert_close(c + c.T, mdot, cs, what="C + C^T vs Mdot")
        n = mdot - 2.0 * c
        assert_close(n + n.T, np.zeros((3, 3)), cs, what="Mdot - 2C skew-symmetric")
        # The regressor uses C(q, qd) v with v != qd; C is linear in its second argument.
        assert_close(
            robot.coriolis(q, v), arm.coriolis_matrix(q, v), scales.coriolis(v), what="C(q, v) matrix"
        )


def test_slotine_li_regressor_identity(robot, arm, scales):
    """Y_d(q, qd, v, a) theta_d == M a + C(q, qd) v + g, with Pinocchio's M, g and
    pin.computeCoriolisMatrix for C (it equals the Christoffel matrix, see test_coriolis)."""
    theta = np.asarray(robot.base_parameters(), dtype=float)
    for q, qd, v, a in STATES:
        y = np.asarray(robot.dynamics_regressor(q, qd, v, a), dtype=float)
        assert y.shape == (3, 10)
        expected = arm.mass_matrix(q) @ a + arm.coriolis_matrix(q, qd) @ v + arm.gravity(q)
        assert_close(y @ theta, expected, scales.torque(qd, v, a), what="Y_d(q, qd, v, a) theta_d")


def test_regressor_matches_rnea(robot, arm, scales):
    """Y_d(q, qd, qd, a) theta_d == pin.rnea(q, qd, a) (armature included by Pinocchio)."""
    theta = np.asarray(robot.base_parameters(), dtype=float)
    for q, qd, _, a in STATES:
        tau = np.asarray(robot.dynamics_regressor(q, qd, qd, a), dtype=float) @ theta
        assert_close(tau, arm.rnea(q, qd, a), scales.torque(qd, qd, a), what="Y_d theta_d vs rnea")


def test_follows_field_edits():
    """Editing the robot's fields after construction changes both models the same way."""
    robot = avservo.Anthropomorphic3()
    robot.link_lengths = [0.35, 0.55, 0.65]
    robot.masses = [4.0, 2.5]
    robot.com = [0.3, 0.1]
    robot.armature = [1.5, 0.5, 0.25]
    robot.gravity_acceleration = 3.71
    arm = PinArm(build_pin_model(robot))
    scales = Scales(robot)
    theta = np.asarray(robot.base_parameters(), dtype=float)
    for q, qd, _, a in STATES[:10]:
        assert_close(robot.forward_kinematics(q), arm.tip_position(q), scales.length, what="edited r")
        assert_close(robot.inertia(q), arm.mass_matrix(q), what="edited M")
        assert_close(robot.coriolis(q, qd), arm.coriolis_matrix(q, qd), scales.coriolis(qd), what="edited C")
        assert_close(robot.gravity(q), arm.gravity(q), scales.gravity, what="edited g")
        tau = np.asarray(robot.dynamics_regressor(q, qd, qd, a), dtype=float) @ theta
        assert_close(tau, arm.rnea(q, qd, a), scales.torque(qd, qd, a), what="edited rnea")

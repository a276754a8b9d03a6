"""Bad input raises avservo.ConfigError (a ValueError) naming the field and the expected form."""

from __future__ import annotations

import math

import numpy as np
import pytest

import avservo


def run_with(edit):
    sc = avservo.paper_scenario()
    sc.duration = 0.01
    edit(sc)
    return avservo.simulate(sc)


CASES = [
    # (edit, field named in the message, fragment of the expected form)
    (lambda s: setattr(s, "dt", 0.0), "dt", "> 0"),
    (lambda s: setattr(s, "dt", -1e-3), "dt", "> 0"),
    (lambda s: setattr(s, "dt", math.nan), "dt", "finite"),
    (lambda s: setattr(s, "duration", 0.0), "duration", "> 0"),
    (lambda s: setattr(s, "duration", -5.0), "duration", "> 0"),
    (lambda s: setattr(s, "duration", math.inf), "duration", "finite"),
    (lambda s: (setattr(s, "duration", 1e5), setattr(s, "dt", 1e-3)), "duration", "at most"),
    (lambda s: setattr(s, "q0", [0.1, 0.2]), "q0", "3 finite numbers"),
    (lambda s: setattr(s, "q0", [0.1, math.nan, 0.2]), "q0", "finite"),
    (lambda s: setattr(s, "qd0", [[0, 0, 0]]), "qd0", "3 finite numbers"),
    (lambda s: setattr(s, "q0", "abc"), "q0", "3 finite numbers"),
    (lambda s: setattr(s.robot, "link_lengths", [0.5, 0.5]), "robot.link_lengths", "3"),
    (lambda s: setattr(s.robot, "masses", [10.0, -1.0]), "robot.masses", ">= 0"),
    (lambda s: setattr(s.robot, "armature", [5.0, 5.0, math.inf]), "robot.armature", "finite"),
    (
        lambda s: (setattr(s.robot, "link1_inertia", 0.0), setattr(s.robot, "armature", [0.0, 5, 5])),
        "robot.link1_inertia",
        "M(q)",
    ),  # fmt: skip
    (lambda s: setattr(s.camera, "distance", 0.0), "camera.distance", "> 0"),
    (lambda s: setattr(s.camera, "alpha_x", -800.0), "camera.alpha_x", "> 0"),
    (lambda s: setattr(s.gains, "kp", [[0.3, 0.1], [0.0, 0.3]]), "gains.kp", "symmetric"),
    (lambda s: setattr(s.gains, "kp", -0.3), "gains.kp", "positive definite"),
    (lambda s: setattr(s.gains, "kv", [[1.0, 2.0], [2.0, 1.0]]), "gains.kv", "positive definite"),
    (lambda s: setattr(s.gains, "kv", [0.1, 0.2, 0.3]), "gains.kv", "2x2"),
    (lambda s: setattr(s.gains, "kv", math.nan), "gains.kv", "positive definite"),
    (lambda s: setattr(s.gains, "alpha", 0.0), "gains.alpha", "> 0"),
    (lambda s: setattr(s.gains, "alpha", -0.1), "gains.alpha", "> 0"),
    (lambda s: setattr(s.gains, "l_d", np.zeros((10, 10))), "gains.l_d", "positive definite"),
    (lambda s: setattr(s.gains, "l_k", [1.0] * 5), "gains.l_k", "6x6"),
    (lambda s: setattr(s.gains, "l_k", [1, 1, 1, 1, 1, -1]), "gains.l_k", "positive definite"),
    (lambda s: setattr(s.gains, "l_z", np.ones((3, 3))), "gains.l_z", "positive definite"),
    (lambda s: setattr(s, "theta_z_bounds", ([1.3, 0.25], [3.0, 0.6, 0.6])), "theta_z_bounds", "3"),
    (lambda s: setattr(s, "theta_z_bounds", 5.0), "theta_z_bounds", "pair"),
    (
        lambda s: setattr(s, "theta_z_bounds", ([3.0, 0.25, 0.25], [1.3, 0.6, 0.6])),
        "theta_z_bounds",
        "min < max",
    ),  # fmt: skip
    (
        lambda s: setattr(s, "theta_z_bounds", ([1.3, 0.6, 0.25], [3.0, 0.6, 0.6])),
        "theta_z_bounds",
        "min < max",
    ),  # fmt: skip
    # allows z_hat <= 0 somewhere: d_min - max l2 - max l3 = 1.0 - 0.6 - 0.6 < 0
    (
        lambda s: setattr(s, "theta_z_bounds", ([1.0, 0.25, 0.25], [3.0, 0.6, 0.6])),
        "theta_z_bounds",
        "z_hat",
    ),  # fmt: skip
    (lambda s: setattr(s.estimate, "camera_distance", 1.2), "estimate", "within theta_z_bounds"),
    (lambda s: setattr(s.estimate, "link_lengths", [0.4, 0.7, 0.4]), "estimate", "within theta_z_bounds"),
    (lambda s: setattr(s.estimate, "theta_d", [0.0] * 9), "estimate.theta_d", "10"),
    (lambda s: setattr(s.estimate, "alpha_y", 0.0), "estimate.alpha_y", "> 0"),
    (lambda s: setattr(s.trajectory, "radius", -1.0), "trajectory.radius", ">= 0"),
    (lambda s: setattr(s.trajectory, "center", [250.0]), "trajectory.center", "2"),
    (lambda s: setattr(s.trajectory, "omega", math.nan), "trajectory.omega", "finite"),
    (lambda s: setattr(s, "robot", "UR5"), "robot", "Anthropomorphic3"),
    (lambda s: setattr(s, "gains", None), "gains", "Gains"),
    # what V (26) needs of plant and controller together
    (
        lambda s: setattr(s.estimate, "gravity_acceleration", 9.80665),
        "estimate.gravity_acceleration",
        "plant's",
    ),
    (lambda s: setattr(s.robot, "gravity_acceleration", 0.0), "estimate.gravity_acceleration", "plant's"),
    (lambda s: setattr(s.camera, "distance", 3.2), "theta_z_bounds", "contains the true theta_z"),
    (lambda s: setattr(s.robot, "link_lengths", [0.5, 0.5, 0.65]), "theta_z_bounds", "the true l3"),
    (
        lambda s: setattr(s.gains, "l_z", [[1e-2, 1e-4, 0.0], [1e-4, 1e-3, 0.0], [0.0, 0.0, 1e-3]]),
        "gains.l_z",
        "diagonal",
    ),  # fmt: skip
]


@pytest.mark.parametrize(("edit", "field", "expected"), CASES)
def test_bad_input_raises_config_error(edit, field, expected):
    with pytest.raises(avservo.ConfigError) as info:
        run_with(edit)
    e = info.value
    assert isinstance(e, ValueError)
    msg = str(e)
    assert field in msg, msg
    assert expected in msg, msg
    assert e.field is not None and e.field.startswith(field)


def test_step_cap_says_why():
    with pytest.raises(avservo.ConfigError, match="recorded steps"):
        run_with(lambda s: setattr(s, "duration", 1e4))


def test_rust_side_validation_reports_fields_too():
    """Values that only the Rust core checks still come back as ConfigError with a field."""
    with pytest.raises(avservo.ConfigError) as info:
        run_with(lambda s: setattr(s, "duration", 1e-4))  # shorter than one step
    assert info.value.field == "duration"


def test_simulate_rejects_non_scenarios():
    with pytest.raises(avservo.ConfigError, match="scenario"):
        avservo.simulate({"dt": 1e-3})


def test_robot_methods_check_shapes():
    r = avservo.Anthropomorphic3()
    with pytest.raises(avservo.ConfigError, match="q"):
        r.inertia([0.1, 0.2])
    with pytest.raises(avservo.ConfigError, match="qd"):
        r.coriolis([0.1, 0.2, 0.3], [1.0])
    with pytest.raises(avservo.ConfigError, match="robot.masses"):
        avservo.Anthropomorphic3(masses=[1.0]).inertia([0, 0, 0])


def test_controller_rejects_bad_measurements():
    ctl = avservo.AdaptiveController(avservo.paper_scenario())
    with pytest.raises(avservo.ConfigError, match="xdot"):
        ctl.step(0.0, [0.3, -0.6, 0.6], [0, 0, 0], [239.0, 250.0], [0.0], 1e-3)
    with pytest.raises(avservo.ConfigError, match="dt"):
        ctl.step(0.0, [0.3, -0.6, 0.6], [0, 0, 0], [239.0, 250.0], [0.0, 0.0], 0.0)
    # a measurement that makes Jhat singular is a divergence, not a crash
    with pytest.raises(avservo.DivergenceError, match="rank"):
        ctl.evaluate(0.0, [0.0, 0.0, 0.0], [0, 0, 0], [0.0, 0.0], [0.0, 0.0],
                     [0.0] * 10, [0.0] * 6, [1.5, 0.4, 0.4])  # fmt: skip


def test_a_known_point_offset_that_differs_is_named_as_the_quantity_to_declare():
    """A point at a frame's origin moved in the plant only: the offset is compared in its link's
    frame, so the message names the quantity to declare (``point0.z``) and that frame, and says
    that the group ``point_offsets`` covers only the components the nominal model gives a
    nonzero value (it is declared here)."""
    ur5 = avservo.SerialChain.from_urdf(avservo.data_path("ur5.urdf"))
    sc = avservo.scenario_for(ur5, ["tool0"], uncertain=["point_offsets"], duration=0.1)
    sc.points[0].offset = [0.0, 0.02, 0.0]  # tool0's y is the wrist link's z
    with pytest.raises(avservo.ConfigError) as err:
        avservo.simulate(sc)
    msg = str(err.value)
    assert err.value.field == "estimate"
    assert "got point0.z (points[0]'s offset along axis 2 of link 5's frame): plant -0.02" in msg
    assert "by name" in msg and "'point_offsets' covers only" in msg

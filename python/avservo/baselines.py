"""The controllers users compare the paper's against, for the sampled-data loop.

- :class:`IBVS`: classical image-based visual servoing as ViSP and Corke's toolbox do it, in the
  eye-to-hand form of ``v = -lambda L^+ e`` with the feed-forward of the desired image velocity:
  the feature point's velocity command ``rdot_cmd = (L(x)/z)^+ (xd_d - lambda (x - x_d))``,
  resolved into joint velocities with the nominal manipulator Jacobian (damped near
  singularities) and tracked by a joint-space inner loop: computed torque with the nominal model
  (``u = M_n (qdd_ff + K_d (qd_cmd - qd)) + C_n qd + g_n``, the feed-forward ``qdd_ff`` from the
  difference of successive ``qd_cmd``) or PD plus gravity (``u = K_d (qd_cmd - qd) + g_n``). The
  depth in the interaction matrix is the true one (``depth="true"``, an oracle), the nominal
  model's current estimate (``"estimate"``), the nominal depth at the initial configuration held
  fixed (``"fixed"``), or a given constant (``fixed_depth=...``).
- :class:`ComputedTorque`: image-space computed torque with the exact model (the plant's own
  robot and camera): the upper bound of what any controller can do on the scenario.

The paper's controller without adaptation ("no_adaptation") and with the depth held at its
initial estimate ("fixed_depth", the adaptive Jacobian tracker the paper extends) are variants
of the paper's controller: pass those names to :func:`avservo.simulate` or
:func:`avservo.compare`.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any

from . import _convert as cv
from ._strict import strict
from .camera import Camera
from .robot import Anthropomorphic3

__all__ = ["IBVS", "ComputedTorque", "BASELINE_NAMES", "baseline_by_name"]


@strict
@dataclass
class IBVS:
    """Classical IBVS with a joint-space inner loop (see the module docstring).

    ``nominal_robot`` / ``nominal_camera``: the model it uses (kinematics for the Jacobian and
    the nominal depth, dynamics for the inner loop). ``None`` takes the controller's knowledge
    of the scenario: the plant's robot with the estimated link lengths
    (``scenario.estimate.link_lengths``) and a camera with the estimated distance and scale
    factors, i.e. the same wrong kinematics the paper's controller starts from, and the true
    dynamic parameters. Gains: ``lam`` (1/s) on the image error; ``kd`` (1/s for the computed
    torque loop, N m s/rad for PD plus gravity); ``feedforward_cutoff_hz`` low-passes the
    acceleration feed-forward (``inf``: the raw difference; ``None``: no feed-forward).
    """

    depth: str = "true"
    lam: float = 10.0
    inner: str = "computed_torque"
    kd: Any = None
    feedforward_cutoff_hz: float | None = math.inf
    fixed_depth: float | None = None
    nominal_robot: Anthropomorphic3 | None = None
    nominal_camera: Camera | None = None
    name: str = "ibvs"

    def _to_core(self, scenario: Any) -> dict[str, Any]:
        depths = {"true": "true", "estimate": "nominal", "fixed": "fixed_initial"}
        if self.fixed_depth is not None:
            depth, fixed = "fixed", cv.scalar(self.fixed_depth, "baseline.fixed_depth", positive=True)
        elif isinstance(self.depth, str) and self.depth in depths:
            depth, fixed = depths[self.depth], 1.0
        else:
            expected = "'true', 'estimate' or 'fixed' (or give fixed_depth)"
            raise cv._fail("baseline.depth", expected, self.depth)
        if not isinstance(self.inner, str) or self.inner not in ("computed_torque", "pd_gravity"):
            raise cv._fail("baseline.inner", "'computed_torque' or 'pd_gravity'", self.inner)
        kd = self.kd if self.kd is not None else (50.0 if self.inner == "computed_torque" else 300.0)
        cut = self.feedforward_cutoff_hz
        if cut is not None:
            cut = cv.scalar(cut, "baseline.feedforward_cutoff_hz", positive=True, inf_ok=True)
        robot = self.nominal_robot
        if robot is None:
            robot = copy.deepcopy(scenario.robot)
            robot.link_lengths = cv.vector(scenario.estimate.link_lengths, 3, "estimate.link_lengths")
        elif not isinstance(robot, Anthropomorphic3):
            raise cv._fail("baseline.nominal_robot", "None or an avservo.Anthropomorphic3", robot)
        cam = self.nominal_camera
        if cam is None:
            e = scenario.estimate
            h = scenario.camera.height
            cam = Camera(distance=e.camera_distance, alpha_x=e.alpha_x, alpha_y=e.alpha_y, height=h)
        elif not isinstance(cam, Camera):
            raise cv._fail("baseline.nominal_camera", "None or an avservo.Camera", cam)
        return {
            "depth": depth,
            "fixed_depth": fixed,
            "lambda": cv.scalar(self.lam, "baseline.lam", positive=True),
            "inner": self.inner,
            "kd": cv.gain(kd, 3, "baseline.kd"),
            "feedforward_cutoff_hz": cut,
            "nominal_robot": robot._to_core("baseline.nominal_robot"),
            "nominal_camera": cam._to_core("baseline.nominal_camera"),
        }


@strict
@dataclass
class ComputedTorque:
    """Image-space computed torque with the exact model (the upper bound):
    ``xdd_cmd = xdd_d - kv (xdot - xd_d) - kp (x - x_d)``,
    ``qdd = J^+ (xdd_cmd - Jdot qd) - k_null (I - J^+ J) qd``, ``u = M qdd + C qd + g`` with the
    plant's own robot and camera. kp (1/s^2) and kv (1/s): scalars, diagonals or 2x2 SPD."""

    kp: Any = 100.0
    kv: Any = 20.0
    k_null: float = 10.0
    name: str = "computed_torque"

    def _to_core(self) -> dict[str, Any]:
        return {
            "kp": cv.gain(self.kp, 2, "baseline.kp"),
            "kv": cv.gain(self.kv, 2, "baseline.kv"),
            "k_null": cv.scalar(self.k_null, "baseline.k_null", nonneg=True),
        }


#: Baselines by name (their default settings).
BASELINE_NAMES = {
    "ibvs": lambda: IBVS(depth="true", name="ibvs"),
    "ibvs_estimated_depth": lambda: IBVS(depth="estimate", name="ibvs_estimated_depth"),
    "ibvs_fixed_depth": lambda: IBVS(depth="fixed", name="ibvs_fixed_depth"),
    "ibvs_pd_gravity": lambda: IBVS(depth="true", inner="pd_gravity", name="ibvs_pd_gravity"),
    "computed_torque": lambda: ComputedTorque(),
}


def baseline_by_name(name: str) -> IBVS | ComputedTorque | None:
    """The baseline with this name, or None."""
    f = BASELINE_NAMES.get(name)
    return f() if f else None

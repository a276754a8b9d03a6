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

Both run on the paper's scenario and on every chain :class:`avservo.Scenario` (any arm, m
feature points) with ``scenario.sampling`` set. On a chain, IBVS stacks the m points: ``J_img``
(2m x n) has block i ``L_i(x_i)/z_i J_p,i(q)`` (``L`` the point-velocity interaction matrix
of the pinhole camera, ``J_p,i`` the nominal point Jacobian) and
``qd_cmd = J_img^# (xd_d - lam (x - x_d))`` with a damped least-squares inverse; computed torque
uses the stacked image Jacobian and its rate of the plant's own chain, camera and points, with
``k_null`` damping the self-motion when 2m < n.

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

from .. import _convert as cv
from .. import ranges as rg
from .._strict import strict
from ..models.camera import Camera
from ..models.robot import Anthropomorphic3

__all__ = [
    "IBVS",
    "ComputedTorque",
    "ADAPTIVE_VARIANTS",
    "BASELINE_NAMES",
    "DEFAULT_CONTROLLERS",
    "baseline_by_name",
]

#: The paper's controller and its variants, by name: which adaptation laws are on.
ADAPTIVE_VARIANTS = {
    "paper": {"dynamics": True, "kinematics": True, "depth": True},
    "no_adaptation": {"dynamics": False, "kinematics": False, "depth": False},
    "fixed_depth": {"dynamics": True, "kinematics": True, "depth": False},
}

#: The controllers compared by default: the paper's, without adaptation, with the depth held
#: at its initial estimate, classical IBVS (true depth, computed-torque inner loop on the
#: nominal model) and computed torque with the exact model (the upper bound).
DEFAULT_CONTROLLERS = ("paper", "no_adaptation", "fixed_depth", "ibvs", "computed_torque")


@strict
@dataclass
class IBVS:
    """Classical IBVS with a joint-space inner loop (see the module docstring).

    ``nominal_robot`` / ``nominal_camera`` (/ ``nominal_points`` on a chain): the model it uses
    (kinematics for the Jacobian and the nominal depth, dynamics for the inner loop). ``None``
    takes the controller's knowledge of the scenario, the same wrong kinematics the paper's
    controller starts from. On the paper's scenario: the plant's robot with the estimated link
    lengths (``scenario.estimate.link_lengths``) and a camera with the estimated distance and
    scale factors, with the true dynamic parameters. On a chain :class:`avservo.Scenario`: the
    estimate side (``scenario.estimate``: its chain, camera and points with
    ``estimate.initial`` applied); give an :class:`avservo.SerialChain`, an
    :class:`avservo.PinholeCamera` or a list of :class:`avservo.FeaturePoint` to replace a part.

    Gains: ``lam`` (1/s) on the image error (on a chain: a number or one per image coordinate,
    2m); ``kd`` (1/s for the computed torque loop, N m s/rad for PD plus gravity; a number, n
    diagonal entries or an n x n matrix). Its default is 50 for computed torque, and for PD plus
    gravity 300 on the paper's arm, ``50 diag(M_n(q0))`` on a chain (a 50 1/s velocity loop on
    every joint, whatever its inertia). ``feedforward_cutoff_hz`` low-passes the acceleration
    feed-forward (``inf``: the raw difference; ``None``: no feed-forward). ``fixed_depth``: a
    constant depth (m; on a chain one number for every point, or m).
    """

    depth: str = "true"
    lam: float = 10.0
    inner: str = "computed_torque"
    kd: Any = None
    feedforward_cutoff_hz: float | None = math.inf
    fixed_depth: float | None = None
    nominal_robot: Any = None
    nominal_camera: Any = None
    name: str = "ibvs"
    nominal_points: Any = None

    def _depth_kind(self) -> str:
        depths = {"true": "true", "estimate": "nominal", "fixed": "fixed_initial"}
        if not (isinstance(self.depth, str) and self.depth in depths):
            expected = "'true', 'estimate' or 'fixed' (or give fixed_depth)"
            raise cv._fail("baseline.depth", expected, self.depth)
        if self.fixed_depth is not None:
            if self.depth == "estimate":  # the constant would win: refuse the setting it hides
                raise cv._fail(
                    "baseline.depth",
                    "'true' (the default) or 'fixed' with fixed_depth",
                    self.depth,
                    "fixed_depth sets a constant depth, so 'estimate' would have no effect",
                )
            return "fixed"
        return depths[self.depth]

    def _cutoff(self) -> float | None:
        if not isinstance(self.inner, str) or self.inner not in ("computed_torque", "pd_gravity"):
            raise cv._fail("baseline.inner", "'computed_torque' or 'pd_gravity'", self.inner)
        cut = self.feedforward_cutoff_hz
        if cut is not None:
            cut = cv.scalar(
                cut, "baseline.feedforward_cutoff_hz", positive=True, inf_ok=True, within=rg.CUTOFF
            )
        return None if cut is None else float(cut)

    def _to_core(self, scenario: Any) -> dict[str, Any]:
        depth = self._depth_kind()
        fixed = 1.0
        if depth == "fixed":
            fixed = cv.scalar(self.fixed_depth, "baseline.fixed_depth", positive=True, within=rg.LENGTH)
        cut = self._cutoff()
        kd = self.kd if self.kd is not None else (50.0 if self.inner == "computed_torque" else 300.0)
        if self.nominal_robot is not None and not isinstance(self.nominal_robot, Anthropomorphic3):
            raise cv._fail(
                "baseline.nominal_robot", "None or an avservo.Anthropomorphic3", self.nominal_robot
            )
        if self.nominal_camera is not None and not isinstance(self.nominal_camera, Camera):
            raise cv._fail("baseline.nominal_camera", "None or an avservo.Camera", self.nominal_camera)
        if self.nominal_points is not None:
            raise cv._fail(
                "baseline.nominal_points", "None on the paper's scenario (one point)", self.nominal_points
            )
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
            "lambda": cv.scalar(self.lam, "baseline.lam", positive=True, within=rg.GAIN),
            "inner": self.inner,
            "kd": cv.gain(kd, 3, "baseline.kd"),
            "feedforward_cutoff_hz": cut,
            "nominal_robot": robot._to_core("baseline.nominal_robot"),
            "nominal_camera": cam._to_core("baseline.nominal_camera"),
        }

    def _to_core_chain(self, scenario: Any) -> dict[str, Any]:
        """The settings for a chain scenario of n joints and m points (``chain_simulate_ibvs``)."""
        from ..models.pinhole import PinholeCamera, _points_to_core
        from .chain_estimate import _chain_to_core

        n, m = scenario.dof, len(scenario.points)
        depth = self._depth_kind()
        fixed: Any = 1.0
        if depth == "fixed":
            f = self.fixed_depth
            if isinstance(f, (int, float)) and not isinstance(f, bool):
                fixed = cv.scalar(f, "baseline.fixed_depth", positive=True, within=rg.LENGTH)
            else:
                fixed = cv.vector(f, m, "baseline.fixed_depth", positive=True, within=rg.LENGTH)
        cut = self._cutoff()
        lam = self.lam
        if isinstance(lam, (int, float)) and not isinstance(lam, bool):
            lam = cv.scalar(lam, "baseline.lam", positive=True, within=rg.GAIN)
        else:
            lam = cv.vector(lam, 2 * m, "baseline.lam", positive=True, within=rg.GAIN)
        robot = self.nominal_robot
        if robot is not None:
            robot = _chain_to_core(robot, "baseline.nominal_robot")
        cam = self.nominal_camera
        if cam is not None:
            if not isinstance(cam, PinholeCamera):
                raise cv._fail("baseline.nominal_camera", "None or an avservo.PinholeCamera", cam)
            cam = cam.to_core("baseline.nominal_camera")
        pts = self.nominal_points
        if pts is not None:
            chain = self.nominal_robot if self.nominal_robot is not None else scenario.robot
            pts = _points_to_core(pts, chain, "baseline.nominal_points")
        return {
            "depth": depth,
            "fixed_depth": fixed,
            "lambda": lam,
            "inner": self.inner,
            "kd": None if self.kd is None else cv.gain(self.kd, n, "baseline.kd"),
            "feedforward_cutoff_hz": cut,
            "nominal_robot": robot,
            "nominal_camera": cam,
            "nominal_points": pts,
        }


@strict
@dataclass
class ComputedTorque:
    """Image-space computed torque with the exact model (the upper bound):
    ``xdd_cmd = xdd_d - kv (xdot - xd_d) - kp (x - x_d)``,
    ``qdd = J^+ (xdd_cmd - Jdot qd) - k_null (I - J^+ J) qd``, ``u = M qdd + C qd + g`` with the
    plant's own robot and camera (on a chain also its points and viscous friction, ``+ F qd``).
    kp (1/s^2) and kv (1/s): scalars, diagonals or SPD matrices of the 2m image coordinates
    (2 x 2 on the paper's scenario)."""

    kp: Any = 100.0
    kv: Any = 20.0
    k_null: float = 10.0
    name: str = "computed_torque"

    def _to_core(self) -> dict[str, Any]:
        return {
            "kp": cv.gain(self.kp, 2, "baseline.kp"),
            "kv": cv.gain(self.kv, 2, "baseline.kv"),
            "k_null": _k_null(self.k_null),
        }

    def _to_core_chain(self, scenario: Any) -> dict[str, Any]:
        """The settings for a chain scenario of m points (``chain_simulate_computed_torque``)."""
        r = 2 * len(scenario.points)
        return {
            "kp": cv.gain(self.kp, r, "baseline.kp"),
            "kv": cv.gain(self.kv, r, "baseline.kv"),
            "k_null": _k_null(self.k_null),
        }


def _k_null(v: Any) -> float:
    k = cv.scalar(v, "baseline.k_null", nonneg=True)
    if k != 0 and not rg.GAIN.contains(k):
        raise cv._fail("baseline.k_null", f"a number >= 0: 0 or {rg.GAIN.text()}", v)
    return k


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

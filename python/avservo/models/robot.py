"""The paper's 3-DOF anthropomorphic arm (Fig. 1) as an editable model with a Rust core."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _convert as cv
from .. import _core
from .. import ranges as rg
from .._strict import strict

__all__ = ["Anthropomorphic3", "THETA_D_NAMES"]

#: Names of the 10 dynamic base parameters theta_d, in order.
THETA_D_NAMES = [
    "I1 + arm1",
    "I_a2",
    "I_a3",
    "I_t2 + m2 c2^2 + m3 l2^2",
    "I_t3 + m3 c3^2",
    "m3 l2 c3",
    "m2 c2 + m3 l2",
    "m3 c3",
    "arm2",
    "arm3",
]

_ROD_IT = 10.0 * 0.5**2 / 12.0


@strict
@dataclass
class Anthropomorphic3:
    """3-DOF anthropomorphic arm: joint 1 about the vertical base axis, joints 2 and 3 about
    horizontal axes (q2 = elevation of the upper arm, q3 = elbow angle relative to it); the
    feature point is the tip of link 3:
    ``r = [c1 (l2 c2 + l3 c23), s1 (l2 c2 + l3 c23), l1 + l2 s2 + l3 s23]``.

    Defaults are the paper scenario's (uniform 10 kg rods of 0.5 m with the centre of mass at
    0.25 m, 5 kg m^2 armature per joint). Units: m, kg, kg m^2, m/s^2.
    """

    link_lengths: list[float] = field(default_factory=lambda: [0.5, 0.5, 0.5])
    #: Inertia of link 1 about the vertical axis.
    link1_inertia: float = 0.5
    #: Masses of links 2 and 3.
    masses: list[float] = field(default_factory=lambda: [10.0, 10.0])
    #: Centre-of-mass distances of links 2 and 3 from their proximal joints.
    com: list[float] = field(default_factory=lambda: [0.25, 0.25])
    #: Inertias about the centre of mass, normal to the link (I_t), links 2 and 3.
    inertia_transverse: list[float] = field(default_factory=lambda: [_ROD_IT, _ROD_IT])
    #: Inertias about the link axis (I_a), links 2 and 3.
    inertia_axial: list[float] = field(default_factory=lambda: [0.01, 0.01])
    #: Reflected rotor inertia of each joint (added to M's diagonal).
    armature: list[float] = field(default_factory=lambda: [5.0, 5.0, 5.0])
    #: Gravity acceleration along -z of the base.
    gravity_acceleration: float = 9.81

    def _to_core(self, prefix: str = "robot") -> dict[str, Any]:
        return {
            "link_lengths": cv.vector(
                self.link_lengths, 3, f"{prefix}.link_lengths", nonneg=True, within=rg.LENGTH
            ),
            "link1_inertia": cv.scalar(
                self.link1_inertia, f"{prefix}.link1_inertia", nonneg=True, within=rg.INERTIA
            ),
            "masses": cv.vector(self.masses, 2, f"{prefix}.masses", nonneg=True, within=rg.MASS),
            "com": cv.vector(self.com, 2, f"{prefix}.com", nonneg=True, within=rg.LENGTH),
            "inertia_transverse": cv.vector(
                self.inertia_transverse, 2, f"{prefix}.inertia_transverse", nonneg=True, within=rg.INERTIA
            ),
            "inertia_axial": cv.vector(
                self.inertia_axial, 2, f"{prefix}.inertia_axial", nonneg=True, within=rg.INERTIA
            ),
            "armature": cv.vector(self.armature, 3, f"{prefix}.armature", nonneg=True, within=rg.ARMATURE),
            "gravity_acceleration": cv.scalar(
                self.gravity_acceleration, f"{prefix}.gravity_acceleration", within=rg.GRAVITY
            ),
        }

    def _eval(self, what: str, q: ArrayLike | None = None, qd: ArrayLike | None = None) -> Any:
        qv = cv.vector(q, 3, "q") if q is not None else None
        qdv = cv.vector(qd, 3, "qd") if qd is not None else None
        return _core.arm3_model(self._to_core(), what, qv, qdv)

    def forward_kinematics(self, q: ArrayLike) -> NDArray[np.float64]:
        """Feature point r = h(q) in the base frame (m), eq. (2)."""
        return self._eval("forward_kinematics", q)

    def jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """Manipulator Jacobian J_m(q) (3x3) of the feature point, eq. (3)."""
        return self._eval("jacobian", q)

    def inertia(self, q: ArrayLike) -> NDArray[np.float64]:
        """Inertia matrix M(q) (3x3), armature included."""
        return self._eval("inertia", q)

    def coriolis(self, q: ArrayLike, qd: ArrayLike) -> NDArray[np.float64]:
        """Christoffel Coriolis matrix C(q, qd) (3x3); Mdot - 2C is skew-symmetric."""
        return self._eval("coriolis", q, qd)

    def gravity(self, q: ArrayLike) -> NDArray[np.float64]:
        """Gravity torques g(q) (N m)."""
        return self._eval("gravity", q)

    def dynamics_regressor(
        self, q: ArrayLike, qd: ArrayLike, qd_r: ArrayLike, qdd_r: ArrayLike
    ) -> NDArray[np.float64]:
        """Slotine–Li regressor Y_d(q, qd, qd_r, qdd_r) (3x10) with
        ``Y_d theta_d = M(q) qdd_r + C(q, qd) qd_r + g(q)`` (Property 3, eq. (19))."""
        g = cv.scalar(self.gravity_acceleration, "robot.gravity_acceleration")
        return _core.arm3_dynamics_regressor(
            cv.vector(q, 3, "q"),
            cv.vector(qd, 3, "qd"),
            cv.vector(qd_r, 3, "qd_r"),
            cv.vector(qdd_r, 3, "qdd_r"),
            g,
        )

    def base_parameters(self) -> NDArray[np.float64]:
        """The true dynamic base parameters theta_d (10,), in the order of THETA_D_NAMES."""
        return self._eval("base_parameters")

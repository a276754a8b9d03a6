"""Scenario configuration: plain dataclasses that users read, print, copy and edit.

``paper_scenario()`` returns the paper's Section V simulation exactly as fixed by its spec,
``docs/paper-scenario.md``. Everything is validated in one place, when a run starts
(:meth:`Scenario._to_core`), and bad values raise :class:`avservo.ConfigError` naming the field.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _convert as cv
from ._strict import strict, uncopyable
from .camera import Camera
from .robot import Anthropomorphic3
from .sampling import Sampling

__all__ = ["Circle", "Estimate", "Gains", "Scenario", "paper_scenario"]


@strict
@dataclass
class Circle:
    """Desired image path ``x_d(t) = center + radius [sin(omega t + phase), cos(omega t + phase)]``
    (px; omega in rad/s)."""

    center: list[float] = field(default_factory=lambda: [250.0, 250.0])
    radius: float = 30.0
    omega: float = 1.0
    phase: float = math.pi / 2

    def __call__(self, t: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """x_d, its velocity and its acceleration at the times t (arrays of shape (len(t), 2))."""
        expected = "a time or a vector of finite times (s)"
        t = np.atleast_1d(cv.real(t, "t", expected))
        if t.ndim != 1 or not np.isfinite(t).all():
            raise cv._fail("t", expected, f"shape {t.shape}" if t.ndim != 1 else "a time that is not finite")
        p = self._to_core()
        c = np.asarray(p["center"])
        r, w = p["radius"], p["omega"]
        a = w * t + p["phase"]
        s, co = np.sin(a), np.cos(a)
        x = c + r * np.stack([s, co], axis=1)
        xd = r * w * np.stack([co, -s], axis=1)
        xdd = -r * w * w * np.stack([s, co], axis=1)
        return x, xd, xdd

    def _to_core(self, prefix: str = "trajectory") -> dict[str, Any]:
        return {
            "center": cv.vector(self.center, 2, f"{prefix}.center"),
            "radius": cv.scalar(self.radius, f"{prefix}.radius", nonneg=True),
            "omega": cv.scalar(self.omega, f"{prefix}.omega"),
            "phase": cv.scalar(self.phase, f"{prefix}.phase"),
        }


@strict
@dataclass
class Estimate:
    """The controller's initial estimates.

    theta_k_hat(0) = [alpha_x l2, alpha_x l3, alpha_y l2, alpha_y l3, l2, l3] and
    theta_z_hat(0) = [camera_distance, l2, l3] are formed from these (l = link_lengths; l1 does
    not enter the image of this arm and camera, it is kept for completeness).
    ``gravity_acceleration`` is the gravity the controller's dynamic regressor assumes: a known
    constant on the controller's side, so the controller never reads the plant's.
    """

    link_lengths: list[float] = field(default_factory=lambda: [0.4, 0.4, 0.4])
    camera_distance: float = 1.5
    alpha_x: float = 800.0
    alpha_y: float = 800.0
    theta_d: list[float] = field(default_factory=lambda: [0.0] * 10)
    gravity_acceleration: float = 9.81

    def theta_k(self) -> NDArray[np.float64]:
        """theta_k_hat(0) of eq. (7)."""
        _, l2, l3 = cv.vector(self.link_lengths, 3, "estimate.link_lengths", positive=True)
        ax = cv.scalar(self.alpha_x, "estimate.alpha_x", positive=True)
        ay = cv.scalar(self.alpha_y, "estimate.alpha_y", positive=True)
        return np.array([ax * l2, ax * l3, ay * l2, ay * l3, l2, l3])

    def theta_z(self) -> NDArray[np.float64]:
        """theta_z_hat(0) of eq. (6)."""
        _, l2, l3 = cv.vector(self.link_lengths, 3, "estimate.link_lengths", positive=True)
        d = cv.scalar(self.camera_distance, "estimate.camera_distance", positive=True)
        return np.array([d, l2, l3])


@strict
@dataclass
class Gains:
    """Control and adaptation gains. Each of kp, kv (2x2), l_d (10x10), l_k (6x6), l_z (3x3) is
    a scalar (times the identity), a vector of diagonal entries, or a full symmetric positive
    definite matrix; alpha > 0.

    Defaults: the paper's Kp = 0.3 I, Kv = 0.03 I, alpha = 0.1, L_d = 10 I, and the spec's scaled
    L_k = diag(10, 10, 10, 10, 1e-5, 1e-5), L_z = diag(1e-2, 1e-3, 1e-3): the paper's literal
    L_k = L_z = 10 I diverges (see docs/deviations.md).
    """

    kp: Any = 0.3
    kv: Any = 0.03
    alpha: float = 0.1
    l_d: Any = 10.0
    l_k: Any = field(default_factory=lambda: [10.0, 10.0, 10.0, 10.0, 1e-5, 1e-5])
    l_z: Any = field(default_factory=lambda: [1e-2, 1e-3, 1e-3])
    #: Optional joint-space damping: the control law gets ``-K_s s`` (s of (15)), which adds
    #: ``-s' K_s s`` to the Lyapunov derivative (31), so the proof still holds. 0 (the default,
    #: the paper's law) or a scalar / diagonal / SPD 3x3 matrix (N m s/rad). It damps the arm
    #: with the encoders' velocity, which a slow camera cannot do through K_v.
    k_s: Any = 0.0

    def _to_core(self, prefix: str = "gains") -> dict[str, Any]:
        return {
            "k_s": cv.gain(self.k_s, 3, f"{prefix}.k_s", zero_ok=True),
            "kp": cv.gain(self.kp, 2, f"{prefix}.kp"),
            "kv": cv.gain(self.kv, 2, f"{prefix}.kv"),
            "alpha": cv.scalar(self.alpha, f"{prefix}.alpha", positive=True),
            "l_d": cv.gain(self.l_d, 10, f"{prefix}.l_d"),
            "l_k": cv.gain(self.l_k, 6, f"{prefix}.l_k"),
            "l_z": cv.gain(self.l_z, 3, f"{prefix}.l_z"),
        }


#: What a field that cannot be copied (a generator, an open file, ...) should be instead.
_COPYABLE = "a value that can be copied (a number, a list, an array or an avservo object)"


def _default_bounds() -> tuple[list[float], list[float]]:
    return ([1.3, 0.25, 0.25], [3.0, 0.6, 0.6])


@strict
@dataclass
class Scenario:
    """A complete run: the true plant (robot, camera), the controller (estimate, gains,
    theta_z_bounds, trajectory), the initial state and the integration (dt, duration).

    ``theta_z_bounds`` is the pair (min, max) of the projection (24). It must keep the estimated
    depth positive over the whole workspace; the check is the interval bound
    ``d_min - max|l2| - max|l3| > 0`` (Y_z(q) = [1, -c1 c2, -c1 c23] has entries in [-1, 1]).
    The run integrates with RK4 at step ``dt`` (s) and records every step up to ``duration`` (s).
    """

    robot: Anthropomorphic3 = field(default_factory=Anthropomorphic3)
    camera: Camera = field(default_factory=Camera)
    estimate: Estimate = field(default_factory=Estimate)
    gains: Gains = field(default_factory=Gains)
    theta_z_bounds: tuple[list[float], list[float]] = field(default_factory=_default_bounds)
    trajectory: Circle = field(default_factory=Circle)
    q0: list[float] = field(default_factory=lambda: [0.3, -0.6, 0.6])
    qd0: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    dt: float = 1e-3
    duration: float = 20.0
    #: None: the continuous-time loop (RK4 at dt, the controller at every stage). An
    #: avservo.Sampling: the sampled-data loop with its sensors and actuators (dt is then unused).
    sampling: Sampling | None = None

    def copy(self) -> Scenario:
        """A deep copy (edit it without touching this one)."""
        try:
            return copy.deepcopy(self)
        except Exception:  # e.g. a generator in a field: name the field
            self._to_core()
            if isinstance(self.sampling, Sampling):
                self.sampling._to_core()
            found = uncopyable(self)
            if found is None:
                raise
            raise cv._fail(found[0], _COPYABLE, found[1]) from None

    def truth(self) -> dict[str, NDArray[np.float64]]:
        """The true parameters the estimates refer to: theta_d, theta_k, theta_z."""
        _, l2, l3 = cv.vector(self.robot.link_lengths, 3, "robot.link_lengths", nonneg=True)
        c = self.camera._to_core()
        ax, ay = c["alpha_x"], c["alpha_y"]
        return {
            "theta_d": self.robot.base_parameters(),
            "theta_k": np.array([ax * l2, ax * l3, ay * l2, ay * l3, l2, l3]),
            "theta_z": np.array([c["distance"], l2, l3]),
        }

    def _controller_core(self) -> dict[str, Any]:
        b = self.theta_z_bounds
        pair = isinstance(b, (tuple, list)) or isinstance(b, np.ndarray) and b.ndim >= 1
        if not pair or len(b) != 2:
            raise cv._fail("theta_z_bounds", "a pair (min vector, max vector) of 3 numbers each", b)
        lo, hi = b
        e = self.estimate
        return {
            "gains": self.gains._to_core(),
            "theta_z_min": cv.vector(lo, 3, "theta_z_bounds[0] (min)"),
            "theta_z_max": cv.vector(hi, 3, "theta_z_bounds[1] (max)"),
            "trajectory": self.trajectory._to_core(),
            "gravity_acceleration": cv.scalar(e.gravity_acceleration, "estimate.gravity_acceleration"),
            "theta_d": cv.vector(e.theta_d, 10, "estimate.theta_d"),
            "theta_k": e.theta_k().tolist(),
            "theta_z": e.theta_z().tolist(),
        }

    def _to_core(self) -> dict[str, Any]:
        """The validated plain-dict form handed to the Rust core."""
        for name, cls in (
            ("robot", Anthropomorphic3),
            ("camera", Camera),
            ("estimate", Estimate),
            ("gains", Gains),
            ("trajectory", Circle),
        ):
            v = getattr(self, name)
            if not isinstance(v, cls):
                raise cv._fail(name, f"an avservo.{cls.__name__}", v)
        return {
            "robot": self.robot._to_core(),
            "camera": self.camera._to_core(),
            "controller": self._controller_core(),
            "q0": cv.vector(self.q0, 3, "q0"),
            "qd0": cv.vector(self.qd0, 3, "qd0"),
            "dt": cv.scalar(self.dt, "dt", positive=True),
            "duration": cv.scalar(self.duration, "duration", positive=True),
        }


def paper_scenario() -> Scenario:
    """A fresh copy of the paper's Section V scenario (its spec: ``docs/paper-scenario.md``)."""
    return Scenario()

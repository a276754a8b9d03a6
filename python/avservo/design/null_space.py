"""The null-space objective of a chain scenario, designed for its loop: :func:`design_redundancy`.

psi of (36) enters qd_r only through ``N = I - Jhat^+ Jhat``, the projection onto the null
space of the *estimated* image Jacobian. The null-space motion ``nu = N psi`` is invisible to
the controller's picture of the camera, not to the camera: the true image velocity it causes,
``Z^-1 J nu`` (the *leak*), is zero only where the controller's estimates are exact. The leak is
a velocity disturbance of the image loop, which its feedback corrects at the rate ``alpha``
(the image error obeys ``dxd + alpha dx = leak`` where the joints follow qd_r), so it leaves
an image error of about ``|leak| / alpha``.

The design bounds that error. It measures the leak's gain ``g`` (px/rad: px/s of image
velocity per rad/s of null-space speed) over plants whose uncertain quantities are off the
controller's belief by the estimates' stated relative error :data:`avservo.design.ENERGY_ERROR`,
and limits the null-space speed to ``max_speed = NULL_LEAK_PX alpha / g``, so that the leak's
image error stays below :data:`NULL_LEAK_PX`. The objective's ``gain`` is chosen for its rate:
the slope of ``N psi`` along the null space at q0 is :data:`NULL_RATE` ``alpha``, so the
secondary objective converges five times slower than the image error.

V (46) does not see psi ((47)-(49) use only ``Jhat qd_r = Z_hat xdot_r``, which holds for any
psi): the limit and the gain change how fast the objective acts and how much the image sees
of it, never the stability argument.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _convert as cv
from .._errors import ConfigError
from .adaptation import ENERGY_ERROR
from .messages import _recorded, add_note, blowup_onset
from .picture import _quantity_value, believed_model, image_jacobian

__all__ = ["design_redundancy", "leak_gain", "NULL_LEAK_PX", "NULL_RATE", "LEAK_SAMPLES"]

#: The image error (px) the null-space motion may cause through the estimates' error: the
#: null-space speed is limited to ``NULL_LEAK_PX alpha / g`` (g of :func:`leak_gain`).
NULL_LEAK_PX = 0.1
#: The rate of the secondary objective in the null space as a share of alpha.
NULL_RATE = 0.2
#: How many plants around the controller's belief :func:`leak_gain` measures the leak on.
LEAK_SAMPLES = 16
#: A leak below this share of the largest singular value of the image Jacobian is rounding.
ROUNDING = 1e-9
#: A slope of N psi (1/s per unit gain) below NO_SLOPE eps |qd_r| / step is rounding: the
#: objective cannot act there.
NO_SLOPE = 1e3
#: The joint step (rad) of the finite differences of N psi along the null space.
_STEP = 1e-5


def _chain_scenario(scenario: Any) -> Any:
    from ..config.scenario import Scenario

    if not isinstance(scenario, Scenario) or not scenario.is_chain:
        raise cv._fail(
            "scenario", "a chain avservo.Scenario (the paper's arm has no null space: psi = 0)", scenario
        )
    return scenario


def _null_basis(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """An orthonormal basis (n x (n - 2m)) of the null space of the full-row-rank ``p``."""
    return np.linalg.svd(p)[2][p.shape[0] :].T


def leak_gain(scenario: Any, q: Any = None) -> float:
    """The leak's gain g (px/rad) of a chain ``scenario`` at the posture ``q`` (default q0): the
    largest ``|Z^-1 J N u|`` over unit null-space directions ``u`` of the controller's Jhat at its
    initial estimates, over :data:`LEAK_SAMPLES` plants whose uncertain quantities (``uncertain``)
    are each off the controller's belief by :data:`avservo.design.ENERGY_ERROR` in a random
    direction (seeded, the same every call): a length, scale factor or principal point v at
    ``v (1 +- e)``, a camera position coordinate by ``+- e D / sqrt(3)``, D the camera's distance
    from the points. Zero when nothing is uncertain or the null space does not depend on what is
    (three points on one link see its whole pose: their null space is the arm's self-motion, the
    same for every camera and offset)."""
    sc = _chain_scenario(scenario)
    robot, cam, pts = believed_model(sc)
    n = robot.dof
    q = np.asarray(cv.vector(sc.q0 if q is None else q, n, "q"))
    jac = image_jacobian(robot, cam, pts, q)
    null = _null_basis(jac)
    names = list(sc.info()["quantity_names"])
    if not names or not null.shape[1]:
        return 0.0
    values = {name: _quantity_value(robot, cam, pts, name) for name in names}
    centre = np.mean([robot.point(q, p.link, p.offset) for p in pts], axis=0)
    dist = float(np.linalg.norm(np.asarray(cam.position, dtype=float) - centre))
    rng = np.random.default_rng(0)
    trial = sc.copy()
    worst = 0.0
    for _ in range(LEAK_SAMPLES):
        signs = rng.choice([-1.0, 1.0], size=len(names))
        initial = {}
        for name, sgn in zip(names, signs, strict=True):
            v = values[name]
            camera_axis = name.startswith("camera.") and not name.startswith("camera.R")
            initial[name] = (
                v + sgn * ENERGY_ERROR * dist / math.sqrt(3.0)
                if camera_axis
                else v * (1 + sgn * ENERGY_ERROR)
            )
        trial.estimate = dataclasses.replace(sc.estimate, initial={**dict(sc.estimate.initial), **initial})
        plant = believed_model(trial)
        worst = max(worst, float(np.linalg.norm(image_jacobian(*plant, q) @ null, 2)))
    # rounding: a null space that does not depend on the uncertain quantities leaks ~1e-13 |P|
    return worst if worst > ROUNDING * float(np.linalg.norm(jac, 2)) else 0.0


def _null_motion(
    ctl: Any, free: Any, q: NDArray[np.float64], image: Any, est: list[Any]
) -> NDArray[np.float64]:
    """``N psi`` at q (at rest, t = 0, the initial estimates): qd_r with the objective minus
    qd_r without (the same Jhat^+ Z_hat xdot_r in both)."""
    x = image(q)
    zero = np.zeros(len(q))
    xd = np.zeros(len(x))
    return np.asarray(ctl.evaluate(0.0, q, zero, x, xd, *est).qd_r) - np.asarray(
        free.evaluate(0.0, q, zero, x, xd, *est).qd_r
    )


def design_redundancy(scenario: Any, objective: Any = None) -> Any:
    """A copy of ``objective`` (default ``scenario.redundancy``, an :class:`avservo.Redundancy`)
    with its ``gain`` and ``max_speed`` designed for the chain ``scenario`` (its gains, q0 and
    uncertain quantities; the plant is never read):

    - ``max_speed = NULL_LEAK_PX alpha / g`` (rad/s), g the leak's gain of :func:`leak_gain`:
      the image error the null-space motion causes through the estimates' error stays below
      :data:`NULL_LEAK_PX` (0.1 px) at the design's alpha; None (no limit) when g = 0;
    - ``gain`` (not for a callback, whose psi is the user's): the slope of ``N psi`` along the
      null space at q0 (the largest singular value of ``N0' d(N psi)/dq N0``, N0 a basis of
      the null space of the controller's Jhat, by central differences) is :data:`NULL_RATE`
      alpha (1/s). For the rest posture that is ``gain = NULL_RATE alpha``; for the joint
      limits, whose psi has the slope ``gain / (n range_i^2)`` on joint i, a gain of the order of
      ``NULL_RATE alpha n range^2``.

    An objective whose psi has no slope in the null space at q0 (joint limits when the null
    space moves no joint with finite limits) is a :class:`avservo.ConfigError` naming
    ``redundancy``. With 2m = n there is no null space (psi cancels from qd_r) and the objective
    comes back unchanged.

        >>> sc.redundancy = avservo.design_redundancy(sc, avservo.Redundancy.joint_limits())  # doctest: +SKIP
    """
    from ..config.redundancy import Redundancy
    from ..control.controller import AdaptiveController

    sc = _chain_scenario(scenario)
    red = sc.redundancy if objective is None else objective
    if not isinstance(red, Redundancy):
        raise cv._fail("objective", "an avservo.Redundancy", red)
    robot, cam, pts = believed_model(sc)
    if red.kind == "none" or 2 * len(pts) == robot.dof:
        return dataclasses.replace(red)
    alpha = cv.scalar(sc.gains.alpha, "gains.alpha", positive=True)
    g = leak_gain(sc)
    speed = NULL_LEAK_PX * alpha / g if g > 0 else None
    if red.kind == "callback":
        return dataclasses.replace(red, max_speed=speed)
    q0 = np.asarray(cv.vector(sc.q0, robot.dof, "q0"))
    null = _null_basis(image_jacobian(robot, cam, pts, q0))

    def image(q: NDArray[np.float64]) -> Any:
        return cam.project(np.array([robot.point(q, p.link, p.offset) for p in pts])).reshape(-1)

    unit, free = sc.copy(), sc.copy()
    unit.redundancy = dataclasses.replace(red, gain=1.0, max_speed=None)
    free.redundancy = Redundancy()
    ctl, ctl_free = AdaptiveController(unit), AdaptiveController(free)
    est = [ctl._inner.estimates()[k] for k in ("theta_d", "theta_k", "theta_z")]
    slope = np.column_stack(
        [
            null.T
            @ (
                _null_motion(ctl, ctl_free, q0 + _STEP * u, image, est)
                - _null_motion(ctl, ctl_free, q0 - _STEP * u, image, est)
            )
            / (2 * _STEP)
            for u in null.T
        ]
    )
    kappa = float(np.linalg.norm(slope, 2))
    x0 = image(q0)
    scale = float(np.abs(ctl_free.evaluate(0.0, q0, 0 * q0, x0, 0 * x0, *est).qd_r).max())
    if not kappa > NO_SLOPE * np.finfo(float).eps * scale / _STEP:
        raise ConfigError(
            f"invalid redundancy: its psi ({red.kind}) has no slope in the null space of Jhat at q0 "
            f"({kappa:.2e} 1/s per unit gain), so no gain gives it a rate; choose another objective",
            "redundancy",
            "an objective whose psi moves the null space at q0",
        )
    return dataclasses.replace(red, gain=NULL_RATE * alpha / kappa, max_speed=speed)


#: A divergence is put down to a singular posture when the smallest singular value of the
#: controller's image Jacobian has fallen below this share of its value at q0, at one of the
#: SINGULAR_SAMPLES recorded postures up to the blow-up's onset (:func:`blowup_onset`).
SINGULAR_SHARE = 0.5
SINGULAR_SAMPLES = 500


def explain_singular(error: Any, scenario: Any) -> None:
    """Adds, in place, to a :class:`avservo.DivergenceError` of a chain run (its message and
    ``cause``) what a lost rank of Jhat Jhat' looks like before it is lost: when the smallest
    singular value of the controller's image Jacobian (its model at its initial estimates, along
    the recorded joint angles of ``error.partial``, up to the onset of the blow-up) has fallen
    below :data:`SINGULAR_SHARE` of its value at q0, the arm was approaching a singular
    posture, and the step that failed (often a z_hat far out of range inside an RK4 stage,
    where qd_r is already huge) is its symptom.
    With a null-space objective it names the objective and how far it moved the joints."""

    rec = _recorded(error)
    if rec is None or not getattr(scenario, "is_chain", False):
        return
    t, q, qd = rec
    robot, cam, pts = believed_model(scenario)

    def smallest(qq: NDArray[np.float64]) -> float:
        try:
            return float(np.linalg.svd(image_jacobian(robot, cam, pts, qq), compute_uv=False)[-1])
        except ConfigError:  # a point behind the believed camera: no conditioning to report
            return math.nan

    # the postures up to the blow-up's onset: those after it are the blow-up's, not the arm's
    k = blowup_onset(qd)
    s0 = smallest(q[0])
    first = max(1, k - SINGULAR_SAMPLES)
    ss = np.array([smallest(qq) for qq in q[first : k + 1]])
    if not (s0 > 0 and np.nanmin(ss, initial=math.inf) < SINGULAR_SHARE * s0):
        return
    i = first + int(np.nanargmin(ss))
    note = (
        f"likely cause: the arm was approaching a singular posture, where Jhat Jhat' loses rank: the "
        f"smallest singular value of the controller's image Jacobian fell from {s0:.3g} px/rad at q0 "
        f"to {ss[i - first]:.3g} px/rad at t = {t[i]:.4g} s"
    )
    red = scenario.redundancy
    if red is not None and red.kind != "none" and 2 * len(scenario.points) < len(q[0]):
        if red.max_speed is None:
            speed, fix = "no speed limit", "avservo.design_redundancy(sc) designs its gain and speed limit"
        else:
            speed, fix = f"max_speed {red.max_speed:.3g} rad/s", "a lower max_speed or gain slows it"
        note += (
            f", {float(np.linalg.norm(q[i] - q[0])):.3g} rad from q0: the null-space objective "
            f"({red.kind}, {speed}) moves the joints along the self-motion, and psi of (36) takes "
            f"no account of the image Jacobian's rank; {fix}, an objective whose optimum is away "
            "from singular postures avoids it"
        )
    add_note(error, note)

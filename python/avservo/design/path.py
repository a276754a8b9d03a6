"""The believed arm along the desired path, and what the actuators deliver there: the torque at
t = 0 (:func:`torque_at_start`), the nominal path (:func:`nominal_path`) and its torque
(:func:`path_torque`), and ``scenario_for(limits=True)``'s rules on them: the path within the
joint ranges (:func:`_within_ranges`) and the torque within :data:`LIMITS_MARGIN` of the efforts
(:func:`_within_limits`)."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._errors import ConfigError
from .loop import _Loop
from .picture import _picture

__all__ = ["LIMITS_MARGIN", "PATH_SAMPLES", "nominal_path", "path_torque", "torque_at_start"]


#: ``scenario_for(..., limits=True)`` keeps the torque at t = 0 at most this fraction of each
#: joint's effort (the rest is headroom for the transient: see docs/limits.md).
LIMITS_MARGIN = 0.5


def torque_at_start(sc: Any) -> NDArray[np.float64]:
    """The controller's torque u(0) (n,) of a chain scenario: (40) at q0, qd0, the true image
    and image velocity at t = 0 and the initial estimates."""
    from ..control.controller import AdaptiveController

    ctl = AdaptiveController(sc)
    est = ctl.estimates
    q = np.asarray(sc.q0, dtype=float)
    qd = np.zeros(len(q)) if sc.qd0 is None else np.asarray(sc.qd0, dtype=float)
    x0 = sc.initial_image()
    xdot = np.zeros_like(x0)
    if np.any(qd != 0):  # the true image velocity J(q0) qd0, by central differences
        h = 1e-6
        ahead, back = sc.copy(), sc.copy()
        ahead.q0, back.q0 = [float(v) for v in q + h * qd], [float(v) for v in q - h * qd]
        xdot = (ahead.initial_image() - back.initial_image()) / (2 * h)
    out = ctl.evaluate(0.0, q, qd, x0, xdot, est["theta_d"], est["theta_k"], est["theta_z"])
    return out.u


#: path_torque's samples along the path.
PATH_SAMPLES = 100


def nominal_path(
    sc: Any, samples: int = PATH_SAMPLES, picture: Any = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The believed arm along the desired path: ``(t, q, qd, qdd)`` (samples + 1 rows). The
    controller's nominal model (:class:`_Picture`, never the plant) follows the path by
    resolved rates, ``qd = P^+ (xd_d + alpha (x_d - x))`` (P the believed image Jacobian, its
    minimum-norm inverse; alpha the scenario's, at most 0.2 over the sampling step), from q0
    over ``min(duration, one turn of the slowest circle)``; the path is taken relative to the
    arm (shifted by where the believed image of q0 lies from the true one)."""
    pic = _picture(sc) if picture is None else picture
    lp = _Loop(pic.believed)
    n = pic.n
    circles = list(sc.trajectory) if isinstance(sc.trajectory, (list, tuple)) else [sc.trajectory]
    slowest = min((c.slowest for c in circles), default=0.0)
    periodic = not any(c.harmonics for c in circles)  # a sum of circles need not repeat
    span = float(sc.duration)
    if slowest > 0 and periodic:
        span = min(span, 2 * math.pi / slowest)
    h = span / samples
    alpha = min(float(np.asarray(sc.gains.alpha, dtype=float)), 0.2 / h)
    shift = np.asarray(lp.measure(pic.q0, np.zeros(n))[0], dtype=float) - np.ravel(sc.initial_image())

    def desired(t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        xs, vs = zip(*((c(t)[0], c(t)[1]) for c in circles), strict=True)
        return np.concatenate([np.ravel(v) for v in xs]) + shift, np.concatenate([np.ravel(v) for v in vs])

    def rate(t: float, q: NDArray[np.float64]) -> NDArray[np.float64]:
        x = np.asarray(lp.measure(q, np.zeros(n))[0], dtype=float)
        pj = np.array([np.asarray(lp.measure(q, e)[1], dtype=float) for e in np.eye(n)]).T
        xd, vd = desired(t)
        return np.linalg.pinv(pj) @ (vd + alpha * (xd - x))

    q = pic.q0.copy()
    qs, qds = [], []
    for k in range(samples + 1):  # Heun's method
        t = k * h
        v1 = rate(t, q)
        qs.append(q.copy())
        qds.append(v1)
        v2 = rate(t + h, q + h * v1)
        q = q + 0.5 * h * (v1 + v2)
    qs_a, qds_a = np.array(qs), np.array(qds)
    return h * np.arange(samples + 1), qs_a, qds_a, np.gradient(qds_a, h, axis=0)


def path_torque(sc: Any, samples: int = PATH_SAMPLES, picture: Any = None) -> NDArray[np.float64]:
    """The nominal model's torque along the desired path (samples + 1, n) (N m): the inverse
    dynamics ``M qdd + C qd + g + F qd`` of the believed arm along :func:`nominal_path`, what
    the actuators deliver once the dynamics are learnt, gravity included. ``limits=True`` of
    :func:`scenario_for` keeps it within the margin of the efforts."""
    pic = _picture(sc) if picture is None else picture
    _, qs, qds, qdds = nominal_path(sc, samples, pic)
    robot = pic.believed.robot
    out = np.empty_like(qs)
    for k in range(len(qs)):
        if pic.chain:
            out[k] = robot.slotine_li(qs[k], qds[k], qds[k], qdds[k])
        else:
            out[k] = robot.dynamics_regressor(qs[k], qds[k], qds[k], qdds[k]) @ robot.base_parameters()
    return out


def _within_ranges(sc: Any, pic: Any, path: Any = None) -> None:
    """``scenario_for(limits=True)``: refuses a scenario whose nominal path
    (:func:`nominal_path`, or ``path``, its value) leaves a joint's position range, naming the
    joint and the time."""
    if not pic.chain:
        return
    lim = np.asarray(sc.robot.limits, dtype=float)
    t, qs, _, _ = nominal_path(sc, picture=pic) if path is None else path
    out = (qs < lim[:, 0]) | (qs > lim[:, 1])
    if not out.any():
        return
    k, j = (int(v) for v in np.argwhere(out)[0])
    redundant = sc.robot.dof > 2 * len(sc.points)
    hint = (
        ", or keep it in range through the null space: redundancy=avservo.Redundancy.joint_limits(...)"
        if redundant
        else ""
    )
    raise ConfigError(
        f"invalid limits: joint {pic.joint_names[j]!r} leaves its range [{lim[j, 0]:.4g}, "
        f"{lim[j, 1]:.4g}] rad at t = {t[k]:.3g} s of the nominal path (q = {qs[k, j]:.4g} rad; "
        "limits=True keeps the path within robot.joints[i].lower and upper); choose another q0 "
        f"or a smaller or slower path (radius, omega, trajectory){hint}",
        "limits",
        "a path the arm follows within its joint ranges",
    )


def _within_limits(sc: Any, effort: NDArray[np.float64]) -> None:
    """``scenario_for(limits=True)``: scale the paths' speed ``omega`` by the largest k in [0, 1]
    with, for every joint, the controller's torque at t = 0 ``|u_i(0)|`` and the nominal
    torque along the path (:func:`path_torque`: what holds the arm up and moves it once the
    dynamics are learnt, gravity included) at most :data:`LIMITS_MARGIN` of the effort
    (bisection). The gains are kept: Kp, Kv and K_s
    do not depend on the path."""
    circles = [copy.deepcopy(c) for c in sc.trajectory]
    pic = _picture(sc)
    grav, names = np.abs(pic.gravity), pic.joint_names

    def ratio(k: float) -> tuple[float, int, str]:
        sc.trajectory = [c.scaled_speed(k) for c in circles]
        start = np.abs(torque_at_start(sc)) / effort
        path = np.abs(path_torque(sc, picture=pic)).max(axis=0) / effort
        j = int(np.argmax(np.maximum(start, path)))
        what = "at t = 0" if start[j] >= path[j] else "along the path (gravity included)"
        return float(max(start[j], path[j])), j, what

    _within_ranges(sc, pic)
    if ratio(1.0)[0] <= LIMITS_MARGIN:
        return
    r0, j, what = ratio(0.0)
    if r0 > LIMITS_MARGIN:
        raise ConfigError(
            f"invalid limits: joint {names[j]!r}'s torque {what} is {r0:.3g} times its effort even "
            f"for a path at rest (limits=True keeps it at most {LIMITS_MARGIN} of "
            f"robot.joints[{j}].effort; its gravity alone at q0 is {grav[j] / effort[j]:.3g} of it); "
            "choose a q0 the actuators hold with room to spare, lower initial_error, the gains "
            "(design={'safety': ...}) or qd0",
            "limits",
            f"a scenario whose torque can be at most {LIMITS_MARGIN} of the efforts",
        )
    lo, hi = 0.0, 1.0  # ratio(lo) within, ratio(hi) over
    for _ in range(14):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ratio(mid)[0] <= LIMITS_MARGIN else (lo, mid)
    sc.trajectory = [c.scaled_speed(lo) for c in circles]

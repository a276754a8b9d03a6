"""A complete scenario for any arm: :func:`scenario_for` (its camera, path, estimates, bounds,
gains and null-space objective), with the largest exciting path (``path="excite"``) and
explicit projection bounds around the truth (:func:`_bounds_around_truth`)."""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _convert as cv
from .._errors import ConfigError
from ..config.sampling import Sampling
from ..config.scenario import Circle
from ..models.limits import torque_limits
from ..models.pinhole import PinholeCamera
from .gains import design_gains
from .null_space import design_redundancy
from .path import _within_limits, _within_ranges, nominal_path
from .picture import _picture, _quantity_value, believed_model, image_jacobian
from .posture import _camera_for, default_posture

__all__ = ["SCENARIO_FOR_KEYS", "scenario_for"]

# ----------------------------------------------------------------------------- scenario_for


#: Keyword overrides of scenario_for (see its docstring).
SCENARIO_FOR_KEYS = (
    "name", "camera", "camera_distance", "camera_direction", "alpha_px", "image_size", "trajectory",
    "radius", "omega", "initial_error", "uncertain", "estimate", "estimate_error", "seed", "bounds",
    "gains", "design", "redundancy", "qd0", "dt", "duration", "sampling", "base_parameters",
    "theta_d", "theta_d_bounds", "limits", "path",
)  # fmt: skip

#: ``scenario_for(..., path="excite")``: the default circle as large as the image allows (its
#: radius at most EXCITE_SHARE of the image's height, EXCITE_MARGIN px from every edge) and the
#: joint ranges let the nominal arm follow, shrunk by EXCITE_SHRINK until they do, one turn over
#: the run: the path's extent, not its shape, is what excites the kinematic and depth estimates
#: (docs/loop-design.md).
EXCITE_SHARE = 0.25
EXCITE_MARGIN = 20.0
EXCITE_SHRINK = 0.75
#: ... and, along the nominal path, the believed image Jacobian's smallest singular value at
#: least EXCITE_CONDITIONING of its value at q0: a larger circle that takes the arm nearer a
#: singular posture is shrunk too (at the largest circles that fit, 14 of 96 random arms came
#: below a tenth of it and four of their runs diverged; docs/loop-design.md).
EXCITE_CONDITIONING = 0.25


def _exciting(robot: Any, points: Any, q0: Any, o: dict[str, Any]) -> Any:
    """:func:`scenario_for` with ``path="excite"`` (see :data:`EXCITE_SHARE`)."""
    for key in ("trajectory", "radius"):
        if key in o:
            raise cv._fail(key, f"no {key} with path='excite' (it sets the radius)", o[key])
    base = scenario_for(robot, points, q0, **o)
    cam = base.camera
    w, h = 2.0 * float(cam.u0), 2.0 * float(cam.v0)
    default = float(base.trajectory[0].radius)
    x0 = np.asarray(base.initial_image(), dtype=float).reshape(-1, 2)
    err = cv.scalar(o.get("initial_error", 40.0), "initial_error", nonneg=True)
    # the circle spans [x0 + err - 2R, x0 + err] x [x0 - R, x0 + R] for every point
    room = min(
        float(np.min(x0[:, 0] + err - EXCITE_MARGIN)) / 2.0,
        float(np.min(x0[:, 1] - EXCITE_MARGIN)),
        float(np.min(h - EXCITE_MARGIN - x0[:, 1])),
    )
    radius = min(EXCITE_SHARE * h, room)
    if float(np.max(x0[:, 0] + err)) > w - EXCITE_MARGIN:
        radius = 0.0
    turn = 2.0 * math.pi / float(base.duration)
    while radius > default:
        # one turn over the run unless omega is given (the default circle's speed in the image
        # would cover a short arc of it; a faster path lags further behind a camera's delay)
        om = o["omega"] if "omega" in o else math.copysign(turn, float(base.trajectory[0].omega))
        sc = scenario_for(robot, points, q0, radius=radius, **{**o, "omega": om})
        pic = _picture(sc)
        path = nominal_path(sc, picture=pic)  # read by both checks below
        try:
            _within_ranges(sc, pic, path)
        except ConfigError:
            radius *= EXCITE_SHRINK
            continue
        if _conditioning(sc, path[1]) >= EXCITE_CONDITIONING:
            return sc
        radius *= EXCITE_SHRINK
    raise ConfigError(
        f"invalid path: no circle larger than the default {default:g} px fits the image "
        f"({w:g} x {h:g} px, {EXCITE_MARGIN:g} px from its edges) and the joint ranges from q0 "
        f"and keeps the image Jacobian's smallest singular value at {EXCITE_CONDITIONING:g} of "
        "q0's or more",
        "path",
        "'circle', or path='excite' from a q0 with room around it",
    )


def _conditioning(sc: Any, qs: Any) -> float:
    """The smallest singular value of the believed image Jacobian at the postures ``qs`` of
    the nominal path (:func:`nominal_path`), relative to its value at the first (q0)."""
    robot, cam, pts = believed_model(sc)
    s = [np.linalg.svd(image_jacobian(robot, cam, pts, q), compute_uv=False)[-1] for q in qs]
    return float(min(s) / s[0])


def _as_points(points: Any) -> list[Any]:
    from ..models.pinhole import FeaturePoint

    if isinstance(points, (FeaturePoint, str)):
        points = [points]
    if not isinstance(points, Sequence) or not points:
        raise cv._fail("points", "a FeaturePoint, a link/frame name, or a non-empty list of them", points)
    out = []
    for i, p in enumerate(points):
        if isinstance(p, str):
            out.append(FeaturePoint(p, [0.0, 0.0, 0.0]))
        elif isinstance(p, FeaturePoint):
            out.append(copy.deepcopy(p))
        else:
            raise cv._fail(f"points[{i}]", "an avservo.FeaturePoint or a link, joint or frame name", p)
    return out


def scenario_for(robot: Any, points: Any, q0: ArrayLike | None = None, **overrides: Any) -> Any:
    """A complete :class:`avservo.Scenario` for any :class:`avservo.SerialChain` and
    feature points (``FeaturePoint`` s, or link, joint or frame names for a point at that
    frame's origin; at most n/2 points for n joints), ready for :func:`avservo.simulate`:

        >>> import avservo
        >>> sc = avservo.scenario_for(avservo.ur5(), ["flange"])      # doctest: +SKIP
        >>> avservo.simulate(sc).max_error_after(10.0)               # doctest: +SKIP

    What it sets up, and the keyword that overrides it:

    - ``q0``: :func:`default_posture` (the middle of the joint ranges, or the nearest
      well-conditioned posture with the points above the base); ``qd0`` zeros;
    - ``camera`` (a :class:`avservo.PinholeCamera`), else one ``camera_distance`` = 1.5 m from
      the points' centroid looking at it, from ``camera_direction`` (default: 30 degrees above
      the horizontal, turned 30 degrees from the line from the base to the centroid), image
      v pointing down, ``alpha_px`` = 800 px, principal point at the centre of ``image_size`` =
      (640, 480);
    - ``trajectory`` (one :class:`avservo.Circle` per point), else a circle of ``radius`` = 20 px
      (3 % of the width) at ``omega`` = 0.5 rad/s whose x_d(0) is ``initial_error`` = 40 px
      (the paper's 40.9 px) to the right of the point's initial image, which lies on the circle;
      ``path`` = "excite" makes that circle as large as the image, the joint ranges and the
      arm's conditioning allow (:data:`EXCITE_SHARE`, :data:`EXCITE_CONDITIONING`), which
      excites more directions of the estimates (docs/loop-design.md);
    - ``uncertain`` = ["point_offsets", "camera_position", "intrinsics"] and the dynamics
      (``theta_d`` = "zero", ``base_parameters`` = True, ``theta_d_bounds`` = None: see
      :class:`avservo.Scenario`);
    - ``estimate`` (a :class:`avservo.ChainEstimate`), else the plant's chain, camera and points
      as the nominal model with every uncertain quantity off by ``estimate_error`` = 0.2 in a
      random direction (``seed`` = 0): a length, scale factor or principal point coordinate v
      starts at v (1 +- 0.2); the camera position at p + 0.2 D s / sqrt(3), D its distance from
      the centroid and s a vector of random signs (0.2 D away in all);
    - ``bounds``, else explicit ones around the truth: each theta_z between min(truth,
      estimate) - w and max(truth, estimate) + w, w = estimate_error |truth| (+ 1e-3), shrunk
      until every depth estimate over the box at q0 is at least half its true depth;
    - ``gains``, else :func:`design_gains` (``design`` = dict of its keyword arguments);
    - ``redundancy``: the rest posture q0 when n > 2m (else none), its gain (alpha / 5) and
      null-space speed limit by :func:`avservo.design_redundancy`;
    - ``dt`` = 1e-3 s, ``duration`` = 20 s, ``sampling`` = None, ``name`` = "<robot>-scenario";
    - ``limits`` = False. ``limits=True`` keeps the torque within the actuators' limits the
      model gives (:attr:`avservo.Joint.effort`; a joint without one is a
      :class:`avservo.ConfigError` naming ``robot.joints[i].effort``): the path starts at the
      initial image (the default circle, on which x0 lies, entered at x0 instead of 40 px
      away, unless ``initial_error`` or ``trajectory`` is given; the gains are the default
      design's), its
      speed ``omega`` is scaled down until the controller's torque at t = 0 and the nominal
      torque along the path with gravity (:func:`path_torque`) are at most
      :data:`LIMITS_MARGIN` of every effort, the path refused if the nominal arm leaves a
      joint's position range along it (:func:`nominal_path`), and a ``sampling`` without actuators gets
      ``Actuators.from_robot(robot)``. The default path's 40 px initial error asks the
      vendor UR5 for 27 times its shoulder's effort at t = 0; ``limits=True`` for half of it,
      and the peak over the run stays there (docs/limits.md).
    """
    from ..config.chain_estimate import ChainEstimate
    from ..config.redundancy import Redundancy
    from ..config.scenario import Scenario
    from ..models.chain import SerialChain

    unknown = sorted(set(overrides) - set(SCENARIO_FOR_KEYS))
    if unknown:
        raise ConfigError(
            f"invalid scenario_for keyword {unknown[0]!r}: expected one of {', '.join(SCENARIO_FOR_KEYS)}",
            unknown[0],
            "a keyword of scenario_for",
        )
    if not isinstance(robot, SerialChain):
        raise cv._fail(
            "robot", "an avservo.SerialChain (e.g. avservo.ur5() or SerialChain.from_urdf(...))", robot
        )
    o = dict(overrides)
    smp = o.get("sampling")
    if smp is not None and not isinstance(smp, Sampling):
        raise cv._fail("sampling", "None or an avservo.Sampling", smp)
    path = o.pop("path", "circle")
    if path not in ("circle", "excite"):
        raise cv._fail("path", "'circle' (the default) or 'excite' (the largest circle that fits)", path)
    if path == "excite":
        return _exciting(robot, points, q0, o)
    pts = _as_points(points)
    n, m = robot.dof, len(pts)
    if 2 * m > n:
        raise ConfigError(
            f"invalid points: expected at most {n // 2} feature points for a {n}-joint arm "
            f"(2m <= n), got {m}",
            "points",
            f"at most {n // 2} feature points",
        )
    for i, p in enumerate(pts):  # names are checked here, with the chain's list of names
        try:
            robot.resolve_point(p.link, p.offset)
        except ConfigError as e:  # by the user's path: points[i].link
            field = f"points[{i}].{e.field}" if e.field else f"points[{i}]"
            msg = str(e).replace(f"invalid {e.field}:", f"invalid {field}:", 1)
            raise ConfigError(msg, field, e.expected) from None
    limits = o.get("limits", False)
    if not isinstance(limits, (bool, np.bool_)):
        raise cv._fail("limits", "True or False", limits)
    effort = None
    if limits:
        effort = np.array(torque_limits(robot))
        smp = o.get("sampling")
        if smp is not None and getattr(smp, "actuators", None) is None:
            from ..config.sampling import Actuators

            o["sampling"] = dataclasses.replace(smp, actuators=Actuators.from_robot(robot))
    seed = o.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise cv._fail("seed", "an integer >= 0", seed)
    q = default_posture(robot, pts, int(seed)) if q0 is None else np.asarray(cv.vector(q0, n, "q0"))
    cam = o.get("camera")
    if cam is None:
        cam = _camera_for(
            robot,
            pts,
            q,
            cv.scalar(o.get("camera_distance", 1.5), "camera_distance", positive=True),
            o.get("camera_direction"),
            cv.scalar(o.get("alpha_px", 800.0), "alpha_px", positive=True),
            o.get("image_size", (640.0, 480.0)),
        )
    if not isinstance(cam, PinholeCamera):
        raise cv._fail(
            "camera",
            "None (placed for the points) or an avservo.PinholeCamera, e.g. PinholeCamera.look_at(...)",
            cam,
        )
    cam = copy.deepcopy(cam)
    x0 = cam.project(np.array([robot.point(q, p.link, p.offset) for p in pts]))
    traj = o.get("trajectory")
    if traj is None:
        rad = cv.scalar(o.get("radius", 20.0), "radius", positive=True)
        err = cv.scalar(o.get("initial_error", 40.0), "initial_error", nonneg=True)
        om = cv.scalar(o.get("omega", 0.5), "omega")
        traj = [Circle([float(x[0] + err - rad), float(x[1])], rad, om, math.pi / 2) for x in x0]
    uncertain = o.get("uncertain", ["point_offsets", "camera_position", "intrinsics"])
    if isinstance(uncertain, str) or not isinstance(uncertain, (list, tuple)):
        # (a string is not split into its letters: the Scenario's own rule, by this keyword)
        raise cv._fail("uncertain", "a list of quantity or group names (str), e.g. ['intrinsics']", uncertain)
    uncertain = list(uncertain)
    sc = Scenario(
        name=str(o.get("name", f"{robot.name or 'robot'}-scenario")),
        robot=robot,
        camera=cam,
        points=pts,
        estimate=ChainEstimate(copy.deepcopy(robot), copy.deepcopy(cam), copy.deepcopy(pts)),
        uncertain=uncertain,
        base_parameters=o.get("base_parameters", True),
        theta_d_bounds=o.get("theta_d_bounds"),
        trajectory=traj,
        q0=[float(v) for v in q],
        qd0=o.get("qd0"),
        dt=o.get("dt", 1e-3),
        duration=o.get("duration", 20.0),
        sampling=o.get("sampling"),
    )
    sc.estimate.theta_d = o.get("theta_d", "zero")
    est = o.get("estimate")
    e = _estimate_error(o)
    if est is None:
        names = list(sc.info()["quantity_names"])
        rng = np.random.default_rng(int(seed))
        signs = rng.choice([-1.0, 1.0], size=max(len(names), 1))
        centre = np.array([robot.point(q, p.link, p.offset) for p in pts]).mean(axis=0)
        dist = float(np.linalg.norm(np.asarray(cam.position) - centre))
        resolved = believed_model(sc)[2]
        initial = {}
        for name, sgn in zip(names, signs, strict=False):
            v = _quantity_value(robot, cam, resolved, name)
            if name.startswith("camera.") and not name.startswith("camera.R"):
                initial[name] = v + sgn * e * dist / math.sqrt(3.0)
            else:
                initial[name] = v * (1.0 + sgn * e)
        sc.estimate.initial = initial
    else:
        sc.estimate = est
    bounds = o.get("bounds")
    if bounds is None:
        bounds = _bounds_around_truth(sc, e)
    sc.bounds = bounds
    if "redundancy" in o:
        sc.redundancy = o["redundancy"]
    gains = o.get("gains")
    d = o.get("design") or {}
    if gains is None:
        if not isinstance(d, dict):
            raise cv._fail("design", "a dict of keyword arguments of avservo.design_gains", d)
        gains = design_gains(sc, **d)
        if "redundancy" not in o and n > 2 * m:
            # the null-space objective set below is part of the loop: design with it in place
            sc.redundancy = Redundancy.rest_posture(sc.q0, gain=float(gains.alpha) / 5.0)
            gains = design_gains(sc, **d)
    sc.gains = gains
    if effort is not None:
        if o.get("trajectory") is None and "initial_error" not in o:
            # the default circle (x0 lies on it), entered at x0 instead of 40 px away; the gains
            # are those designed for the default scenario, so only the path changes. (Another
            # circle, initial_error=0's centred 20 px to the left, drove 2 of 40 random arms
            # near singular postures: one diverged, one peaked at 18 times its limit.)
            sc.trajectory = [Circle([float(x[0] + rad), float(x[1])], rad, om, 1.5 * math.pi) for x in x0]

        _within_limits(sc, effort)
    if "redundancy" not in o:
        sc.redundancy = design_redundancy(sc, Redundancy.rest_posture(sc.q0)) if n > 2 * m else Redundancy()
    sc.info()  # validates everything (ranks, bounds, gains) now, naming the field
    # the scenario owns its parts: editing it (a sweep's perturbed link mass) never reaches the
    # robot, estimate, sampling or gains the caller passed in, nor another scenario built from them
    return sc.copy()


def _estimate_error(o: dict[str, Any]) -> float:
    """``estimate_error`` of :func:`scenario_for`: a relative error in [0, 1) (a length or
    scale factor starts at v (1 +- e), which must stay positive)."""
    e = cv.scalar(o.get("estimate_error", 0.2), "estimate_error", nonneg=True)
    if not e < 1.0:
        raise cv._fail("estimate_error", "a relative error in [0, 1): v starts at v (1 +- estimate_error)", e)
    return e


def _bounds_around_truth(sc: Any, e: float) -> Any:
    """Explicit projection bounds holding the true theta_z and its initial estimate (see
    :func:`scenario_for`)."""
    from ..config.chain_gains import ChainBounds
    from ..control.controller import AdaptiveController

    truth_sc = sc.copy()
    truth_sc.estimate.initial = {}
    info = truth_sc.info()
    tz_true = np.asarray(info["theta_z_true"], dtype=float)
    if not len(tz_true):  # no depth parameter is adapted: nothing to bound
        return ChainBounds()
    # a parameter is a product of uncertain quantities (its name joins theirs with "*")
    robot, cam, pts = believed_model(truth_sc)
    initial = dict(sc.estimate.initial)

    def value(name: str) -> float:
        out = 1.0
        for qn in name.split("*"):
            out *= float(initial[qn]) if qn in initial else _quantity_value(robot, cam, pts, qn)
        return out

    tz0 = np.array([value(nm) for nm in info["theta_z_names"]])
    lo0, hi0 = np.minimum(tz_true, tz0), np.maximum(tz_true, tz0)
    # depths as an affine function of theta_z (the controller's z_hat at q0)
    probe = sc.copy()
    probe.bounds = ChainBounds.explicit(lo0 - 1e-9 * (1 + np.abs(lo0)), hi0 + 1e-9 * (1 + np.abs(hi0)))
    ctl = AdaptiveController(probe)
    est = ctl.estimates
    q = np.asarray(sc.q0, dtype=float)
    x0 = sc.initial_image()
    zero = np.zeros_like(x0)

    def zhat(tz: NDArray[np.float64]) -> NDArray[np.float64]:
        out = ctl.evaluate(0.0, q, np.zeros(len(q)), x0, zero, est["theta_d"], est["theta_k"], tz)
        return np.atleast_1d(out.z_hat)

    z0 = zhat(tz0)
    yz = np.column_stack([zhat(tz0 + np.eye(len(tz0))[j]) - z0 for j in range(len(tz0))])
    z_true = z0 + yz @ (tz_true - tz0)
    w = e * np.abs(tz_true) + 1e-3
    for _ in range(40):
        lo, hi = lo0 - w, hi0 + w
        dmin = z0 - yz @ tz0 + np.minimum(yz * lo, yz * hi).sum(axis=1)
        if np.all(dmin >= 0.5 * z_true):
            break
        w = 0.5 * w
    return ChainBounds.explicit(lo0 - w, hi0 + w)

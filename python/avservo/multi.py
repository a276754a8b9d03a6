"""Section IV of the paper: adaptive visual tracking of ``m`` feature points by a generic serial
chain (eqs. 32-46), configured by plain dataclasses that users read, print, copy and edit.

A :class:`ChainScenario` holds the true plant (a :class:`avservo.SerialChain`, a
:class:`PinholeCamera`, the :class:`FeaturePoint` s on the robot), the controller's side
(:class:`ChainEstimate`: its nominal chain and camera, the initial values of the quantities it
treats as ``uncertain``), the gains, the projection bounds, one :class:`avservo.Circle` per
point in the image, the null-space objective (:class:`Redundancy`), the initial state and the
integration. :func:`simulate_chain` (or :func:`avservo.simulate`) runs it in the Rust core and
returns a :class:`ChainResult`.

    >>> import avservo
    >>> avservo.scenarios()                                   # doctest: +SKIP
    ['paper', 'paper-chain', 'puma560', 'ur5', 'ur5-triangle', 'puma560-two-points']
    >>> sc = avservo.scenario("ur5-triangle")                 # doctest: +SKIP
    >>> sc.duration = 2.0                                     # doctest: +SKIP
    >>> res = avservo.simulate(sc)                            # doctest: +SKIP
    >>> res.image_error().shape                               # doctest: +SKIP
    (2001, 3)

Everything is validated when a run starts (:meth:`ChainScenario.to_core`): Python-side forms
(types, lengths, shapes) here, the rest (ranks, bounds keeping every depth estimate positive,
positive definiteness of the gains of the adapted parameters) by the core; both raise
:class:`avservo.ConfigError` naming the field.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from os import PathLike
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _convert as cv
from ._errors import ConfigError, DivergenceError
from ._strict import field_names, strict, suggestion, uncopyable
from .scenario import _COPYABLE, Circle

if TYPE_CHECKING:  # pragma: no cover
    from .chain import SerialChain

__all__ = [
    "ChainBounds",
    "ChainController",
    "ChainEstimate",
    "ChainGains",
    "ChainResult",
    "ChainScenario",
    "FeaturePoint",
    "PinholeCamera",
    "Redundancy",
    "UNCERTAIN_GROUPS",
    "scenario",
    "scenarios",
    "simulate_chain",
]

#: Group names accepted in :attr:`ChainScenario.uncertain` (single names are listed there).
UNCERTAIN_GROUPS = (
    "link_translations",
    "point_offsets",
    "camera_position",
    "camera_rotation",
    "scale_factors",
    "principal_point",
    "intrinsics",
)

_REDUNDANCY_KINDS = ("none", "rest_posture", "joint_limits", "manipulability", "callback")


def _core_fn(name: str) -> Callable[..., Any]:
    from . import _core

    fn = getattr(_core, name, None)
    if fn is None:
        raise RuntimeError(
            f"avservo._core has no {name}(): the installed extension predates the Section IV "
            "(multi-point) scenarios; rebuild it (pip install . from the source tree)"
        )
    return fn


def _serial_chain_cls() -> type:
    from .chain import SerialChain

    return SerialChain


def _vec3(value: Any, fld: str) -> list[float]:
    return cv.vector(value, 3, fld, expected="3 numbers")


_JOINT_FORMS = {
    "origin_xyz": "3 numbers",
    "origin_rotation": "a 3x3 rotation matrix",
    "axis": "3 numbers",
    "lower": "a number (or -inf)",
    "upper": "a number (or inf)",
    "armature": "a number >= 0",
    "friction": "a number >= 0",
}
_LINK_FORMS = {"mass": "a number >= 0", "com": "3 numbers", "inertia": "a 3x3 matrix"}


def _check_chain_numbers(chain: Any, fld: str) -> None:
    """The number rule of avservo._convert for every number of the chain, by the user's path
    (``robot.joints[2].armature``); shapes and ranges are SerialChain.to_core's to check."""
    from .chain import Joint, Link

    for attr, cls, forms in (("joints", Joint, _JOINT_FORMS), ("links", Link, _LINK_FORMS)):
        items = getattr(chain, attr)
        if not isinstance(items, (list, tuple)):
            raise cv._fail(f"{fld}.{attr}", f"a list of avservo.{cls.__name__}", items)
        for i, item in enumerate(items):
            if not isinstance(item, cls):
                raise cv._fail(f"{fld}.{attr}[{i}]", f"an avservo.{cls.__name__}", item)
            for name, form in forms.items():
                cv.real(getattr(item, name), f"{fld}.{attr}[{i}].{name}", form)
    cv.real(chain.gravity_acceleration, f"{fld}.gravity_acceleration", "3 numbers")


def _chain_to_core(chain: Any, fld: str) -> dict[str, Any]:
    """SerialChain.to_core with its fields renamed ``chain.*`` -> ``<fld>.*``."""
    if not isinstance(chain, _serial_chain_cls()):
        raise cv._fail(fld, "an avservo.SerialChain (e.g. avservo.ur5())", chain)
    _check_chain_numbers(chain, fld)
    try:
        return chain.to_core()
    except ConfigError as e:
        f = e.field or "chain"
        new = fld + f[len("chain") :] if f.startswith("chain") else f"{fld}.{f}"
        raise ConfigError(str(e).replace(f, new, 1), new, e.expected) from None


def _chain_from_core(d: Mapping[str, Any], name: str = "") -> SerialChain:
    return _serial_chain_cls().from_core(dict(d), name=name)


# ------------------------------------------------------------------------------------ camera


@strict
@dataclass
class PinholeCamera:
    """A fixed pinhole camera: ``rotation`` (3x3, its columns are the image u axis, the image v
    axis and the optical axis, in the base frame), optical centre ``position`` (m, base frame),
    scale factors ``alpha_x``, ``alpha_y`` (px) and principal point ``u0``, ``v0`` (px).

    A point r is seen at ``u = alpha_x (c_u . d) / z + u0``, ``v = alpha_y (c_v . d) / z + v0``
    with ``d = r - position`` and depth ``z = c_z . d``.
    """

    rotation: Any = field(default_factory=lambda: np.eye(3))
    position: Any = field(default_factory=lambda: np.zeros(3))
    alpha_x: float = 800.0
    alpha_y: float = 800.0
    u0: float = 0.0
    v0: float = 0.0

    @classmethod
    def look_at(
        cls,
        eye: ArrayLike,
        target: ArrayLike,
        up: ArrayLike = (0.0, 0.0, 1.0),
        alpha: ArrayLike = (800.0, 800.0),
        principal: ArrayLike = (320.0, 240.0),
    ) -> PinholeCamera:
        """A camera at ``eye`` looking at ``target``: optical axis z = normalize(target - eye),
        u axis x = normalize(z x up), v axis y = z x x (so v points away from ``up``)."""
        e = np.asarray(_vec3(eye, "eye"))
        t = np.asarray(_vec3(target, "target"))
        u = np.asarray(_vec3(up, "up"))
        a = cv.vector(alpha, 2, "alpha", positive=True)
        p = cv.vector(principal, 2, "principal")
        z = t - e
        if np.linalg.norm(z) < 1e-9:
            raise cv._fail("target", "a point distinct from the eye", target)
        z = z / np.linalg.norm(z)
        x = np.cross(z, u)
        if np.linalg.norm(x) < 1e-9:
            raise cv._fail("up", "a direction not parallel to the optical axis", up)
        x = x / np.linalg.norm(x)
        y = np.cross(z, x)
        return cls(np.column_stack([x, y, z]), e, a[0], a[1], p[0], p[1])

    def depth(self, points: ArrayLike) -> NDArray[np.float64]:
        """Depths z (k,) (m) of points (k, 3) in the base frame."""
        r = np.atleast_2d(cv.real(points, "points", "an array of shape (k, 3)"))
        rot = cv.array(self.rotation, (3, 3), "camera.rotation")
        return (r - np.asarray(_vec3(self.position, "camera.position"))) @ rot[:, 2]

    def project(self, points: ArrayLike) -> NDArray[np.float64]:
        """Image coordinates (k, 2) (px) of points (k, 3) (m, base frame); a single 3-vector
        gives shape (1, 2)."""
        r = np.atleast_2d(cv.real(points, "points", "an array of shape (k, 3)"))
        if r.ndim != 2 or r.shape[1] != 3:
            raise cv._fail("points", "an array of shape (k, 3)", f"shape {r.shape}")
        rot = cv.array(self.rotation, (3, 3), "camera.rotation")
        c = (r - np.asarray(_vec3(self.position, "camera.position"))) @ rot
        ax = cv.scalar(self.alpha_x, "camera.alpha_x", positive=True)
        ay = cv.scalar(self.alpha_y, "camera.alpha_y", positive=True)
        u0, v0 = cv.scalar(self.u0, "camera.u0"), cv.scalar(self.v0, "camera.v0")
        return np.column_stack([ax * c[:, 0] / c[:, 2] + u0, ay * c[:, 1] / c[:, 2] + v0])

    def to_core(self, fld: str = "camera") -> dict[str, Any]:
        rot = cv.array(self.rotation, (3, 3), f"{fld}.rotation", "a 3x3 rotation matrix")
        if np.abs(rot.T @ rot - np.eye(3)).max() > 1e-9 or np.linalg.det(rot) < 0:
            raise cv._fail(f"{fld}.rotation", "a rotation matrix (orthonormal, det +1)", rot.tolist())
        return {
            "rotation": rot.tolist(),
            "position": _vec3(self.position, f"{fld}.position"),
            "alpha_x": cv.scalar(self.alpha_x, f"{fld}.alpha_x", positive=True),
            "alpha_y": cv.scalar(self.alpha_y, f"{fld}.alpha_y", positive=True),
            "u0": cv.scalar(self.u0, f"{fld}.u0"),
            "v0": cv.scalar(self.v0, f"{fld}.v0"),
        }

    @classmethod
    def from_core(cls, d: Mapping[str, Any]) -> PinholeCamera:
        return cls(
            np.array(d["rotation"], dtype=float),
            np.array(d["position"], dtype=float),
            float(d["alpha_x"]),
            float(d["alpha_y"]),
            float(d["u0"]),
            float(d["v0"]),
        )


# ---------------------------------------------------------------------------- feature points


@strict
@dataclass
class FeaturePoint:
    """A point fixed on the robot: ``offset`` (m) in the frame of ``link``, a link index
    (negative counts from the end) or a link, joint or frame name of the chain (see
    :meth:`avservo.SerialChain.resolve_point`)."""

    link: int | str = -1
    offset: Any = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def to_core(self, chain: Any, fld: str) -> dict[str, Any]:
        off = _vec3(self.offset, f"{fld}.offset")
        link = self.link
        if isinstance(link, bool) or not isinstance(link, (int, np.integer, str)):
            raise cv._fail(f"{fld}.link", "a link index or a link, joint or frame name", link)
        n = len(chain.joints)
        if isinstance(link, str):
            try:
                i, o = chain.resolve_point(link, off)
            except ConfigError as e:
                raise ConfigError(
                    str(e).replace("invalid link", f"invalid {fld}.link", 1), f"{fld}.link", e.expected
                ) from None
            return {"link": int(i), "offset": [float(v) for v in o]}
        i = int(link)
        if not -n <= i < n:
            raise cv._fail(f"{fld}.link", f"a link index in [-{n}, {n}) of the {n}-joint chain", i)
        return {"link": i % n, "offset": off}

    @classmethod
    def from_core(cls, d: Mapping[str, Any]) -> FeaturePoint:
        return cls(int(d["link"]), [float(v) for v in d["offset"]])


def _points_to_core(points: Any, chain: Any, fld: str) -> list[dict[str, Any]]:
    if isinstance(points, FeaturePoint) or not isinstance(points, Sequence) or not points:
        raise cv._fail(fld, "a non-empty list of avservo.FeaturePoint", points)
    out = []
    for i, p in enumerate(points):
        if not isinstance(p, FeaturePoint):
            raise cv._fail(f"{fld}[{i}]", "an avservo.FeaturePoint(link, offset)", p)
        out.append(p.to_core(chain, f"{fld}[{i}]"))
    return out


# ------------------------------------------------------------------------------------- gains


def _gain_to_core(value: Any, n: int | None, fld: str) -> float | list[float] | list[list[float]]:
    """A gain as a float (times I), a diagonal list or a matrix; ``n`` checks the size when known."""
    size = f"{n} " if n is not None else ""
    nn = f"{n}x{n}" if n is not None else "square"
    expected = f"a number (times I), a list of {size}diagonal entries or a {nn} matrix"
    a = cv.real(value, fld, expected)
    if not np.all(np.isfinite(a)):
        raise cv._fail(fld, expected, value)
    if a.ndim == 0:
        return float(a)
    if a.ndim == 1 and (n is None or a.shape == (n,)) and a.size:
        return a.tolist()
    if a.ndim == 2 and a.shape[0] == a.shape[1] and (n is None or a.shape == (n, n)) and a.size:
        return a.tolist()
    raise cv._fail(fld, expected, f"shape {a.shape}")


@strict
@dataclass
class ChainGains:
    """Gains of the Section IV controller. ``kp``, ``kv`` (2m x 2m), ``l_d`` (dynamic
    parameters), ``l_k``, ``l_z`` (theta_k, theta_z) and ``k_s`` (n x n joint damping, 0 = off)
    are each a number (times I), a list of diagonal entries or a full symmetric positive definite
    matrix; ``alpha`` > 0 weighs the image velocity error in the sliding vector.

    ``scale_by_estimate`` multiplies L_k and L_z entrywise by ``|theta_i(0)| |theta_j(0)|``
    (at least 1e-3 each), so that a scalar gain adapts every parameter at the same relative rate
    whatever its units (px m, m, px). Defaults: those of the 6-joint presets.
    """

    kp: Any = 0.1
    kv: Any = 0.002
    alpha: float = 10.0
    l_d: Any = 1.0
    l_k: Any = 0.01
    l_z: Any = 0.01
    k_s: Any = 5.0
    scale_by_estimate: bool = True

    def to_core(self, m: int, n: int, prefix: str = "gains") -> dict[str, Any]:
        scale = cv.boolean(self.scale_by_estimate, f"{prefix}.scale_by_estimate")
        return {
            "kp": _gain_to_core(self.kp, 2 * m, f"{prefix}.kp"),
            "kv": _gain_to_core(self.kv, 2 * m, f"{prefix}.kv"),
            "alpha": cv.scalar(self.alpha, f"{prefix}.alpha", positive=True),
            "l_d": _gain_to_core(self.l_d, None, f"{prefix}.l_d"),
            "l_k": _gain_to_core(self.l_k, None, f"{prefix}.l_k"),
            "l_z": _gain_to_core(self.l_z, None, f"{prefix}.l_z"),
            "k_s": _gain_to_core(self.k_s, n, f"{prefix}.k_s"),
            "scale_by_estimate": scale,
        }

    @classmethod
    def design(cls, scenario: ChainScenario, **options: Any) -> ChainGains:
        """Gains designed for ``scenario``'s arm and step: :func:`avservo.design_gains` (see
        there for the rule and the ``options``)."""
        from .design import design_gains

        return design_gains(scenario, **options)

    @classmethod
    def from_core(cls, d: Mapping[str, Any]) -> ChainGains:
        def g(v: Any) -> Any:
            a = np.asarray(v, dtype=float)
            return float(a) if a.ndim == 0 else a.tolist()

        return cls(
            g(d["kp"]),
            g(d["kv"]),
            float(d["alpha"]),
            g(d["l_d"]),
            g(d["l_k"]),
            g(d["l_z"]),
            g(d["k_s"]),
            bool(d.get("scale_by_estimate", False)),
        )


@strict
@dataclass
class ChainBounds:
    """Projection bounds of theta_z (eq. 24 for every point): either relative to the initial
    estimate, ``theta_z(0) +- max(relative |theta_z(0)|, absolute)`` (``min``/``max`` None), or
    explicit ``min``, ``max`` lists (one entry per theta_z, see ``ChainResult.names``). The
    core checks that every estimated depth stays > 0 over the box at q0."""

    relative: float | None = 0.3
    absolute: float | None = 0.1
    min: list[float] | None = None
    max: list[float] | None = None

    @classmethod
    def explicit(cls, min: ArrayLike, max: ArrayLike) -> ChainBounds:  # noqa: A002 - the field names
        form = "a list of numbers, one per theta_z"
        return cls(None, None, cv.real(min, "min", form).tolist(), cv.real(max, "max", form).tolist())

    def to_core(self, fld: str = "bounds") -> dict[str, Any]:
        if self.min is not None or self.max is not None:
            if self.min is None or self.max is None:
                raise cv._fail(fld, "both min and max (explicit bounds) or neither", self)
            lo = cv.real(self.min, f"{fld}.min", "a list of numbers, one per theta_z")
            if lo.ndim != 1 or not lo.size:
                raise cv._fail(f"{fld}.min", "a list of numbers, one per theta_z", self.min)
            hi = cv.real(self.max, f"{fld}.max", f"a list of {lo.size} numbers like min")
            if hi.shape != lo.shape:
                raise cv._fail(f"{fld}.max", f"a list of {lo.size} numbers like min", self.max)
            lo_l = cv.vector(lo, lo.size, f"{fld}.min")
            hi_l = cv.vector(hi, lo.size, f"{fld}.max")
            for i, (a, b) in enumerate(zip(lo_l, hi_l, strict=True)):
                if not a < b:
                    raise cv._fail(f"{fld}.min[{i}]", f"less than max[{i}] = {b}", a)
            return {"min": lo_l, "max": hi_l}
        r = 0.0 if self.relative is None else cv.scalar(self.relative, f"{fld}.relative", nonneg=True)
        a = 0.0 if self.absolute is None else cv.scalar(self.absolute, f"{fld}.absolute", nonneg=True)
        if r + a <= 0:
            raise cv._fail(fld, "relative > 0 or absolute > 0 (or explicit min and max)", self)
        return {"relative": r, "absolute": a}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], fld: str = "bounds") -> ChainBounds:
        """Bounds given as a dict of their fields: ``{"min": [...], "max": [...]}`` or
        ``{"relative": r, "absolute": a}`` (a missing one takes its default)."""
        names = field_names(cls)
        for k in d:
            if k not in names:
                hint = suggestion(cls, k) if isinstance(k, str) else f"; fields: {', '.join(names)}"
                raise cv._fail(fld, f"a dict of ChainBounds fields{hint}", k)
        return cls(**d)

    @classmethod
    def from_core(cls, d: Mapping[str, Any]) -> ChainBounds:
        if "min" in d:
            return cls.explicit(d["min"], d["max"])
        return cls(float(d["relative"]), float(d["absolute"]))


def _is_seq(v: Any) -> bool:
    if isinstance(v, np.ndarray):
        return v.ndim >= 1
    return isinstance(v, Sequence) and not isinstance(v, str)


# ---------------------------------------------------------------------------------- estimate


@strict
@dataclass
class ChainEstimate:
    """The controller's side: its nominal ``robot`` (the joint structure it assumes; its known
    link translations fold into the regressors, its inertials may seed theta_d), ``camera`` and
    ``points``; ``initial`` values of uncertain quantities by name (e.g. ``{"camera.x": 1.5,
    "alpha_x": 700}``; the others start at the nominal values); and the initial dynamic estimate
    ``theta_d``: ``"zero"``, ``"nominal"`` (the nominal chain's inertials) or the values
    (standard or base parameters, as ``ChainScenario.base_parameters`` says)."""

    robot: Any
    camera: PinholeCamera
    points: list[FeaturePoint]
    initial: dict[str, float] = field(default_factory=dict)
    theta_d: Any = "zero"

    def to_core(self, fld: str = "estimate") -> dict[str, Any]:
        robot = _chain_to_core(self.robot, f"{fld}.robot")
        if not isinstance(self.camera, PinholeCamera):
            raise cv._fail(f"{fld}.camera", "an avservo.PinholeCamera", self.camera)
        if not isinstance(self.initial, Mapping):
            raise cv._fail(f"{fld}.initial", "a dict {quantity name: value}", self.initial)
        initial = {}
        for k, v in self.initial.items():
            if not isinstance(k, str):
                raise cv._fail(f"{fld}.initial", "a dict with quantity names (str) as keys", k)
            initial[k] = cv.scalar(v, f"{fld}.initial[{k!r}]")
        td = self.theta_d
        if isinstance(td, str):
            if td not in ("zero", "nominal"):
                raise cv._fail(f"{fld}.theta_d", "'zero', 'nominal' or a list of numbers", td)
        else:
            expected = "'zero', 'nominal' or a list of numbers"
            a = cv.real(td, f"{fld}.theta_d", expected)
            if a.ndim != 1 or not a.size:
                raise cv._fail(f"{fld}.theta_d", expected, td)
            td = cv.vector(a, a.size, f"{fld}.theta_d")
        return {
            "robot": robot,
            "camera": self.camera.to_core(f"{fld}.camera"),
            "points": _points_to_core(self.points, self.robot, f"{fld}.points"),
            "initial": initial,
            "theta_d": td,
        }

    @classmethod
    def from_core(cls, d: Mapping[str, Any]) -> ChainEstimate:
        td = d.get("theta_d", "zero")
        return cls(
            _chain_from_core(d["robot"]),
            PinholeCamera.from_core(d["camera"]),
            [FeaturePoint.from_core(p) for p in d["points"]],
            {str(k): float(v) for k, v in dict(d.get("initial", {})).items()},
            td if isinstance(td, str) else [float(v) for v in td],
        )


# -------------------------------------------------------------------------------- redundancy


@strict
@dataclass
class Redundancy:
    """The secondary objective in the null space of the image Jacobian (psi of eq. 36), used
    when the arm has more joints than the 2m image coordinates need.

    ``kind``: ``"none"`` (psi = 0), ``"rest_posture"`` (psi = -gain (q - q_rest)),
    ``"joint_limits"`` (gradient descent on the distance to the middle of the joint ranges),
    ``"manipulability"`` (ascent on sqrt(det(J J')) of the point ``offset`` on ``link``) or
    ``"callback"`` (``psi(q) -> (n,)`` given by the user, optionally its ``jacobian(q) ->
    (n, n)``; without it the core differentiates psi along qd numerically). A callback runs in
    the loop at every evaluation, so it slows the run down; an exception it raises ends the run
    and propagates to the caller. Use the constructors below.
    """

    kind: str = "none"
    gain: float = 1.0
    q_rest: list[float] | None = None
    link: int | str | None = None
    offset: Any = None
    psi: Callable[[NDArray[np.float64]], ArrayLike] | None = None
    jacobian: Callable[[NDArray[np.float64]], ArrayLike] | None = None

    @classmethod
    def rest_posture(cls, q: ArrayLike, gain: float = 1.0) -> Redundancy:
        return cls("rest_posture", gain, q_rest=cv.real(q, "q", "a vector of joint angles").tolist())

    @classmethod
    def joint_limits(cls, gain: float = 1.0) -> Redundancy:
        return cls("joint_limits", gain)

    @classmethod
    def manipulability(
        cls, gain: float = 1.0, link: int | str = -1, offset: ArrayLike = (0, 0, 0)
    ) -> Redundancy:
        return cls("manipulability", gain, link=link, offset=_vec3(offset, "offset"))

    @classmethod
    def callback(
        cls,
        psi: Callable[[NDArray[np.float64]], ArrayLike],
        jacobian: Callable[[NDArray[np.float64]], ArrayLike] | None = None,
    ) -> Redundancy:
        return cls("callback", psi=psi, jacobian=jacobian)

    def to_core(self, chain: Any, n: int, fld: str = "redundancy") -> dict[str, Any]:
        kind = self.kind
        if not isinstance(kind, str) or kind not in _REDUNDANCY_KINDS:
            raise cv._fail(f"{fld}.kind", f"one of {', '.join(_REDUNDANCY_KINDS)}", kind)
        if kind == "none":
            return {"kind": "none"}
        if kind == "callback":
            if not callable(self.psi):
                raise cv._fail(f"{fld}.psi", "a callable q -> psi (n,)", self.psi)
            if self.jacobian is not None and not callable(self.jacobian):
                raise cv._fail(f"{fld}.jacobian", "None or a callable q -> d psi / dq (n, n)", self.jacobian)
            return {"kind": "callback", "psi": self.psi, "jacobian": self.jacobian}
        out: dict[str, Any] = {"kind": kind, "gain": cv.scalar(self.gain, f"{fld}.gain", nonneg=True)}
        if kind == "rest_posture":
            out["q_rest"] = cv.vector(self.q_rest, n, f"{fld}.q_rest")
        elif kind == "manipulability":
            p = FeaturePoint(
                -1 if self.link is None else self.link, [0, 0, 0] if self.offset is None else self.offset
            )
            pt = p.to_core(chain, fld)
            out["link"], out["offset"] = pt["link"], pt["offset"]
        return out

    @classmethod
    def from_core(cls, d: Mapping[str, Any] | None) -> Redundancy:
        if not d:
            return cls()
        kind = str(d.get("kind", "none"))
        q_rest = d.get("q_rest")
        offset = d.get("offset")
        return cls(
            kind,
            float(d.get("gain", 1.0)),
            None if q_rest is None else [float(v) for v in q_rest],
            None if d.get("link") is None else int(d["link"]),
            None if offset is None else [float(v) for v in offset],
            d.get("psi"),
            d.get("jacobian"),
        )


def _checked_callable(
    fn: Callable[..., Any], shape: tuple[int, ...], fld: str, errors: list[BaseException]
) -> Callable[..., Any]:
    """The user's callable, given q as a numpy array, its output checked for shape and
    finiteness; the first exception it raises is also kept in ``errors`` (so that it reaches
    the caller whatever the core makes of it)."""

    def wrapped(q: Any) -> NDArray[np.float64]:
        try:
            out = np.ascontiguousarray(
                cv.array(fn(np.array(q, dtype=float)), shape, f"{fld} (its return value)")
            )
        except BaseException as e:
            if not errors:
                errors.append(e)
            raise
        return out

    wrapped.__wrapped__ = fn  # type: ignore[attr-defined]
    return wrapped


# ---------------------------------------------------------------------------------- scenario


def _default_uncertain() -> list[str]:
    return ["link_translations", "point_offsets", "camera_position", "intrinsics"]


@strict
@dataclass
class ChainScenario:
    """A complete Section IV run (see the module docs). ``estimate`` None means the controller
    knows the truth (its nominal model is the plant's). ``q0``, ``qd0`` None are zeros. The
    run integrates with RK4 at ``dt`` (s) up to ``duration`` (s).

    ``sampling`` None is the continuous-time loop (RK4 at ``dt``, the controller at every
    stage); an :class:`avservo.Sampling` runs the sampled-data loop with its camera (every
    point), encoders and actuators (one limit for all joints or one per joint), exactly as for
    the paper's scenario (``dt`` is then unused)."""

    name: str
    robot: Any
    camera: PinholeCamera
    points: list[FeaturePoint]
    estimate: ChainEstimate | None = None
    uncertain: list[str] = field(default_factory=_default_uncertain)
    base_parameters: bool = True
    gains: ChainGains = field(default_factory=ChainGains)
    bounds: ChainBounds = field(default_factory=ChainBounds)
    trajectory: list[Circle] = field(default_factory=list)
    redundancy: Redundancy = field(default_factory=Redundancy)
    q0: list[float] | None = None
    qd0: list[float] | None = None
    dt: float = 1e-3
    duration: float = 10.0
    sampling: Any = None

    def copy(self) -> ChainScenario:
        """A deep copy (edit it without touching this one); callbacks are shared, not copied."""
        memo: dict[int, Any] = {}
        r = self.redundancy
        for fn in (getattr(r, "psi", None), getattr(r, "jacobian", None)):
            if fn is not None:
                memo[id(fn)] = fn
        try:
            return copy.deepcopy(self, memo)
        except Exception:  # e.g. a generator in a field: name the field
            self.to_core()
            found = uncopyable(self)
            if found is None:
                raise
            raise cv._fail(found[0], _COPYABLE, found[1]) from None

    @property
    def dof(self) -> int:
        return len(self.robot.joints)

    def initial_image(self) -> NDArray[np.float64]:
        """Image positions (m, 2) (px) of the points at q0 (e.g. to centre the desired paths)."""
        d = self.to_core(check_trajectory=False)
        chain = self.robot
        r = np.array([chain.point(d["q0"], p["link"], p["offset"]) for p in d["points"]])
        return self.camera.project(r)

    def to_core(self, check_trajectory: bool = True) -> dict[str, Any]:
        """The validated plain-dict form handed to the Rust core (the format of
        ``_core.chain_scenario_preset``)."""
        if not isinstance(self.name, str):
            raise cv._fail("name", "a string", self.name)
        robot = _chain_to_core(self.robot, "robot")
        n = len(robot["joint_names"])
        if not isinstance(self.camera, PinholeCamera):
            raise cv._fail("camera", "an avservo.PinholeCamera", self.camera)
        points = _points_to_core(self.points, self.robot, "points")
        m = len(points)
        if 2 * m > n:
            raise ConfigError(
                f"invalid points: expected at most {n // 2} feature points for a {n}-joint arm "
                f"(2m <= n: the 2m x n image Jacobian must have full row rank), got {m} points",
                "points",
                f"at most {n // 2} feature points (2m <= n)",
            )
        est = self.estimate
        if est is None:
            est = ChainEstimate(
                copy.deepcopy(self.robot), copy.deepcopy(self.camera), copy.deepcopy(self.points)
            )
        elif not isinstance(est, ChainEstimate):
            raise cv._fail("estimate", "None or an avservo.ChainEstimate", est)
        estimate = est.to_core()
        if len(estimate["robot"]["joint_names"]) != n:
            raise cv._fail(
                "estimate.robot", f"a {n}-joint chain like the plant", f"{len(est.robot.joints)} joints"
            )
        if len(estimate["points"]) != m:
            raise cv._fail(
                "estimate.points", f"{m} points like the plant", f"{len(estimate['points'])} points"
            )
        uncertain = self.uncertain
        if (
            isinstance(uncertain, str)
            or not _is_seq(uncertain)
            or not all(isinstance(u, str) for u in uncertain)
        ):
            raise cv._fail("uncertain", "a list of quantity or group names (str)", uncertain)
        base_parameters = cv.boolean(self.base_parameters, "base_parameters")
        if not isinstance(self.gains, ChainGains):
            raise cv._fail("gains", "an avservo.ChainGains", self.gains)
        bounds = self.bounds
        if isinstance(bounds, Mapping):
            bounds = ChainBounds.from_dict(bounds)
        if not isinstance(bounds, ChainBounds):
            raise cv._fail(
                "bounds", "an avservo.ChainBounds (or a dict relative/absolute or min/max)", bounds
            )
        traj = self.trajectory
        if isinstance(traj, Circle):
            traj = [traj]
        if not _is_seq(traj) or not all(isinstance(c, Circle) for c in traj):
            raise cv._fail("trajectory", f"a list of {m} avservo.Circle (one per point)", traj)
        if check_trajectory and len(traj) != m:
            raise cv._fail("trajectory", f"{m} avservo.Circle, one per feature point", f"{len(traj)} circles")
        if not isinstance(self.redundancy, Redundancy):
            raise cv._fail("redundancy", "an avservo.Redundancy", self.redundancy)
        q0 = [0.0] * n if self.q0 is None else cv.vector(self.q0, n, "q0")
        qd0 = [0.0] * n if self.qd0 is None else cv.vector(self.qd0, n, "qd0")
        return {
            "name": self.name,
            "robot": robot,
            "camera": self.camera.to_core("camera"),
            "points": points,
            "estimate": estimate,
            "uncertain": [str(u) for u in uncertain],
            "base_parameters": base_parameters,
            "gains": self.gains.to_core(m, n),
            "bounds": bounds.to_core(),
            "trajectory": [c._to_core(f"trajectory[{i}]") for i, c in enumerate(traj)],
            "redundancy": self.redundancy.to_core(est.robot, n),
            "q0": q0,
            "qd0": qd0,
            "dt": cv.scalar(self.dt, "dt", positive=True),
            "duration": cv.scalar(self.duration, "duration", positive=True),
        }

    @classmethod
    def from_core(cls, d: Mapping[str, Any]) -> ChainScenario:
        """A scenario from its dict form (e.g. ``_core.chain_scenario_preset(name)``)."""
        name = str(d.get("name", ""))
        return cls(
            name=name,
            robot=_chain_from_core(d["robot"], name),
            camera=PinholeCamera.from_core(d["camera"]),
            points=[FeaturePoint.from_core(p) for p in d["points"]],
            estimate=ChainEstimate.from_core(d["estimate"]),
            uncertain=[str(u) for u in d.get("uncertain", [])],
            base_parameters=bool(d.get("base_parameters", True)),
            gains=ChainGains.from_core(d["gains"]),
            bounds=ChainBounds.from_core(d["bounds"]),
            trajectory=[
                Circle(
                    [float(v) for v in c["center"]], float(c["radius"]), float(c["omega"]), float(c["phase"])
                )
                for c in d["trajectory"]
            ],
            redundancy=Redundancy.from_core(d.get("redundancy")),
            q0=[float(v) for v in d["q0"]],
            qd0=[float(v) for v in d["qd0"]],
            dt=float(d["dt"]),
            duration=float(d["duration"]),
        )

    def info(self) -> dict[str, Any]:
        """The controller's parameterisation without running: names of theta_d, theta_k,
        theta_z and of the uncertain quantities, initial estimates, bounds, true values, and the
        gain matrices as the controller uses them (``gains``: kp, kv, l_d, l_k, l_z, k_s, with
        L_k and L_z after ``scale_by_estimate``; ``alpha``)."""
        return dict(_core_fn("chain_scenario_info")(self.to_core()))


# ------------------------------------------------------------------------------------ result

#: Array fields of ChainResult (time along axis 0).
CHAIN_ARRAY_FIELDS = (
    "t", "q", "qd", "x", "xdot", "x_d", "u", "z", "z_hat", "s", "theta_d", "theta_k", "theta_z", "V",
)  # fmt: skip

_INFO_KEYS = (
    "theta_d_names", "theta_k_names", "theta_z_names", "quantity_names", "theta_d0", "theta_k0",
    "theta_z0", "theta_z_min", "theta_z_max", "theta_d_true", "theta_k_true", "theta_z_true",
)  # fmt: skip


@dataclass(eq=False, repr=False)
class ChainResult:
    """One row per recorded step. Shapes (T rows, n joints, m points): ``t`` (T,) s; ``q``,
    ``qd`` (T, n); ``x``, ``x_d`` (T, m, 2) px (actual and desired image points); ``xdot`` (T, m,
    2) px/s; ``u`` (T, n) N m; ``z``, ``z_hat`` (T, m) true and estimated depths, m; ``s`` (T, n)
    the sliding vector; estimates ``theta_d``, ``theta_k``, ``theta_z``; ``V`` (T,) the Lyapunov
    function (46). ``names`` and ``truth`` hold the parameter labels and true values by key
    (``theta_d``, ``theta_k``, ``theta_z``; ``names["quantities"]`` the uncertain quantities),
    ``initial`` the initial estimates, ``theta_z_min``/``theta_z_max`` the projection bounds.
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    x: NDArray[np.float64]
    xdot: NDArray[np.float64]
    x_d: NDArray[np.float64]
    u: NDArray[np.float64]
    z: NDArray[np.float64]
    z_hat: NDArray[np.float64]
    s: NDArray[np.float64]
    theta_d: NDArray[np.float64]
    theta_k: NDArray[np.float64]
    theta_z: NDArray[np.float64]
    V: NDArray[np.float64]
    names: dict[str, list[str]] = field(default_factory=dict)
    truth: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    initial: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    theta_z_min: NDArray[np.float64] | None = None
    theta_z_max: NDArray[np.float64] | None = None
    scenario: ChainScenario | None = None
    wall_time: float = float("nan")
    #: The controller that ran ("paper", "no_adaptation", "fixed_depth").
    controller: str = "paper"
    #: Sampled-data runs only (None otherwise), one row per control update: what the controller
    #: measured (``x_meas``, ``xdot_meas`` (T, m, 2), ``q_meas``, ``qd_meas`` (T, n)), the
    #: commanded torque before the actuator limits ``u_cmd`` (T, n; ``u`` is the applied one),
    #: and ``saturation`` (n,) the fraction of updates in which each joint was clipped.
    x_meas: NDArray[np.float64] | None = None
    xdot_meas: NDArray[np.float64] | None = None
    q_meas: NDArray[np.float64] | None = None
    qd_meas: NDArray[np.float64] | None = None
    u_cmd: NDArray[np.float64] | None = None
    saturation: NDArray[np.float64] | None = None

    @classmethod
    def _from_sampled(
        cls, d: Mapping[str, Any], sc: ChainScenario, wall: float, controller: str
    ) -> ChainResult:
        """From the arrays of a sampled-data run (image arrays with 2m columns)."""
        t = np.asarray(d["t"], dtype=float)
        rows = len(t)

        def img(key: str) -> NDArray[np.float64]:
            a = np.asarray(d[key], dtype=float)
            return a.reshape(rows, -1, 2) if rows else a.reshape(0, len(sc.points), 2)

        core = {k: d[k] for k in ("t", "q", "qd", "u", "z", "z_hat", "s", "theta_d", "theta_k", "theta_z")}
        core.update({k: img(k) for k in ("x", "xdot", "x_d")})
        core["V"] = d["lyapunov"] if len(d["lyapunov"]) else np.full(rows, np.nan)
        res = cls._from_core({**d, **core}, sc, wall)
        res.controller = controller
        res.x_meas, res.xdot_meas = img("x_meas"), img("xdot_meas")
        for k in ("q_meas", "qd_meas", "u_cmd", "saturation"):
            setattr(res, k, np.asarray(d[k], dtype=float))
        return res

    @classmethod
    def _from_core(cls, d: Mapping[str, Any], sc: ChainScenario | None, wall: float) -> ChainResult:
        arrays = {k: np.asarray(d[k], dtype=float) for k in CHAIN_ARRAY_FIELDS}
        names = {
            "theta_d": list(d.get("theta_d_names", [])),
            "theta_k": list(d.get("theta_k_names", [])),
            "theta_z": list(d.get("theta_z_names", [])),
            "quantities": list(d.get("quantity_names", [])),
        }

        def vec(key: str) -> NDArray[np.float64]:
            return np.asarray(d.get(key, []), dtype=float)

        truth = {k: vec(f"{k}_true") for k in ("theta_d", "theta_k", "theta_z")}
        initial = {k: vec(f"{k}0") for k in ("theta_d", "theta_k", "theta_z")}
        tz_min = vec("theta_z_min") if "theta_z_min" in d else None
        tz_max = vec("theta_z_max") if "theta_z_max" in d else None
        return cls(**arrays, names=names, truth=truth, initial=initial, theta_z_min=tz_min,
                   theta_z_max=tz_max, scenario=sc, wall_time=wall)  # fmt: skip

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def n_points(self) -> int:
        return int(self.x.shape[1]) if self.x.ndim == 3 else 0

    @property
    def name(self) -> str:
        return self.scenario.name if self.scenario is not None else ""

    def image_error(self) -> NDArray[np.float64]:
        """|x_i - x_d,i| (T, m) (px), the pixel distance of every point from its desired one."""
        return np.linalg.norm(self.x - self.x_d, axis=2)

    def max_error_after(self, t: float) -> NDArray[np.float64]:
        """Largest image error (m,) (px) of every point over the rows with time >= t (NaN if
        there are none)."""
        e = self.image_error()[self.t >= t]
        if not len(e):
            return np.full(self.n_points, np.nan)
        return e.max(axis=0)

    def lyapunov_increase(self) -> float:
        """The largest increase V(t_k+1) - V(t_k) relative to max(V(0), tiny) (<= 0 when V never
        increases)."""
        if len(self.V) < 2:
            return 0.0
        return float(np.diff(self.V).max() / max(abs(float(self.V[0])), 1e-300))

    def arrays(self) -> dict[str, NDArray[np.float64]]:
        return {k: getattr(self, k) for k in CHAIN_ARRAY_FIELDS}

    def summary(self) -> dict[str, Any]:
        """Final image error and peak error after 1 s per point (px), peak |u| (N m), the
        largest relative increase of V, wall time (s)."""
        e = self.image_error()
        empty = not len(e)
        return {
            "final_error_px": np.full(self.n_points, np.nan) if empty else e[-1],
            "max_error_after_1s_px": self.max_error_after(1.0),
            "peak_torque_Nm": float("nan") if empty else float(np.abs(self.u).max()),
            "V_max_relative_increase": self.lyapunov_increase(),
            "wall_time_s": float(self.wall_time),
        }

    def save_npz(self, path: str | PathLike[str]) -> None:
        """Every array field, the true values (``true_theta_*``) and initial estimates."""
        extra = {f"true_{k}": v for k, v in self.truth.items()}
        extra.update({f"{k}0": v for k, v in self.initial.items()})
        np.savez(path, **self.arrays(), **extra)

    def __eq__(self, other: object) -> bool:
        """Bitwise equality of every array field."""
        if not isinstance(other, ChainResult):
            return NotImplemented
        a, b = self.arrays(), other.arrays()
        return all(a[k].shape == b[k].shape and np.array_equal(a[k], b[k], equal_nan=True) for k in a)

    def __repr__(self) -> str:
        n = len(self)
        span = f"t = {self.t[0]:g}..{self.t[-1]:g} s" if n else "empty"
        m = self.n_points
        fin = ", ".join(f"{v:.3g}" for v in self.image_error()[-1]) if n else ""
        dims = f"n={self.q.shape[1] if self.q.ndim == 2 else 0}, m={m}"
        sizes = ", ".join(f"{k} {getattr(self, k).shape[-1]}" for k in ("theta_d", "theta_k", "theta_z"))
        return (
            f"ChainResult({self.name!r}: {n} rows, {span}, {dims}, {sizes}; "
            f"final image error [{fin}] px; wall {self.wall_time:.3g} s)"
        )


# -------------------------------------------------------------------------------------- runs


def _run_dict(sc: ChainScenario, errors: list[BaseException]) -> dict[str, Any]:
    d = sc.to_core()
    r = d["redundancy"]
    if r["kind"] == "callback":
        n = len(d["q0"])
        r["psi"] = _checked_callable(r["psi"], (n,), "redundancy.psi", errors)
        if r["jacobian"] is not None:
            r["jacobian"] = _checked_callable(r["jacobian"], (n, n), "redundancy.jacobian", errors)
    return d


def simulate_chain(
    scenario: ChainScenario, record_every: int = 1, controller: Any = "paper", check_stiffness: bool = True
) -> ChainResult:
    """Runs a :class:`ChainScenario` in the Rust core (RK4 at ``scenario.dt``, the controller
    evaluated at every stage), recording the state at t = 0 and after every ``record_every``-th
    step. The GIL is released during the run (a callback re-acquires it).

    With ``scenario.sampling`` set, the sampled-data loop runs instead (one row per control
    update; ``record_every`` must then be 1), and ``controller`` may also be "no_adaptation",
    "fixed_depth" or a baseline by name ("ibvs", "ibvs_estimated_depth", "ibvs_fixed_depth",
    "ibvs_pd_gravity", "computed_torque") or as an object (:class:`avservo.IBVS`,
    :class:`avservo.ComputedTorque`), for m points (see :mod:`avservo.baselines`).

    ``check_stiffness``: see :func:`avservo.simulate` (the closed loop's fastest mode at t = 0
    against the integrator's or the control period's stability limit, before the first step).

    Raises :class:`avservo.ConfigError` for a bad value (before running) and
    :class:`avservo.DivergenceError` if the run diverges (its ``partial`` is the
    :class:`ChainResult` of the rows recorded before). An exception raised by a
    :meth:`Redundancy.callback` function propagates unchanged.
    """
    if not isinstance(scenario, ChainScenario):
        raise cv._fail("scenario", "an avservo.ChainScenario (e.g. avservo.scenario('ur5'))", scenario)
    every = cv.integer(record_every, "record_every", lo=1, hi=cv.MAX_RECORD_EVERY)
    if not isinstance(check_stiffness, (bool, np.bool_)):
        raise cv._fail("check_stiffness", "True or False", check_stiffness)
    sc = scenario.copy()
    if sc.sampling is not None:
        return _simulate_chain_sampled(sc, record_every, controller, bool(check_stiffness))
    if controller != "paper":
        raise cv._fail(
            "controller",
            "'paper' in the continuous-time mode (set scenario.sampling for the variants)",
            controller,
        )
    callback_errors: list[BaseException] = []
    d = _run_dict(sc, callback_errors)
    report = _stiffness_first(sc, controller, bool(check_stiffness))
    run = _core_fn("chain_simulate")
    t0 = time.perf_counter()
    try:
        out = run(d, every)
    except BaseException as e:
        if callback_errors and e is not callback_errors[0]:
            raise callback_errors[0] from None  # the callback's own exception, not the core's
        if isinstance(e, DivergenceError):
            _explain(e, sc, controller, report)
            if isinstance(e.partial, Mapping):
                e.partial = ChainResult._from_core(e.partial, sc, time.perf_counter() - t0)
        raise
    return ChainResult._from_core(out, sc, time.perf_counter() - t0)


def _stiffness_first(sc: ChainScenario, controller: str, check: bool) -> Any:
    from .simulate import _stiffness_first as first

    return first(sc, controller, check)


def _explain(e: DivergenceError, sc: ChainScenario, controller: str, report: Any) -> None:
    from .simulate import _explain as explain

    explain(e, sc, controller, report)


def _simulate_chain_sampled(
    sc: ChainScenario, record_every: int, controller: Any, check_stiffness: bool = True
) -> ChainResult:
    from .baselines import BASELINE_NAMES, IBVS, ComputedTorque, baseline_by_name
    from .sampling import Sampling
    from .simulate import ADAPTIVE_VARIANTS

    if not isinstance(sc.sampling, Sampling):
        raise cv._fail("sampling", "None or an avservo.Sampling", sc.sampling)
    if record_every != 1:
        raise cv._fail(
            "record_every", "1 in the sampled-data mode (one row per control update)", record_every
        )
    if isinstance(controller, str) and controller in BASELINE_NAMES:
        controller = baseline_by_name(controller)
    if isinstance(controller, IBVS):
        name, fn, arg = controller.name, "chain_simulate_ibvs", controller._to_core_chain(sc)
    elif isinstance(controller, ComputedTorque):
        name, fn, arg = controller.name, "chain_simulate_computed_torque", controller._to_core_chain(sc)
    elif isinstance(controller, str) and controller in ADAPTIVE_VARIANTS:
        name, fn, arg = controller, "chain_simulate_sampled", ADAPTIVE_VARIANTS[controller]
    else:
        names = sorted([*ADAPTIVE_VARIANTS, *BASELINE_NAMES])
        expected = f"one of {names}, an avservo.IBVS or an avservo.ComputedTorque"
        raise cv._fail("controller", expected, controller)
    samp = sc.sampling._to_core()
    callback_errors: list[BaseException] = []
    d = _run_dict(sc, callback_errors)
    report = _stiffness_first(sc, controller, check_stiffness)
    run = _core_fn(fn)
    from .simulate import _rendered

    rendered = _rendered(sc, fn == "chain_simulate_sampled")
    t0 = time.perf_counter()
    try:
        if rendered:
            from .rendered import run_with_frames

            out, log = run_with_frames(sc, lambda src: run(d, samp, arg, src))
        else:
            out, log = run(d, samp, arg), None
    except BaseException as e:
        if callback_errors and e is not callback_errors[0]:
            raise callback_errors[0] from None
        if isinstance(e, DivergenceError):
            _explain(e, sc, controller, report)
            if isinstance(e.partial, Mapping):
                e.partial = ChainResult._from_sampled(e.partial, sc, time.perf_counter() - t0, name)
                if rendered:
                    e.partial.detections = e.detections  # type: ignore[attr-defined]
        raise
    res = ChainResult._from_sampled(out, sc, time.perf_counter() - t0, name)
    if rendered:
        res.detections = log  # type: ignore[attr-defined]
    return res


class ChainController:
    """The Section IV controller on its own, for driving any plant (a physics engine, a real arm)
    at a fixed rate from measurements: joint angles and velocities, and the m image points and
    their velocities (``x``, ``xdot`` of shape (m, 2) or 2m numbers).

    It is built from a :class:`ChainScenario`'s controller side only (the estimate's nominal
    model, what is uncertain and its initial values, gains, bounds, paths, null-space objective);
    the scenario's plant fields are not used by it. ``evaluate`` is a pure function of the
    measurement and given estimates; ``step`` evaluates at the controller's own estimates and
    advances them by one explicit Euler step of length ``dt`` (then clips theta_z into its
    bounds): hold the returned torque over the period. Both return a dict with ``u``, the rates,
    ``qd_r``, ``qdd_r``, ``s``, ``z_hat``, ``x_d``, ``dx``, ``dxd``.
    """

    def __init__(self, scenario: ChainScenario) -> None:
        if not isinstance(scenario, ChainScenario):
            raise cv._fail("scenario", "an avservo.ChainScenario", scenario)
        self._errors: list[BaseException] = []
        d = _run_dict(scenario.copy(), self._errors)
        self._m = len(d["points"])
        self._n = len(d["q0"])
        self._inner = _core_fn("ChainController")(d)

    def _image(self, v: ArrayLike, fld: str) -> list[float]:
        expected = f"{self._m} image points ({self._m} x 2 or {2 * self._m} numbers, px)"
        a = cv.real(v, fld, expected)
        if a.shape == (self._m, 2):
            a = a.reshape(-1)
        return cv.array(a, (2 * self._m,), fld, expected).tolist()

    def _call(self, f: Callable[..., Any], *args: Any) -> dict[str, NDArray[np.float64]]:
        try:
            return f(*args)
        except BaseException as e:
            if self._errors and e is not self._errors[0]:
                raise self._errors.pop(0) from None
            raise

    @property
    def estimates(self) -> dict[str, NDArray[np.float64]]:
        """The current estimates theta_d, theta_k, theta_z."""
        return self._inner.estimates()

    def evaluate(
        self,
        t: float,
        q: ArrayLike,
        qd: ArrayLike,
        x: ArrayLike,
        xdot: ArrayLike,
        theta_d: ArrayLike,
        theta_k: ArrayLike,
        theta_z: ArrayLike,
    ) -> dict[str, NDArray[np.float64]]:
        """Torque and estimate rates at the measurement and the given estimates."""
        return self._call(
            self._inner.evaluate,
            cv.scalar(t, "t"),
            cv.vector(q, self._n, "q"),
            cv.vector(qd, self._n, "qd"),
            self._image(x, "x"),
            self._image(xdot, "xdot"),
            cv.vector(theta_d, None, "theta_d"),
            cv.vector(theta_k, None, "theta_k"),
            cv.vector(theta_z, None, "theta_z"),
        )

    def step(
        self, t: float, q: ArrayLike, qd: ArrayLike, x: ArrayLike, xdot: ArrayLike, dt: float
    ) -> dict[str, NDArray[np.float64]]:
        """Evaluates at the own estimates, then advances them by dt (s)."""
        return self._call(
            self._inner.step,
            cv.scalar(t, "t"),
            cv.vector(q, self._n, "q"),
            cv.vector(qd, self._n, "qd"),
            self._image(x, "x"),
            self._image(xdot, "xdot"),
            cv.scalar(dt, "dt", positive=True),
        )


# ----------------------------------------------------------------------------------- presets


def scenarios() -> list[str]:
    """Names accepted by :func:`scenario`: ``"paper"`` (the Section V scenario of
    :func:`avservo.paper_scenario`) and the Section IV chain presets of the core."""
    return ["paper", *[str(n) for n in _core_fn("chain_scenario_names")()]]


def scenario(name: str) -> Any:
    """A fresh scenario by name: ``"paper"`` gives :func:`avservo.paper_scenario` (an
    :class:`avservo.Scenario`), every other name of :func:`scenarios` a
    :class:`ChainScenario`."""
    names = scenarios()
    if not isinstance(name, str) or name not in names:
        raise cv._fail("name", f"one of {', '.join(names)}", name)
    if name == "paper":
        from .scenario import paper_scenario

        return paper_scenario()
    sc = ChainScenario.from_core(_core_fn("chain_scenario_preset")(name))
    _name_frames(sc)
    return sc


def _name_frames(sc: ChainScenario) -> None:
    """Gives a preset's chains the named frames (``"flange"``) of the matching chain preset of
    :mod:`avservo.chain`, so that points can be named by frame."""
    from . import chain as ch

    make = {"paper": ch.paper_arm, "puma560": ch.puma560, "ur5": ch.ur5}.get(sc.name.split("-")[0])
    if make is None:
        return
    ref = make()
    for robot in (sc.robot, sc.estimate.robot if sc.estimate is not None else None):
        if robot is not None and robot.joint_names == ref.joint_names:
            robot.frames = copy.deepcopy(ref.frames)
            robot.name = ref.name

"""Section IV of the paper (eqs. 32-46): the configuration of a chain scenario, plain
dataclasses that users read, print, copy and edit.

An :class:`avservo.Scenario` whose ``robot`` is an :class:`avservo.SerialChain` holds the true
plant (the chain, a :class:`PinholeCamera`, the :class:`FeaturePoint` s on the robot), the
controller's side (:class:`ChainEstimate`: its nominal chain and camera, the initial values of
the quantities it treats as ``uncertain``), the gains (:class:`ChainGains`), the projection
bounds (:class:`ChainBounds`), one :class:`avservo.Circle` per point in the image, the
null-space objective (:class:`Redundancy`), the initial state and the integration.
:func:`avservo.simulate` runs it and returns an :class:`avservo.SimResult`.

    >>> import avservo
    >>> sc = avservo.scenario("ur5-triangle")                 # doctest: +SKIP
    >>> sc.duration = 2.0                                     # doctest: +SKIP
    >>> res = avservo.simulate(sc)                            # doctest: +SKIP
    >>> res.point_errors.shape                                # doctest: +SKIP
    (2001, 3)

Everything is validated when a run starts (:meth:`avservo.Scenario.to_core`): Python-side forms
(types, lengths, shapes) here, the rest (ranks, bounds keeping every depth estimate positive,
positive definiteness of the gains of the adapted parameters) by the core; both raise
:class:`avservo.ConfigError` naming the field.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _convert as cv
from . import ranges as rg
from ._errors import ConfigError
from ._strict import field_names, strict, suggestion

if TYPE_CHECKING:  # pragma: no cover
    from .chain import SerialChain

__all__ = [
    "ChainBounds",
    "ChainEstimate",
    "ChainGains",
    "FeaturePoint",
    "PinholeCamera",
    "Redundancy",
    "UNCERTAIN_GROUPS",
]

#: Group names accepted in :attr:`avservo.Scenario.uncertain` (single names are listed there).
UNCERTAIN_GROUPS = (
    "link_translations",
    "point_offsets",
    "camera_position",
    "camera_rotation",
    "scale_factors",
    "principal_point",
    "intrinsics",
)

#: The null-space objectives, and the fields of :class:`Redundancy` besides ``gain`` each reads
#: (the others must stay None: they would have no effect).
_REDUNDANCY_FIELDS = {
    "none": (),
    "rest_posture": ("q_rest",),
    "joint_limits": (),
    "manipulability": ("link", "offset"),
    "callback": ("psi", "jacobian"),
}
_REDUNDANCY_KINDS = tuple(_REDUNDANCY_FIELDS)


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


def _vec3(value: Any, fld: str, within: rg.Range | None = None) -> list[float]:
    return cv.vector(value, 3, fld, expected="3 numbers", within=within)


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
            if not isinstance(item.name, str):
                raise cv._fail(f"{fld}.{attr}[{i}].name", "a string", item.name)
            for name, form in forms.items():
                cv.real(getattr(item, name), f"{fld}.{attr}[{i}].{name}", form)
    cv.real(chain.gravity_acceleration, f"{fld}.gravity_acceleration", "3 numbers")
    for name in ("name", "base_link"):
        if not isinstance(getattr(chain, name), str):
            raise cv._fail(f"{fld}.{name}", "a string", getattr(chain, name))
    frames = chain.frames
    if not isinstance(frames, Mapping):
        raise cv._fail(f"{fld}.frames", "a dict {name: (link index, 4x4 pose)}", frames)
    n = len(chain.joints)
    for key, v in frames.items():
        where = f"{fld}.frames[{key!r}]"
        expected = f"(link index in [0, {n}), 4x4 pose in that link's frame)"
        if not isinstance(key, str) or not isinstance(v, (tuple, list)) or len(v) != 2:
            raise cv._fail(where, expected, v)
        li = v[0]
        if isinstance(li, (bool, np.bool_)) or not isinstance(li, (int, np.integer)) or not 0 <= int(li) < n:
            raise cv._fail(where, expected, v)
        cv.array(v[1], (4, 4), where, "a 4x4 pose", within=rg.POSITION)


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

    def _points(self, points: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], Any]:
        """The points (k, 3), finite, in the camera frame (k, 3), and how to name point i."""
        expected = "a point (3 numbers) or an array of shape (k, 3) of finite numbers"
        r = cv.real(points, "points", expected)
        one = r.ndim == 1
        r = np.atleast_2d(r)
        if r.ndim != 2 or r.shape[1] != 3:
            raise cv._fail("points", expected, f"shape {r.shape}")
        if not np.all(np.isfinite(r)):
            i = int(np.nonzero(~np.isfinite(r).all(axis=1))[0][0])
            raise cv._fail("points" if one else f"points[{i}]", expected, r[i].tolist())
        c = self.to_core()
        with np.errstate(all="ignore"):
            cam = (r - np.asarray(c["position"])) @ np.asarray(c["rotation"])
        return r, cam, (lambda i: "points" if one else f"points[{i}]")

    def depth(self, points: ArrayLike) -> NDArray[np.float64]:
        """Depths z (k,) (m) of points (k, 3) in the base frame."""
        r, c, name = self._points(points)
        bad = np.nonzero(~np.isfinite(c[:, 2]))[0]
        if bad.size:
            raise cv._fail(name(int(bad[0])), "a point whose depth is finite", r[bad[0]].tolist())
        return c[:, 2]

    def project(self, points: ArrayLike) -> NDArray[np.float64]:
        """Image coordinates (k, 2) (px) of points (k, 3) (m, base frame); a single 3-vector
        gives shape (1, 2). A point at or behind the optical centre (depth <= 0), or one whose
        image overflows, raises :class:`avservo.ConfigError` (a ValueError) naming it
        (``points[i]``)."""
        r, c, name = self._points(points)
        behind = np.nonzero(~(c[:, 2] > 0))[0]
        if behind.size:
            i = int(behind[0])
            raise cv._fail(
                name(i),
                "a point in front of the camera (depth > 0 along its optical axis)",
                r[i].tolist(),
                f"depth {c[i, 2]:.6g} m",
            )
        d = self.to_core()
        with np.errstate(all="ignore"):
            out = np.column_stack(
                [d["alpha_x"] * c[:, 0] / c[:, 2] + d["u0"], d["alpha_y"] * c[:, 1] / c[:, 2] + d["v0"]]
            )
        bad = np.nonzero(~np.isfinite(out).all(axis=1))[0]
        if bad.size:
            i = int(bad[0])
            expected = "a point whose image is finite (not too close to the optical centre)"
            raise cv._fail(name(i), expected, r[i].tolist())
        return out

    def to_core(self, fld: str = "camera") -> dict[str, Any]:
        rot = cv.array(self.rotation, (3, 3), f"{fld}.rotation", "a 3x3 rotation matrix")
        if (
            np.abs(rot).max() > 1 + 1e-9
            or np.abs(rot.T @ rot - np.eye(3)).max() > 1e-9
            or np.linalg.det(rot) < 0
        ):
            raise cv._fail(f"{fld}.rotation", "a rotation matrix (orthonormal, det +1)", rot.tolist())
        return {
            "rotation": rot.tolist(),
            "position": _vec3(self.position, f"{fld}.position", rg.POSITION),
            "alpha_x": cv.scalar(self.alpha_x, f"{fld}.alpha_x", positive=True, within=rg.FOCAL),
            "alpha_y": cv.scalar(self.alpha_y, f"{fld}.alpha_y", positive=True, within=rg.FOCAL),
            "u0": cv.scalar(self.u0, f"{fld}.u0", within=rg.PIXEL),
            "v0": cv.scalar(self.v0, f"{fld}.v0", within=rg.PIXEL),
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
        off = _vec3(self.offset, f"{fld}.offset", rg.POSITION)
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


def _gain_to_core(
    value: Any, n: int | None, fld: str, zero_ok: bool = False
) -> float | list[float] | list[list[float]]:
    """A gain as a float (times I), a diagonal list or a matrix; ``n`` checks the size when
    known. Every nonzero entry is within :data:`avservo.ranges.GAIN` in magnitude, and so is
    the number (0 too when ``zero_ok``: off)."""
    size = f"{n} " if n is not None else ""
    nn = f"{n}x{n}" if n is not None else "square"
    expected = f"a number (times I), a list of {size}diagonal entries or a {nn} matrix"
    expected += f", its entries {rg.GAIN.text()} in magnitude" + (" (0: off)" if zero_ok else "")
    a = cv.real(value, fld, expected)
    if not np.all(np.isfinite(a)) or not rg.GAIN.contains_magnitudes(a):
        raise cv._fail(fld, expected, value)
    if a.ndim == 0 and not (rg.GAIN.contains(a) or zero_ok and float(a) == 0):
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
    #: The schedule of L_k and L_z, as :attr:`avservo.Gains.ramp`.
    ramp: Any = None
    #: The depth law's regressor velocity, as :attr:`avservo.Gains.depth_velocity`.
    depth_velocity: str = "measured"

    def to_core(self, m: int, n: int, prefix: str = "gains") -> dict[str, Any]:
        scale = cv.boolean(self.scale_by_estimate, f"{prefix}.scale_by_estimate")
        return {
            "kp": _gain_to_core(self.kp, 2 * m, f"{prefix}.kp"),
            "kv": _gain_to_core(self.kv, 2 * m, f"{prefix}.kv"),
            "alpha": cv.scalar(self.alpha, f"{prefix}.alpha", positive=True, within=rg.GAIN),
            "l_d": _gain_to_core(self.l_d, None, f"{prefix}.l_d"),
            "l_k": _gain_to_core(self.l_k, None, f"{prefix}.l_k"),
            "l_z": _gain_to_core(self.l_z, None, f"{prefix}.l_z"),
            "k_s": _gain_to_core(self.k_s, n, f"{prefix}.k_s", zero_ok=True),
            "scale_by_estimate": scale,
            "ramp": cv.ramp(self.ramp, f"{prefix}.ramp"),
            "depth_desired": cv.depth_velocity(self.depth_velocity, f"{prefix}.depth_velocity"),
        }

    @classmethod
    def design(cls, scenario: Any, **options: Any) -> ChainGains:
        """Gains designed for the loop a chain ``scenario`` will run: :func:`avservo.design_gains`
        (see there for the rule and the ``options``)."""
        from .design.gains import design_gains

        if not getattr(scenario, "is_chain", False):
            raise cv._fail(
                "scenario",
                "a chain avservo.Scenario (avservo.design_gains(sc) designs the paper arm's Gains)",
                scenario,
            )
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
            None if tuple(d.get("ramp", (0.0, 0.0, 1.0))) == (0.0, 0.0, 1.0) else tuple(d["ramp"]),
            "desired" if d.get("depth_desired", False) else "measured",
        )


@strict
@dataclass
class ChainBounds:
    """Projection bounds of theta_z (eq. 24 for every point): either relative to the initial
    estimate, ``theta_z(0) +- max(relative |theta_z(0)|, absolute)`` (``min``/``max`` None), or
    explicit ``min``, ``max`` lists (one entry per theta_z, see ``SimResult.parameter_names``). The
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
            form = "a list of numbers, one per theta_z"
            for name in ("min", "max"):  # each given one's form first
                v = getattr(self, name)
                if v is not None and cv.real(v, f"{fld}.{name}", form).ndim != 1:
                    raise cv._fail(f"{fld}.{name}", form, v)
            for name in ("relative", "absolute"):  # a set one would be ignored: refuse it
                v = getattr(self, name)
                if v is not None:
                    raise cv._fail(f"{fld}.{name}", "None with explicit min and max (the box is min..max)", v)
            if self.min is None or self.max is None:
                raise cv._fail(fld, "both min and max (explicit bounds) or neither", self)
            lo = cv.real(self.min, f"{fld}.min", form)
            if lo.ndim != 1 or not lo.size:
                raise cv._fail(f"{fld}.min", form, self.min)
            hi = cv.real(self.max, f"{fld}.max", f"a list of {lo.size} numbers like min")
            if hi.shape != lo.shape:
                raise cv._fail(f"{fld}.max", f"a list of {lo.size} numbers like min", self.max)
            lo_l = cv.vector(lo, lo.size, f"{fld}.min", within=rg.PARAMETER)
            hi_l = cv.vector(hi, lo.size, f"{fld}.max", within=rg.PARAMETER)
            for i, (a, b) in enumerate(zip(lo_l, hi_l, strict=True)):
                if not a < b:
                    raise cv._fail(f"{fld}.min[{i}]", f"less than max[{i}] = {b}", a)
            return {"min": lo_l, "max": hi_l}
        r = (
            0.0
            if self.relative is None
            else cv.scalar(self.relative, f"{fld}.relative", nonneg=True, within=rg.PARAMETER)
        )
        a = (
            0.0
            if self.absolute is None
            else cv.scalar(self.absolute, f"{fld}.absolute", nonneg=True, within=rg.PARAMETER)
        )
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
        if "min" in d or "max" in d:  # explicit bounds: no relative ones unless given (refused)
            return cls(**{"relative": None, "absolute": None, **d})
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
    (standard or base parameters, as ``Scenario.base_parameters`` says)."""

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
            initial[k] = cv.scalar(v, f"{fld}.initial[{k!r}]", within=rg.PARAMETER)
        td = self.theta_d
        if isinstance(td, str):
            if td not in ("zero", "nominal"):
                raise cv._fail(f"{fld}.theta_d", "'zero', 'nominal' or a list of numbers", td)
        else:
            expected = "'zero', 'nominal' or a list of numbers"
            a = cv.real(td, f"{fld}.theta_d", expected)
            if a.ndim != 1 or not a.size:
                raise cv._fail(f"{fld}.theta_d", expected, td)
            td = cv.vector(a, a.size, f"{fld}.theta_d", within=rg.PARAMETER)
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

    ``max_speed`` (rad/s, None: no limit) limits the null-space motion ``nu = (I - Jhat^+ Jhat)
    psi`` softly: qd_r's null-space term becomes ``nu / sqrt(1 + |nu|^2 / max_speed^2)``, whose
    norm stays below ``max_speed`` (psi is scaled by that factor, so the term stays in the null
    space of Jhat and qdd_r stays its exact derivative; V (46) decreases as without it).
    :func:`avservo.design_redundancy` designs ``gain`` and ``max_speed`` for a scenario.
    """

    kind: str = "none"
    gain: float = 1.0
    q_rest: list[float] | None = None
    link: int | str | None = None
    offset: Any = None
    psi: Callable[[NDArray[np.float64]], ArrayLike] | None = None
    jacobian: Callable[[NDArray[np.float64]], ArrayLike] | None = None
    max_speed: float | None = None

    @classmethod
    def rest_posture(cls, q: ArrayLike, gain: float = 1.0, max_speed: float | None = None) -> Redundancy:
        q_rest = cv.real(q, "q", "a vector of joint angles").tolist()
        return cls("rest_posture", gain, q_rest=q_rest, max_speed=max_speed)

    @classmethod
    def joint_limits(cls, gain: float = 1.0, max_speed: float | None = None) -> Redundancy:
        return cls("joint_limits", gain, max_speed=max_speed)

    @classmethod
    def manipulability(
        cls,
        gain: float = 1.0,
        link: int | str = -1,
        offset: ArrayLike = (0, 0, 0),
        max_speed: float | None = None,
    ) -> Redundancy:
        return cls("manipulability", gain, link=link, offset=_vec3(offset, "offset"), max_speed=max_speed)

    @classmethod
    def callback(
        cls,
        psi: Callable[[NDArray[np.float64]], ArrayLike],
        jacobian: Callable[[NDArray[np.float64]], ArrayLike] | None = None,
        max_speed: float | None = None,
    ) -> Redundancy:
        return cls("callback", psi=psi, jacobian=jacobian, max_speed=max_speed)

    def to_core(self, chain: Any, n: int, fld: str = "redundancy") -> dict[str, Any]:
        kind = self.kind
        if not isinstance(kind, str) or kind not in _REDUNDANCY_KINDS:
            raise cv._fail(f"{fld}.kind", f"one of {', '.join(_REDUNDANCY_KINDS)}", kind)
        gain = cv.scalar(self.gain, f"{fld}.gain", nonneg=True)  # checked even when unused
        if gain != 0 and not rg.GAIN.contains(np.float64(gain)):
            raise cv._fail(f"{fld}.gain", f"a number >= 0, 0 or {rg.GAIN.text()}", self.gain)
        for name in ("q_rest", "link", "offset", "psi", "jacobian"):
            v = getattr(self, name)
            if v is not None and name not in _REDUNDANCY_FIELDS[kind]:
                raise cv._fail(f"{fld}.{name}", "None", v, f"it has no effect with {fld}.kind = {kind!r}")
        speed = None
        if self.max_speed is not None:
            if kind == "none":  # it would limit nothing: refused rather than ignored
                raise cv._fail(
                    f"{fld}.max_speed", "None without a null-space objective (kind 'none')", self.max_speed
                )
            speed = cv.scalar(self.max_speed, f"{fld}.max_speed", positive=True, within=rg.SPEED)
        if kind == "none":
            return {"kind": "none"}
        if kind == "callback":
            if not callable(self.psi):
                raise cv._fail(f"{fld}.psi", "a callable q -> psi (n,)", self.psi)
            if self.jacobian is not None and not callable(self.jacobian):
                raise cv._fail(f"{fld}.jacobian", "None or a callable q -> d psi / dq (n, n)", self.jacobian)
            out: dict[str, Any] = {"kind": "callback", "psi": self.psi, "jacobian": self.jacobian}
        else:
            out = {"kind": kind, "gain": gain}
        if kind == "rest_posture":
            out["q_rest"] = cv.vector(self.q_rest, n, f"{fld}.q_rest", within=rg.ANGLE)
        elif kind == "manipulability":
            p = FeaturePoint(
                -1 if self.link is None else self.link, [0, 0, 0] if self.offset is None else self.offset
            )
            pt = p.to_core(chain, fld)
            out["link"], out["offset"] = pt["link"], pt["offset"]
        if speed is not None:  # absent: no limit (as the core writes it)
            out["max_speed"] = speed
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
            None if d.get("max_speed") is None else float(d["max_speed"]),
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

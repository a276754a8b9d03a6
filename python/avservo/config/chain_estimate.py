"""The controller's side of a chain scenario (:class:`ChainEstimate`: its nominal chain, camera
and points and the initial values of its uncertain quantities), and the chain's validated
dict form by the user's path."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import _convert as cv
from .. import ranges as rg
from .._errors import ConfigError
from .._strict import strict
from ..models.chain import SerialChain
from ..models.parts import Joint, Link
from ..models.pinhole import FeaturePoint, PinholeCamera, _points_to_core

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
    if not isinstance(chain, SerialChain):
        raise cv._fail(fld, "an avservo.SerialChain (e.g. avservo.ur5())", chain)
    _check_chain_numbers(chain, fld)
    try:
        return chain.to_core()
    except ConfigError as e:
        f = e.field or "chain"
        new = fld + f[len("chain") :] if f.startswith("chain") else f"{fld}.{f}"
        raise ConfigError(str(e).replace(f, new, 1), new, e.expected) from None


def _chain_from_core(d: Mapping[str, Any], name: str = "") -> SerialChain:
    return SerialChain.from_core(dict(d), name=name)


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

"""URDF elements: reading a ``<robot>`` document (the XML, numbers, origins, physical inertials)
for :mod:`avservo.models.urdf_tree`, and writing a chain as URDF
(:meth:`avservo.SerialChain.to_urdf`)."""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _convert as cv
from .._errors import ConfigError
from .files import _BOM, _looks_like_xml, _read_regular_file, _size_limit
from .geometry import _pose, matrix_to_rpy, params_to_inertial, rpy_to_matrix
from .inertia import (
    INERTIA_RTOL,
    InertiaRepair,
    _balance_hint,
    _moments_text,
    _principal,
    _repair,
    _triangle_text,
)
from .parts import _actuator_limit, _matrix

#: |limit| at or above this is read from a URDF as unlimited (``to_urdf`` writes infinite limits so).
URDF_INFINITE_LIMIT = 1e300


# --------------------------------------------------------------------------------------------
# URDF parsing
# --------------------------------------------------------------------------------------------


def _urdf_error(where: str, problem: str, expected: str | None = None) -> ConfigError:
    msg = f"invalid URDF: {where}: {problem}" + (f" (expected {expected})" if expected else "")
    return ConfigError(msg, f"urdf {where}", expected)


def _parse_xml(source: str | os.PathLike[str] | bytes) -> ET.Element:
    """The root element of a URDF given as XML text (``str`` or ``bytes``, with or without a
    UTF-8 byte-order mark) or as the path of a regular file (``str``, ``bytes`` or path-like)."""
    expected = "a URDF file path or the URDF XML text"
    try:
        if isinstance(source, (str, bytes, bytearray)) and _looks_like_xml(source):
            _size_limit(len(source), "URDF", expected)
            # the mark and leading white space go (an XML declaration must come first)
            if isinstance(source, str):
                root = ET.fromstring(source.removeprefix(_BOM).lstrip())
            else:
                root = ET.fromstring(bytes(source).removeprefix(b"\xef\xbb\xbf").lstrip())
        elif isinstance(source, (str, bytes, os.PathLike)):
            root = ET.fromstring(_read_regular_file(source, "URDF"))
        else:
            raise cv._fail("urdf", expected, source)
    except ET.ParseError as e:
        raise ConfigError(f"invalid urdf: not well-formed XML: {e}", "urdf", "URDF XML text") from None
    if root.tag != "robot":
        raise _urdf_error(f"root element <{root.tag}>", "not a URDF", "a <robot> root element")
    return root


def _floats(text: str | None, n: int, where: str, default: list[float] | None = None) -> NDArray[np.float64]:
    if text is None:
        if default is None:
            raise _urdf_error(where, "missing", f"{n} numbers")
        return np.array(default, dtype=float)
    parts = text.split()
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = None
    if vals is None or len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise _urdf_error(where, f"malformed value {text!r}", f"{n} finite number{'s' if n > 1 else ''}")
    return np.array(vals)


def _float(el: ET.Element, attr: str, where: str, default: float | None = None, finite: bool = True) -> float:
    text = el.get(attr)
    if text is None:
        if default is None:
            raise _urdf_error(f"{where} {attr}", "missing attribute", "a number")
        return default
    try:
        v = float(text.strip())
    except ValueError:
        raise _urdf_error(f"{where} {attr}", f"malformed value {text!r}", "a number") from None
    if math.isnan(v) or (finite and not math.isfinite(v)):
        raise _urdf_error(f"{where} {attr}", f"malformed value {text!r}", "a finite number")
    return v


def _origin_of(el: ET.Element, where: str) -> NDArray[np.float64]:
    o = el.find("origin")
    if o is None:
        return np.eye(4)
    xyz = _floats(o.get("xyz"), 3, f"{where} <origin xyz>", [0.0, 0.0, 0.0])
    rpy = _floats(o.get("rpy"), 3, f"{where} <origin rpy>", [0.0, 0.0, 0.0])
    return _pose(rpy_to_matrix(rpy), xyz)


def _check_physical(
    mass: float, inertia: NDArray[np.float64], where: str, mode: str = "check", link: str = ""
) -> tuple[NDArray[np.float64], InertiaRepair | None]:
    """Refuse an inertial no rigid body has: a zero mass with a nonzero inertia tensor, a
    negative principal moment, or principal moments ``I_1, I_2, I_3`` that break the triangle
    inequality ``I_i <= I_j + I_k`` (both to :data:`avservo.models.inertia.INERTIA_RTOL` times
    ``I_1 + I_2 + I_3``). With ``mode="balance"`` the last is repaired instead
    (:func:`avservo.models.inertia.balance_inertia`). Returns the tensor (the same object when
    nothing was repaired) and the repair's record, or None."""
    if mass == 0.0 and np.any(inertia != 0.0):
        raise _urdf_error(
            f"{where} <inertia>",
            "a zero mass with a nonzero inertia tensor",
            "an all-zero <inertia> for a massless link, or its mass",
        )
    scale = float(np.abs(inertia).max())
    if not (np.isfinite(scale) and scale < 1e300):
        raise _urdf_error(
            f"{where} <inertia>",
            f"an inertia tensor entry of {scale:.3g} kg m^2",
            "entries below 1e300 kg m^2 (its moments and products must not overflow)",
        )
    w, _ = _principal(inertia)
    total = float(np.abs(w).sum())
    tol = INERTIA_RTOL * total
    if w[0] < -tol:
        extra = (
            '; inertia="balance" repairs only the triangle inequality: a negative moment is a wrong '
            "sign, not the rounding of a rigid body's tensor"
            if mode == "balance"
            else ""
        )
        raise _urdf_error(
            f"{where} <inertia>",
            f"a negative principal moment (principal moments {_moments_text(w)} kg m^2){extra}",
            "a positive semi-definite inertia tensor",
        )
    if w[2] > w[0] + w[1] + tol:
        if mode == "balance":
            out, rec = _repair(f"urdf {where} <inertia>", link, inertia)
            return out, rec
        raise _urdf_error(
            f"{where} <inertia>",
            f"{_triangle_text(w)}; {_balance_hint('SerialChain.from_urdf')}",
            "principal moments with each <= the sum of the other two, as for every rigid body",
        )
    return inertia, None


# --------------------------------------------------------------------------------------------
# URDF writing
# --------------------------------------------------------------------------------------------


def to_urdf(chain: Any, name: str | None) -> str:
    """The chain as URDF text (see :meth:`avservo.SerialChain.to_urdf`)."""
    d = chain.to_core()  # validates
    if name is not None and not isinstance(name, str):
        raise cv._fail("name", "None (the chain's name) or a string", name)
    robot = name if name is not None else (chain.name or "avservo_chain")
    names = [chain.base_link, *(lk.name for lk in chain.links)]
    if len(set(names)) != len(names):
        raise cv._fail("chain.links", "distinct link names, none equal to base_link", names)
    if len(set(chain.joint_names)) != chain.dof:
        raise cv._fail("chain.joints", "distinct joint names", chain.joint_names)
    used = set(names)
    for fname in chain.frames:
        if fname in used:
            raise cv._fail(f"frames[{fname!r}]", "a frame name distinct from the link names", fname)
    out = [
        '<?xml version="1.0"?>',
        f'<robot name="{_esc(robot)}">',
        f'  <link name="{_esc(chain.base_link)}"/>',
    ]
    parent = chain.base_link
    for i, (j, lk) in enumerate(zip(chain.joints, chain.links, strict=True)):
        lo, hi = (float(d["lower"][i]), float(d["upper"][i]))
        lo = max(lo, -URDF_INFINITE_LIMIT)
        hi = min(hi, URDF_INFINITE_LIMIT)
        out += [
            f'  <joint name="{_esc(j.name)}" type="revolute">',
            f'    <parent link="{_esc(parent)}"/>',
            f'    <child link="{_esc(lk.name)}"/>',
            f"    {_origin(d['origin_rotation'][i], d['origin_xyz'][i])}",
            f'    <axis xyz="{_nums(d["axis"][i])}"/>',
            f'    <limit lower="{_num(lo)}" upper="{_num(hi)}" '
            f'effort="{_num(_actuator_limit(j.effort, f"chain.joints[{i}].effort") or 0.0)}" '
            f'velocity="{_num(_actuator_limit(j.velocity, f"chain.joints[{i}].velocity") or 0.0)}"/>',
            f'    <dynamics damping="{_num(d["friction"][i])}" armature="{_num(d["armature"][i])}"/>',
            "  </joint>",
        ]
        m, c, ic = params_to_inertial(d["inertia"][i])
        out += [
            f'  <link name="{_esc(lk.name)}">',
            "    <inertial>",
            f'      <origin xyz="{_nums(c)}" rpy="0 0 0"/>',
            f'      <mass value="{_num(m)}"/>',
            f'      <inertia ixx="{_num(ic[0, 0])}" ixy="{_num(ic[0, 1])}" ixz="{_num(ic[0, 2])}"'
            f' iyy="{_num(ic[1, 1])}" iyz="{_num(ic[1, 2])}" izz="{_num(ic[2, 2])}"/>',
            "    </inertial>",
            "  </link>",
        ]
        parent = lk.name
    for fname, (li, pose) in chain.frames.items():
        li = int(li)
        if not 0 <= li < chain.dof:
            raise cv._fail(f"frames[{fname!r}]", f"a link index in [0, {chain.dof})", li)
        t = _matrix(pose, (4, 4), f"frames[{fname!r}]")
        out += [
            f'  <joint name="{_esc(fname)}_fixed_joint" type="fixed">',
            f'    <parent link="{_esc(chain.links[li].name)}"/>',
            f'    <child link="{_esc(fname)}"/>',
            f"    {_origin(t[:3, :3], t[:3, 3])}",
            "  </joint>",
            f'  <link name="{_esc(fname)}"/>',
        ]
    out.append("</robot>")
    return "\n".join(out) + "\n"


def _esc(s: str) -> str:
    return str(s).replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;").replace(">", "&gt;")


def _num(v: float) -> str:
    v = float(v)
    return "0" if v == 0 else repr(v)


def _nums(v: ArrayLike) -> str:
    return " ".join(_num(x) for x in np.asarray(v, dtype=float).reshape(-1))


def _origin(rot: ArrayLike, xyz: ArrayLike) -> str:
    return f'<origin xyz="{_nums(xyz)}" rpy="{_nums(matrix_to_rpy(rot))}"/>'

"""The link tree of a URDF and the serial chain read from it (:meth:`avservo.SerialChain.from_urdf`):
the path of the chain (given by ``tip_link`` or found), the joints off it locked at their values,
and the links they carry merged rigidly into the chain's links."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _convert as cv
from .._errors import ConfigError
from .files import _Deadline
from .geometry import _pose, _rot_axis, inertial_to_params, params_to_inertial
from .inertia import InertiaRepair
from .parts import Joint, Link, _add_armature, _real
from .urdf import URDF_INFINITE_LIMIT, _check_physical, _float, _floats, _origin_of, _urdf_error

_MOVABLE_TYPES = ("revolute", "continuous", "prismatic", "floating", "planar")
_URDF_TYPES = (*_MOVABLE_TYPES, "fixed")


class _UrdfTree:
    def __init__(self, robot: ET.Element, deadline: _Deadline | None = None) -> None:
        self.deadline = deadline or _Deadline("urdf")
        self.robot_name = robot.get("name", "")
        #: The inertias ``inertia="balance"`` repaired, in the order the tree is walked.
        self.repairs: list[InertiaRepair] = []
        self.links: dict[str, ET.Element] = {}
        for k, el in enumerate(robot.findall("link")):
            if k % 1024 == 0:
                self.deadline.check()
            name = el.get("name")
            if not name:
                raise _urdf_error("<link>", "a link without a name", 'a name="..." attribute')
            if name in self.links:
                raise _urdf_error(f"link {name!r}", "defined twice", "unique link names")
            self.links[name] = el
        if not self.links:
            raise _urdf_error("<robot>", "no <link>", "at least one link")
        self.joints: dict[str, dict[str, Any]] = {}
        self.parent_joint: dict[str, str] = {}
        self.children: dict[str, list[str]] = {k: [] for k in self.links}
        for k, el in enumerate(robot.findall("joint")):
            if k % 1024 == 0:
                self.deadline.check()
            name = el.get("name")
            if not name:
                raise _urdf_error("<joint>", "a joint without a name", 'a name="..." attribute')
            if name in self.joints:
                raise _urdf_error(f"joint {name!r}", "defined twice", "unique joint names")
            jtype = el.get("type", "")
            where = f"joint {name!r} (type {jtype})"
            if jtype not in _URDF_TYPES:
                raise _urdf_error(where, "unknown joint type", "one of " + ", ".join(_URDF_TYPES))
            pe, ce = el.find("parent"), el.find("child")
            parent = pe.get("link") if pe is not None else None
            child = ce.get("link") if ce is not None else None
            if not parent or not child:
                raise _urdf_error(where, "missing <parent link> or <child link>", "both")
            for role, ln in (("parent", parent), ("child", child)):
                if ln not in self.links:
                    raise _urdf_error(where, f"its {role} link {ln!r} is not defined", "a <link> of the URDF")
            if child in self.parent_joint:
                raise _urdf_error(
                    f"link {child!r}",
                    f"has more than one parent joint ({self.parent_joint[child]!r}, {name!r})",
                    "a tree (one parent joint per link)",
                )
            self.joints[name] = {"el": el, "type": jtype, "parent": parent, "child": child, "where": where}
            self.parent_joint[child] = name
            self.children[parent].append(name)
        # cycles: every link must reach a root by walking up (each link is walked once: a walk
        # stops at a link known to reach one)
        reaches: set[str] = set()
        for k, start in enumerate(self.links):
            if k % 1024 == 0:
                self.deadline.check()
            seen: set[str] = set()
            ln = start
            while ln in self.parent_joint and ln not in reaches:
                if ln in seen:
                    raise _urdf_error(f"link {start!r}", "lies on a cycle of joints", "a tree")
                seen.add(ln)
                ln = self.joints[self.parent_joint[ln]]["parent"]
            reaches.update(seen)

    def _path(self, root: str, tip: str) -> list[str]:
        """Joint names from root down to tip."""
        path = []
        ln = tip
        while ln != root:
            if ln not in self.parent_joint:
                raise _urdf_error(f"tip link {tip!r}", f"is not below the root link {root!r}", "a descendant")
            jn = self.parent_joint[ln]
            path.append(jn)
            ln = self.joints[jn]["parent"]
        return path[::-1]

    def _leaves(self, root: str) -> list[str]:
        out, stack = [], [root]
        while stack:
            ln = stack.pop()
            kids = self.children[ln]
            if not kids:
                out.append(ln)
            stack.extend(self.joints[j]["child"] for j in reversed(kids))
        return out

    # ------------------------------------------------------------ joint data

    def _axis(self, name: str) -> NDArray[np.float64]:
        j = self.joints[name]
        ax_el = j["el"].find("axis")
        where = j["where"]
        axis = _floats(
            ax_el.get("xyz") if ax_el is not None else None, 3, f"{where} <axis xyz>", [1.0, 0.0, 0.0]
        )
        big = float(np.abs(axis).max())
        if big < 1e-12:
            raise _urdf_error(f"{where} <axis xyz>", "a zero axis", "a nonzero 3-vector")
        axis = axis / big  # no overflow in the norm of a huge axis
        return axis / float(np.linalg.norm(axis))

    def _limits(self, name: str) -> tuple[float, float]:
        """``(lower, upper)`` of a revolute or prismatic joint's ``<limit>`` (unlimited without
        one, and for continuous joints; |limit| >= 1e300 reads as unlimited)."""
        j = self.joints[name]
        lim = j["el"].find("limit")
        if j["type"] not in ("revolute", "prismatic") or lim is None:
            return -math.inf, math.inf
        where = j["where"]
        lower = _float(lim, "lower", f"{where} <limit>", 0.0, finite=False)
        upper = _float(lim, "upper", f"{where} <limit>", 0.0, finite=False)
        if lower <= -URDF_INFINITE_LIMIT:
            lower = -math.inf
        if upper >= URDF_INFINITE_LIMIT:
            upper = math.inf
        if lower > upper:
            raise _urdf_error(f"{where} <limit>", f"lower {lower} > upper {upper}", "lower <= upper")
        return lower, upper

    def _actuator_limits(self, name: str) -> tuple[float | None, float | None]:
        """``(effort, velocity)`` of a joint's ``<limit>`` (N m, rad/s): ``None`` when the
        attribute is absent, 0 (URDF's placeholder: the specification requires both attributes,
        and generated files write 0 for "not given") or >= 1e300 (unlimited); negative values
        are an error."""
        j = self.joints[name]
        lim = j["el"].find("limit")
        if lim is None:
            return None, None
        where = f"{j['where']} <limit>"
        out: list[float | None] = []
        for attr in ("effort", "velocity"):
            v = _float(lim, attr, where, 0.0, finite=False)
            if v < 0:
                raise _urdf_error(f"{where} {attr}", f"negative value {v}", "a number >= 0 (0: not given)")
            out.append(None if v == 0.0 or v >= URDF_INFINITE_LIMIT else v)
        return out[0], out[1]

    def _mimic(self, name: str) -> tuple[str, float, float] | None:
        """``(joint it mimics, multiplier, offset)`` of a ``<mimic>`` joint, else None."""
        el = self.joints[name]["el"].find("mimic")
        if el is None:
            return None
        where = f"{self.joints[name]['where']} <mimic>"
        master = el.get("joint")
        if not master or master not in self.joints:
            raise _urdf_error(where, f"mimics an undefined joint {master!r}", "a joint of the URDF")
        return master, _float(el, "multiplier", where, 1.0), _float(el, "offset", where, 0.0)

    def _motion(self, name: str, value: float) -> NDArray[np.float64]:
        """The transform a locked joint adds after its origin: a rotation by ``value`` about a
        revolute or continuous joint's axis, a translation along a prismatic one's."""
        t = self.joints[name]["type"]
        if t in ("revolute", "continuous"):
            return _pose(_rot_axis(self._axis(name), value), np.zeros(3))
        if t == "prismatic":
            return _pose(np.eye(3), self._axis(name) * value)
        return np.eye(4)  # floating, planar: their zero configuration

    # ------------------------------------------------------------ locked joints

    def _locked_arg(self, locked: Any) -> dict[str, float]:
        """``locked`` validated: joint names of the URDF, each with a number within its limits."""
        if locked is None:
            return {}
        if not isinstance(locked, Mapping):
            raise cv._fail("locked", "a {joint_name: value} dict (rad or m)", locked)
        out: dict[str, float] = {}
        for name, value in locked.items():
            fld = f"locked[{name!r}]"
            if not isinstance(name, str) or name not in self.joints:
                raise ConfigError(
                    f"invalid {fld}: no joint {name!r} in the URDF (joints: {sorted(self.joints)})",
                    fld,
                    "a joint name of the URDF",
                )
            jtype = self.joints[name]["type"]
            if jtype not in ("revolute", "continuous", "prismatic"):
                raise cv._fail(
                    fld,
                    "a revolute, continuous or prismatic joint (fixed joints are rigid already; "
                    f"floating and planar ones are locked at their zero configuration), not a {jtype} one",
                    value,
                )
            v = _real(value, fld)
            lo, hi = self._limits(name)
            if not lo <= v <= hi:
                raise cv._fail(fld, f"a value within the joint's limits [{lo}, {hi}]", value)
            out[name] = v
        return out

    def _lock_value(
        self, name: str, locked: dict[str, float], chain: set[str], memo: dict[str, float], seen: tuple = ()
    ) -> float:
        """The value a joint off the chain is locked at: ``locked[name]``, else, for a ``<mimic>``
        joint, ``multiplier * (value of the joint it mimics) + offset``, else 0; clipped into the
        joint's limits."""
        if name in locked:
            return locked[name]
        if name in memo:
            return memo[name]
        j = self.joints[name]
        if j["type"] not in ("revolute", "continuous", "prismatic"):
            return 0.0
        v = 0.0
        mimic = self._mimic(name)
        if mimic is not None and self.joints[mimic[0]]["type"] != "fixed":
            master, mult, off = mimic
            if master in chain:
                fld = f"locked[{name!r}]"
                raise ConfigError(
                    f"invalid {fld}: joint {name!r} mimics {master!r}, a joint of the chain, so it is not "
                    f"rigid and the chain cannot model the coupling; pass locked={{{name!r}: value}} to "
                    "lock it anyway, or choose another tip_link",
                    fld,
                    "a value for a joint that mimics a joint of the chain",
                )
            if master in seen:
                raise _urdf_error(j["where"], "lies on a cycle of <mimic> joints", "acyclic <mimic>")
            v = mult * self._lock_value(master, locked, chain, memo, (*seen, name)) + off
        lo, hi = self._limits(name)
        v = min(max(v, lo), hi)
        memo[name] = v
        return v

    # ------------------------------------------------------------ choosing the chain

    def _candidate(self, name: str, locked: dict[str, float]) -> bool:
        """Whether the automatic chain may take this joint: revolute or continuous, not locked by
        the caller, and neither a ``<mimic>`` joint nor a joint that another one mimics (the
        coupled joints of a gripper's jaws)."""
        j = self.joints[name]
        return (
            j["type"] in ("revolute", "continuous")
            and name not in locked
            and self._mimic(name) is None
            and name not in self._mimicked()
        )

    def _mimicked(self) -> set[str]:
        if not hasattr(self, "_mimicked_cache"):
            self._mimicked_cache = {m[0] for jn in self.joints if (m := self._mimic(jn)) is not None}
        return self._mimicked_cache

    def _auto_path(self, root: str, locked: dict[str, float]) -> list[str]:
        """The joints from ``root`` to the automatic tip (see :meth:`avservo.SerialChain.from_urdf`)."""

        def follows(jn: str) -> bool:
            return self.joints[jn]["type"] == "fixed" or jn in locked or self._candidate(jn, locked)

        order, stack = [], [root]
        while stack:
            ln = stack.pop()
            order.append(ln)
            stack.extend(self.joints[jn]["child"] for jn in self.children[ln] if follows(jn))
        depth: dict[str, int] = {}  # most candidate joints on a path below each link

        def below(jn: str) -> int:
            return int(self._candidate(jn, locked)) + depth[self.joints[jn]["child"]]

        for ln in reversed(order):
            depth[ln] = max((below(jn) for jn in self.children[ln] if follows(jn)), default=0)
        path: list[str] = []
        ln, n = root, 0
        while True:
            live = [jn for jn in self.children[ln] if follows(jn) and below(jn) > 0]
            if not live:
                if n:  # (with none before it, the joint is refused as one of the chain's)
                    self._no_joint_beyond(root, ln, n, locked)
                return path
            if len(live) > 1:
                if n > max(below(jn) for jn in live):
                    return path  # shorter branches after the chain: an end effector, locked
                leaves = self._leaves(root)
                branches = ", ".join(f"{jn!r} ({below(jn)} joints)" for jn in live)
                raise ConfigError(
                    f"invalid tip_link: the URDF tree branches at link {ln!r} into chains of revolute "
                    f"joints ({branches}) at least as long as the {n} joints before it, so the tip is "
                    f"ambiguous (leaf links: {leaves}); pass tip_link= to choose the chain",
                    "tip_link",
                    "one of the leaf links " + ", ".join(repr(lf) for lf in leaves),
                )
            jn = live[0]
            path.append(jn)
            n += int(self._candidate(jn, locked))
            ln = self.joints[jn]["child"]

    def _no_joint_beyond(self, root: str, end: str, n: int, locked: dict[str, float]) -> None:
        """Refuses an automatic chain that would end at ``end`` before a prismatic (planar,
        floating) joint with revolute joints after it (a linear axis, a torso lift): the
        joints after it would be locked without a word."""
        for jn in self.children[end]:
            j = self.joints[jn]
            if j["type"] in ("revolute", "continuous", "fixed") or jn in locked:
                continue
            stack, after = [j["child"]], 0
            while stack:
                for k in self.children[stack.pop()]:
                    after += int(self._candidate(k, locked))
                    stack.append(self.joints[k]["child"])
            if after:
                raise ConfigError(
                    f"invalid tip_link: the chain from {root!r} ({n} joints) ends at link "
                    f"{end!r}, before joint {jn!r}, a {j['type']} joint with {after} revolute joints "
                    f"after it; avservo's chains are revolute: lock it (locked={{{jn!r}: value}}) to keep "
                    f"the joints after it, or pass tip_link={end!r} to end the chain there",
                    "tip_link",
                    f"locked={{{jn!r}: value}} or tip_link={end!r}",
                )

    def _first_movable_below(self, link: str) -> str | None:
        stack = [link]
        while stack:
            ln = stack.pop(0)
            for jn in self.children[ln]:
                if self.joints[jn]["type"] != "fixed":
                    return jn
                stack.append(self.joints[jn]["child"])
        return None

    # ------------------------------------------------------------ the chain

    def chain(
        self,
        cls: Any,
        tip: str | None,
        root: str | None,
        gravity: ArrayLike,
        locked: Any = None,
        armature: Any = None,
        inertia: str = "check",
    ) -> Any:
        g = np.asarray(cv.vector(gravity, 3, "gravity"))
        if root is None:
            roots = [k for k in self.links if k not in self.parent_joint]
            if len(roots) != 1:  # cycles are caught above, so there is at least one
                raise _urdf_error("<robot>", f"several root links {roots}", "one tree, or pass root_link")
            root = roots[0]
        elif root not in self.links:
            raise ConfigError(
                f"invalid root_link: no link {root!r} in the URDF (links: {sorted(self.links)})",
                "root_link",
                "a link name of the URDF",
            )
        lock = self._locked_arg(locked)
        if tip is not None:
            if tip not in self.links:
                raise ConfigError(
                    f"invalid tip_link: no link {tip!r} in the URDF (links: {sorted(self.links)})",
                    "tip_link",
                    "a link name of the URDF",
                )
            path = self._path(root, tip)
        else:
            path = self._auto_path(root, lock)
        on_path = set(path)
        movable = [j for j in path if self.joints[j]["type"] != "fixed" and j not in lock]
        for jn in movable:
            j = self.joints[jn]
            if j["type"] not in ("revolute", "continuous"):
                raise _urdf_error(
                    j["where"],
                    "unsupported joint on the chain",
                    f"revolute or continuous joints; lock it with locked={{{jn!r}: value}} or choose "
                    "another tip_link",
                )
        if not movable:
            end = self.joints[path[-1]]["child"] if path else root
            first = self._first_movable_below(end) if tip is None else None
            if first is not None:
                raise _urdf_error(
                    self.joints[first]["where"],
                    "unsupported joint on the chain",
                    "revolute or continuous joints (or pass tip_link=)",
                )
            raise _urdf_error(
                f"chain {root!r} -> {end!r}", "no revolute joint", "at least one revolute or continuous joint"
            )
        index = {jn: i for i, jn in enumerate(movable)}
        n = len(movable)

        # walk the tree from the root: fixed joints and locked joints are rigid, the chain's
        # joints start a new link
        body: dict[str, int] = {root: -1}
        pose: dict[str, NDArray[np.float64]] = {root: np.eye(4)}
        joints: list[Joint | None] = [None] * n
        acc = np.zeros((n, 10))
        moved: set[str] = set()
        frames: dict[str, tuple[int, NDArray[np.float64]]] = {}
        memo: dict[str, float] = {}
        stack = [root]
        while stack:
            ln = stack.pop()
            for jn in self.children[ln]:
                j = self.joints[jn]
                child = j["child"]
                origin = pose[ln] @ _origin_of(j["el"], j["where"])
                if j["type"] == "fixed":
                    body[child], pose[child] = body[ln], origin
                elif jn in index:
                    i = index[jn]
                    body[child], pose[child] = i, np.eye(4)
                    joints[i] = self._joint(jn, origin)
                    moved.add(child)
                elif body[ln] == -1 and jn not in on_path:
                    continue  # a movable branch on the fixed base: it cannot move the chain
                else:  # locked: rigid at its value
                    value = self._lock_value(jn, lock, set(index), memo)
                    body[child], pose[child] = body[ln], origin @ self._motion(jn, value)
                stack.append(child)
        for ln, b in body.items():
            if ln in moved:
                inert = self._inertial(ln, required=True, mode=inertia)
            else:
                inert = self._inertial(ln, required=False, check=b >= 0, mode=inertia)
                if b >= 0:
                    frames[ln] = (b, pose[ln])
            if inert is not None and b >= 0:
                m, c, ic = inert
                t = pose[ln]
                acc[b] += inertial_to_params(m, t[:3, :3] @ c + t[:3, 3], t[:3, :3] @ ic @ t[:3, :3].T)
        links = []
        for i, jn in enumerate(movable):
            with np.errstate(all="ignore"):
                m, c, ic = params_to_inertial(acc[i])
            if not (
                np.all(np.isfinite(acc[i]))
                and np.isfinite(m)
                and np.all(np.isfinite(c))
                and np.all(np.isfinite(ic))
            ):
                raise _urdf_error(
                    f"link '{self.joints[jn]['child']}' <inertial>",
                    "its inertial, merged with those of the links fixed to it, is not finite (it overflows)",
                    "masses, centres of mass and inertias whose products stay below 1e308",
                )
            links.append(Link(self.joints[jn]["child"], m, c, 0.5 * ic + 0.5 * ic.T))
        out = cls([j for j in joints if j is not None], links, g, self.robot_name, frames, base_link=root)
        _add_armature(out.joints, armature)
        out._repairs = tuple(self.repairs)
        return out

    def _joint(self, name: str, origin: NDArray[np.float64]) -> Joint:
        self.deadline.check()
        j = self.joints[name]
        el, where = j["el"], j["where"]
        axis = self._axis(name)
        lower, upper = self._limits(name)
        friction = armature = 0.0
        dyn = el.find("dynamics")
        if dyn is not None:
            friction = _float(dyn, "damping", f"{where} <dynamics>", 0.0)
            armature = _float(dyn, "armature", f"{where} <dynamics>", 0.0)
            for attr, v in (("damping", friction), ("armature", armature)):
                if v < 0:
                    raise _urdf_error(f"{where} <dynamics> {attr}", f"negative value {v}", "a number >= 0")
        effort, velocity = self._actuator_limits(name)
        return Joint(
            name,
            origin[:3, 3].copy(),
            origin[:3, :3].copy(),
            axis,
            lower,
            upper,
            armature,
            friction,
            effort,
            velocity,
        )

    def _inertial(self, link: str, required: bool, check: bool = True, mode: str = "check"):
        """``(mass, centre of mass, inertia about it)`` of a link's ``<inertial>`` in the link
        frame, or None without one. ``check``: refuse an inertial no rigid body has, or, with
        ``mode="balance"``, repair one that breaks the triangle inequality (recorded in
        ``self.repairs``)."""
        self.deadline.check()
        el = self.links[link].find("inertial")
        where = f"link {link!r}"
        if el is None:
            if required:
                parent = self.parent_joint.get(link)
                raise _urdf_error(
                    where,
                    f"moved by joint {parent!r} but has no <inertial>",
                    "an <inertial> with <mass> and <inertia> (write mass 0 explicitly for a massless link)",
                )
            return None
        me = el.find("mass")
        if me is None:
            raise _urdf_error(f"{where} <inertial>", "no <mass>", '<mass value="..."/>')
        m = _float(me, "value", f"{where} <mass>")
        if m < 0:
            raise _urdf_error(f"{where} <mass> value", f"negative mass {m}", "a number >= 0")
        ie = el.find("inertia")
        if ie is None:
            if m != 0:
                raise _urdf_error(f"{where} <inertial>", "no <inertia>", "<inertia ixx ixy ixz iyy iyz izz/>")
            ic = np.zeros((3, 3))
        else:
            v = {
                k: _float(ie, k, f"{where} <inertia>", 0.0)
                for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
            }
            ic = np.array(
                [
                    [v["ixx"], v["ixy"], v["ixz"]],
                    [v["ixy"], v["iyy"], v["iyz"]],
                    [v["ixz"], v["iyz"], v["izz"]],
                ]
            )
        if check:
            ic, rec = _check_physical(m, ic, where, mode, link)
            if rec is not None:
                self.repairs.append(rec)
        t = _origin_of(el, f"{where} <inertial>")
        r = t[:3, :3]
        return m, t[:3, 3].copy(), r @ ic @ r.T

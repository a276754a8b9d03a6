"""The body tree of a compiled MuJoCo model and the serial chain read from it
(:meth:`avservo.SerialChain.from_mjcf`): body poses, inertials (``body_mass``, ``body_ipos``,
``body_iquat``, ``body_inertia``), joint anchors and axes (``jnt_pos``, ``jnt_axis``), ``qpos0``
(the ``ref`` of hinges), ranges, ``dof_armature``, ``dof_damping`` and the actuators' force
limits; the path of the chain (given by ``tip_body`` or found), everything off it locked and
merged. The model comes from :func:`avservo.models.mjcf.load_model`."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _convert as cv
from .._errors import ConfigError
from .files import _Deadline
from .geometry import _pose, _rot_axis, inertial_to_params, params_to_inertial
from .parts import Joint, Link, _add_armature, _real

# mjtJoint
_FREE, _BALL, _SLIDE, _HINGE = 0, 1, 2, 3
_JOINT_TYPES = {_FREE: "free", _BALL: "ball", _SLIDE: "slide", _HINGE: "hinge"}


def _quat_to_matrix(q: NDArray[np.float64]) -> NDArray[np.float64]:
    w, x, y, z = (float(v) for v in np.asarray(q, dtype=float) / np.linalg.norm(q))
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _trans(v: NDArray[np.float64]) -> NDArray[np.float64]:
    t = np.eye(4)
    t[:3, 3] = v
    return t


class MjcfTree:
    """The body tree of a compiled model, with the names and the checks the chain needs."""

    def __init__(self, mj: Any, model: Any) -> None:
        self.mj, self.m = mj, model
        m = model
        self.nbody = int(m.nbody)
        self.parent = [int(p) for p in m.body_parentid]
        self.children: list[list[int]] = [[] for _ in range(self.nbody)]
        for b in range(1, self.nbody):
            self.children[self.parent[b]].append(b)
        self.body_joints = [
            list(range(int(m.body_jntadr[b]), int(m.body_jntadr[b]) + int(m.body_jntnum[b])))
            for b in range(self.nbody)
        ]
        self.body_names = [m.body(b).name or f"body{b}" for b in range(self.nbody)]
        self.joint_names = [m.joint(j).name or f"joint{j}" for j in range(int(m.njnt))]
        self.by_body = {name: b for b, name in enumerate(self.body_names)}
        self.by_joint = {name: j for j, name in enumerate(self.joint_names)}
        self.coupled = self._coupled_joints()

    # ------------------------------------------------------------ descriptions

    def jwhere(self, j: int) -> str:
        return (
            f"joint {self.joint_names[j]!r} (type {_JOINT_TYPES.get(int(self.m.jnt_type[j]), '?')}, "
            f"body {self.body_names[int(self.m.jnt_bodyid[j])]!r})"
        )

    def fail(self, where: str, problem: str, expected: str) -> ConfigError:
        return ConfigError(
            f"invalid MJCF: {where}: {problem} (expected {expected})", f"mjcf {where}", expected
        )

    def limits(self, j: int) -> tuple[float, float]:
        if int(self.m.jnt_type[j]) in (_HINGE, _SLIDE) and bool(self.m.jnt_limited[j]):
            lo, hi = (float(v) for v in self.m.jnt_range[j])
            return lo, hi
        return -math.inf, math.inf

    def effort(self, j: int) -> float | None:
        """The largest joint torque (N m) the model's actuators can apply to joint ``j`` in both
        directions, or ``None`` when the model does not bound it (see
        :meth:`avservo.SerialChain.from_mjcf`): the sum over the actuators with a joint
        transmission on ``j`` of ``|gear| * F``, ``F`` the actuator's ``forcerange`` when
        ``forcelimited``, else, for a motor (fixed gain, no bias, no integrator state),
        ``|gain| * ctrlrange``; then at most the joint's ``actuatorfrcrange`` when limited. A range
        ``[lo, hi]`` bounds both directions by ``min(-lo, hi)``."""
        mj, m = self.mj, self.m

        def both_ways(lo: float, hi: float) -> float:
            return max(min(-float(lo), float(hi)), 0.0)

        direct = (int(mj.mjtTrn.mjTRN_JOINT), int(mj.mjtTrn.mjTRN_JOINTINPARENT))
        total, bounded, any_act = 0.0, True, False
        for a in range(int(m.nu)):
            trn = int(m.actuator_trntype[a])
            if trn in direct and int(m.actuator_trnid[a][0]) == j:
                any_act = True
                if bool(m.actuator_forcelimited[a]):
                    f = both_ways(*m.actuator_forcerange[a])
                elif (
                    int(m.actuator_gaintype[a]) == int(mj.mjtGain.mjGAIN_FIXED)
                    and int(m.actuator_biastype[a]) == int(mj.mjtBias.mjBIAS_NONE)
                    and int(m.actuator_dyntype[a]) != int(mj.mjtDyn.mjDYN_INTEGRATOR)
                    and bool(m.actuator_ctrllimited[a])
                ):
                    f = abs(float(m.actuator_gainprm[a][0])) * both_ways(*m.actuator_ctrlrange[a])
                else:  # a servo or an unlimited motor: no bound on its force
                    bounded = False
                    continue
                total += abs(float(m.actuator_gear[a][0])) * f
            elif trn == int(mj.mjtTrn.mjTRN_TENDON) and j in self._tendon_joints(int(m.actuator_trnid[a][0])):
                any_act, bounded = True, False  # its share on this joint depends on the posture
        out = total if any_act and bounded else math.inf
        if bool(getattr(m, "jnt_actfrclimited", [False] * (j + 1))[j]):
            out = min(out, both_ways(*m.jnt_actfrcrange[j]))
        return out if 0.0 < out < math.inf else None

    def qpos0(self, j: int) -> float:
        return float(self.m.qpos0[int(self.m.jnt_qposadr[j])])

    # ------------------------------------------------------------ equality constraints

    def _tendon_joints(self, t: int) -> set[int]:
        m = self.m
        adr, num = int(m.tendon_adr[t]), int(m.tendon_num[t])
        return {int(m.wrap_objid[w]) for w in range(adr, adr + num) if int(m.wrap_type[w]) == 1}

    def _coupled_joints(self) -> set[int]:
        """Joints in an active joint or tendon equality (MuJoCo's couplings of a gripper's jaws)."""
        m, out = self.m, set()
        for e in range(int(m.neq)):
            if not bool(m.eq_active0[e]):
                continue
            t = int(m.eq_type[e])
            ids = [int(m.eq_obj1id[e]), int(m.eq_obj2id[e])]
            if t == int(self.mj.mjtEq.mjEQ_JOINT):
                out |= {i for i in ids if i >= 0}
            elif t == int(self.mj.mjtEq.mjEQ_TENDON):
                for i in ids:
                    if i >= 0:
                        out |= self._tendon_joints(i)
        return out

    # ------------------------------------------------------------ the automatic tip

    def _candidate_body(self, b: int, locked: Mapping[str, float]) -> bool | None:
        """True: a body the automatic chain may move through (hinges only, none coupled or
        locked by the caller); None: rigid (no joint, or only joints the caller locked); False:
        not followed (a slide, ball or free joint, or a coupled hinge)."""
        free = [j for j in self.body_joints[b] if self.joint_names[j] not in locked]
        if not free:
            return None
        ok = all(int(self.m.jnt_type[j]) == _HINGE and j not in self.coupled for j in free)
        return True if ok else False

    def auto_path(self, locked: Mapping[str, float]) -> list[int]:
        """Bodies from the world to the automatic tip (the rule of ``from_urdf``, on bodies)."""
        weight = {}
        for b in range(1, self.nbody):
            c = self._candidate_body(b, locked)
            weight[b] = (
                None
                if c is False
                else sum(1 for j in self.body_joints[b] if self.joint_names[j] not in locked)
                if c
                else 0
            )
        depth = [0] * self.nbody
        for b in range(self.nbody - 1, 0, -1):  # children have larger ids than parents
            if weight[b] is not None:
                depth[self.parent[b]] = max(depth[self.parent[b]], weight[b] + depth[b])

        def below(b: int) -> int:
            return -1 if weight[b] is None else weight[b] + depth[b]

        path: list[int] = []
        b, n = 0, 0
        while True:
            live = [c for c in self.children[b] if below(c) > 0]
            if not live:
                return path
            if len(live) > 1:
                if n > max(below(c) for c in live):
                    return path
                leaves = [self.body_names[x] for x in range(1, self.nbody) if not self.children[x]]
                branches = ", ".join(f"{self.body_names[c]!r} ({below(c)} joints)" for c in live)
                raise ConfigError(
                    f"invalid tip_body: the body tree branches at body {self.body_names[b]!r} into chains of "
                    f"hinge joints ({branches}) at least as long as the {n} joints before it, so the tip "
                    f"is ambiguous (leaf bodies: {leaves}); pass tip_body= to choose the chain",
                    "tip_body",
                    "one of the leaf bodies " + ", ".join(repr(x) for x in leaves),
                )
            b = live[0]
            path.append(b)
            n += weight[b]

    def path_to(self, tip: str) -> list[int]:
        if tip not in self.by_body or self.by_body[tip] == 0:
            raise ConfigError(
                f"invalid tip_body: no body {tip!r} in the model (bodies: {self.body_names[1:]})",
                "tip_body",
                "a body name of the model",
            )
        b, out = self.by_body[tip], []
        while b != 0:
            out.append(b)
            b = self.parent[b]
        return out[::-1]

    # ------------------------------------------------------------ locked joints

    def locked_arg(self, locked: Any) -> dict[str, float]:
        if locked is None:
            return {}
        if not isinstance(locked, Mapping):
            raise cv._fail("locked", "a {joint_name: value} dict (MuJoCo qpos: rad or m)", locked)
        out: dict[str, float] = {}
        for name, value in locked.items():
            fld = f"locked[{name!r}]"
            if not isinstance(name, str) or name not in self.by_joint:
                raise ConfigError(
                    f"invalid {fld}: no joint {name!r} in the model (joints: {self.joint_names})",
                    fld,
                    "a joint name of the model",
                )
            j = self.by_joint[name]
            t = int(self.m.jnt_type[j])
            if t not in (_HINGE, _SLIDE):
                raise cv._fail(
                    fld,
                    f"a hinge or slide joint (ball and free joints are locked at qpos0), not a "
                    f"{_JOINT_TYPES[t]} one",
                    value,
                )
            v = _real(value, fld)
            lo, hi = self.limits(j)
            if not lo <= v <= hi:
                raise cv._fail(fld, f"a value within the joint's range [{lo}, {hi}]", value)
            out[name] = v
        return out

    def lock_value(self, j: int, locked: dict[str, float], memo: dict[int, float], seen: tuple = ()) -> float:
        """``locked[name]``; else, for the first joint of an active joint equality, its polynomial of
        the second joint's locked value (both relative to qpos0, as MuJoCo defines it), or for the
        second joint of a linear one whose first joint is in ``locked``, its inverse; else qpos0;
        clipped into the range."""
        name = self.joint_names[j]
        if name in locked:
            return locked[name]
        if j in memo:
            return memo[j]
        m = self.m
        v = self.qpos0(j)
        for e in range(int(m.neq)):
            if (
                bool(m.eq_active0[e])
                and int(m.eq_type[e]) == int(self.mj.mjtEq.mjEQ_JOINT)
                and int(m.eq_obj1id[e]) == j
            ):
                c = [float(x) for x in m.eq_data[e][:5]]
                j2 = int(m.eq_obj2id[e])
                if j2 < 0:
                    v = self.qpos0(j) + c[0]
                elif j2 not in seen:
                    x = self.lock_value(j2, locked, memo, (*seen, j)) - self.qpos0(j2)
                    v = self.qpos0(j) + sum(ck * x**k for k, ck in enumerate(c))
                break
            if (  # the second joint of a linear equality whose first joint the caller locked
                bool(m.eq_active0[e])
                and int(m.eq_type[e]) == int(self.mj.mjtEq.mjEQ_JOINT)
                and int(m.eq_obj2id[e]) == j
                and self.joint_names[int(m.eq_obj1id[e])] in locked
            ):
                c = [float(x) for x in m.eq_data[e][:5]]
                if c[1] != 0 and not any(c[2:]):
                    j1 = int(m.eq_obj1id[e])
                    v = self.qpos0(j) + (locked[self.joint_names[j1]] - self.qpos0(j1) - c[0]) / c[1]
                    break
        lo, hi = self.limits(j)
        v = min(max(v, lo), hi)
        memo[j] = v
        return v


def build_chain(cls: Any, mj: Any, model: Any, tip_body: str | None, locked: Any, armature: Any) -> Any:
    """The serial chain of a compiled model (see :meth:`avservo.SerialChain.from_mjcf`)."""
    deadline = _Deadline("mjcf")
    tree = MjcfTree(mj, model)
    m = model
    lock = tree.locked_arg(locked)
    path = tree.path_to(tip_body) if tip_body is not None else tree.auto_path(lock)
    on_path = set(path)
    hint = "lock it with locked={name: value} or choose another tip_body"
    chain_joints: list[int] = []
    for b in path:
        deadline.check()
        for j in tree.body_joints[b]:
            if tree.joint_names[j] in lock:
                continue
            t = int(m.jnt_type[j])
            if t == _FREE:
                raise tree.fail(
                    tree.jwhere(j),
                    "a free joint on the chain",
                    "hinge joints (a floating base is no serial chain)",
                )
            if t == _BALL:
                raise tree.fail(
                    tree.jwhere(j), "a ball joint on the chain", "hinge joints; choose another tip_body"
                )
            if t == _SLIDE:
                raise tree.fail(tree.jwhere(j), "a slide joint on the chain", f"hinge joints; {hint}")
            chain_joints.append(j)
    if not chain_joints:
        end = path[-1] if path else 0
        if tip_body is None:
            stack = [end]
            while stack:
                b = stack.pop(0)
                for c in tree.children[b]:
                    if tree.body_joints[c]:
                        j = tree.body_joints[c][0]
                        raise tree.fail(
                            tree.jwhere(j),
                            "no chain of hinge joints from the world "
                            f"(a {_JOINT_TYPES[int(m.jnt_type[j])]} joint comes first)",
                            "hinge joints (or pass tip_body=)",
                        )
                    stack.append(c)
        raise tree.fail(
            f"chain world -> {tree.body_names[end]!r}", "no hinge joint", "at least one hinge joint"
        )
    index = {j: i for i, j in enumerate(chain_joints)}
    n = len(chain_joints)
    for j in chain_joints:
        d = int(m.jnt_dofadr[j])
        if float(m.jnt_stiffness[j]) != 0.0 or np.any(
            np.asarray(getattr(m, "jnt_stiffnesspoly", [[0]])[j]) != 0
        ):
            raise tree.fail(
                tree.jwhere(j),
                f"a joint spring (stiffness {float(m.jnt_stiffness[j])})",
                "no spring (stiffness 0)",
            )
        if np.any(np.asarray(getattr(m, "dof_dampingpoly", [[0]] * (d + 1))[d]) != 0):
            raise tree.fail(tree.jwhere(j), "a nonlinear damping polynomial", "linear damping only")
        if j in tree.coupled:
            raise tree.fail(
                tree.jwhere(j),
                "in an active joint or tendon equality constraint, which the chain cannot model",
                f"no equality on a joint of the chain; {hint}",
            )
    for t in range(int(getattr(m, "ntendon", 0))):
        if (float(m.tendon_stiffness[t]) != 0 or float(m.tendon_damping[t]) != 0) and tree._tendon_joints(
            t
        ) & set(index):
            name = m.tendon(t).name or f"tendon{t}"
            raise tree.fail(
                f"tendon {name!r}",
                "a spring or damper on joints of the chain",
                "no passive tendon on the chain",
            )

    # walk the bodies (parents come before children): the chain's joints start links, every other
    # joint is locked at its value, bodies without a chain joint are merged into their link
    link: dict[int, int | None] = {0: -1}
    pose: dict[int, np.ndarray] = {0: np.eye(4)}
    joints: list[Any] = [None] * n
    names: list[str] = [""] * n
    acc = np.zeros((n, 10))
    frames: dict[str, tuple[int, np.ndarray]] = {}
    memo: dict[int, float] = {}
    for b in range(1, tree.nbody):
        deadline.check()
        p = tree.parent[b]
        if link[p] is None or (link[p] == -1 and b not in on_path):
            link[b] = None  # on the world but off the chain (the fixed base's branches, other trees)
            continue
        cur = link[p]
        t = pose[p] @ _pose(_quat_to_matrix(m.body_quat[b]), m.body_pos[b])
        starts = False
        for j in tree.body_joints[b]:
            axis = np.asarray(m.jnt_axis[j], dtype=float)
            axis = axis / np.linalg.norm(axis)
            anchor = np.asarray(m.jnt_pos[j], dtype=float)
            if j in index:
                i = index[j]
                o = t @ _trans(anchor)
                lo, hi = tree.limits(j)
                d = int(m.jnt_dofadr[j])
                joints[i] = Joint(
                    tree.joint_names[j],
                    o[:3, 3].copy(),
                    o[:3, :3] @ _rot_axis(axis, -tree.qpos0(j)),  # MuJoCo rotates by qpos - qpos0
                    axis,
                    lo,
                    hi,
                    float(m.dof_armature[d]),
                    float(m.dof_damping[d]),
                    tree.effort(j),
                    None,  # MuJoCo has no joint velocity limit
                )
                names[i] = f"{tree.body_names[b]}/{tree.joint_names[j]}"
                cur, t, starts = i, _trans(-anchor), True
            else:
                theta = tree.lock_value(j, lock, memo) - tree.qpos0(j)
                jt = int(m.jnt_type[j])
                if jt == _HINGE:
                    t = t @ _trans(anchor) @ _pose(_rot_axis(axis, theta), np.zeros(3)) @ _trans(-anchor)
                elif jt == _SLIDE:
                    t = t @ _trans(axis * theta)
                # ball (and free, which only the world's children have): locked at qpos0
        if starts:
            names[cur] = tree.body_names[b]  # the body's last joint's link carries its name
        link[b], pose[b] = cur, t
        if cur == -1:
            continue  # fixed to the world: does not move
        if float(m.body_gravcomp[b]) != 0.0:
            raise tree.fail(
                f"body {tree.body_names[b]!r}",
                f"gravity compensation (gravcomp {float(m.body_gravcomp[b])}), an applied force the chain "
                "cannot model",
                "gravcomp 0 on the bodies of the chain",
            )
        if not starts:
            frames[tree.body_names[b]] = (cur, t)
        r = t[:3, :3] @ _quat_to_matrix(m.body_iquat[b])
        acc[cur] += inertial_to_params(
            float(m.body_mass[b]), t[:3, :3] @ m.body_ipos[b] + t[:3, 3], r @ np.diag(m.body_inertia[b]) @ r.T
        )
    # connect and weld constraints must hold rigidly: both bodies on the same link
    for e in range(int(m.neq)):
        if not bool(m.eq_active0[e]) or int(m.eq_type[e]) not in (
            int(mj.mjtEq.mjEQ_CONNECT),
            int(mj.mjtEq.mjEQ_WELD),
        ):
            continue
        ids = [int(m.eq_obj1id[e]), int(m.eq_obj2id[e])]
        if int(m.eq_objtype[e]) == int(mj.mjtObj.mjOBJ_SITE):
            ids = [int(m.site_bodyid[s]) for s in ids]
        ls = {link.get(max(x, 0)) for x in ids}
        ls = {-1 if x is None else x for x in ls}
        if len(ls) > 1:
            name = m.equality(e).name or f"equality{e}"
            raise tree.fail(
                f"equality {name!r}",
                "a connect or weld constraint between bodies on different links of the chain",
                "no closed loop through the chain",
            )
    # sites are named frames (feature points)
    taken = set(names) | set(frames) | {j.name for j in joints}
    for s in range(int(m.nsite)):
        b, name = int(m.site_bodyid[s]), m.site(s).name
        if not name or name in taken or link.get(b) in (None, -1):
            continue
        frames[name] = (link[b], pose[b] @ _pose(_quat_to_matrix(m.site_quat[s]), m.site_pos[s]))
        taken.add(name)
    links = []
    for i in range(n):
        mass, c, ic = params_to_inertial(acc[i])
        links.append(Link(names[i], mass, c, 0.5 * (ic + ic.T)))
    gravity = (
        np.zeros(3)
        if int(m.opt.disableflags) & int(mj.mjtDisableBit.mjDSBL_GRAVITY)
        else np.array(m.opt.gravity)
    )
    model_name = bytes(m.names).split(b"\0", 1)[0].decode("utf-8", "replace")
    # the chain's base frame is MuJoCo's world frame (bodies fixed to the world are composed in)
    out = cls(joints, links, gravity, model_name, frames, base_link="world")
    _add_armature(out.joints, armature)
    return out

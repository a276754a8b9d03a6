"""MJCF (MuJoCo) input for :meth:`avservo.SerialChain.from_mjcf`, through the ``mujoco`` package.

MuJoCo compiles the file (defaults, ``inertiafromgeom``, ``fullinertia``, angle units, included
files), and the chain is read from the compiled :class:`mujoco.MjModel`: body poses, inertials
(``body_mass``, ``body_ipos``, ``body_iquat``, ``body_inertia``), joint anchors and axes
(``jnt_pos``, ``jnt_axis``), ``qpos0`` (the ``ref`` of hinges), ranges, ``dof_armature`` and
``dof_damping``. ``mujoco`` is imported only when this module is used.

Before MuJoCo reads anything, the model is read here: the text and every file MuJoCo would
open (``<include>`` d files, recursively, and the assets: meshes, textures, height fields,
skins, attached models) must be regular files (a FIFO would block MuJoCo's read forever, a
device never end), and the text and the included files together at most
:data:`avservo.chain.MAX_MODEL_BYTES`.
"""

from __future__ import annotations

import math
import os
import stat
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._errors import ConfigError

INSTALL = 'pip install "avservo[mujoco]"'

# mjtJoint
_FREE, _BALL, _SLIDE, _HINGE = 0, 1, 2, 3
_JOINT_TYPES = {_FREE: "free", _BALL: "ball", _SLIDE: "slide", _HINGE: "hinge"}


def mujoco_module() -> Any:
    try:
        import mujoco
    except ImportError:
        raise ConfigError(
            "invalid mjcf: SerialChain.from_mjcf needs the mujoco package, which is not installed: "
            + INSTALL,
            "mjcf",
            f"the mujoco package ({INSTALL})",
        ) from None
    return mujoco


def load_model(mj: Any, source: Any, inertia: str = "check", repairs: list | None = None) -> Any:
    """A compiled ``MjModel`` from MJCF text (``str``/``bytes``), a file path, or an ``MjModel``.

    When MuJoCo refuses a body whose principal moments break the triangle inequality,
    ``inertia="check"`` raises a :class:`ConfigError` naming the body and the option
    ``inertia="balance"``, which repairs those bodies in an ``MjSpec`` of the model and compiles
    it again, appending an :class:`avservo.chain.InertiaRepair` per body to ``repairs``."""
    from .chain import _looks_like_xml, _read_regular_file

    expected = "an MJCF file path, the MJCF XML text, or a mujoco.MjModel"
    if isinstance(source, mj.MjModel):
        return source
    try:
        if isinstance(source, (str, bytes, bytearray)) and _looks_like_xml(source):
            text = source if isinstance(source, str) else bytes(source).decode("utf-8")
            text = text.removeprefix("\ufeff").lstrip()
            check_files(text.encode("utf-8"), os.getcwd())
            try:
                return mj.MjModel.from_xml_string(text)
            except ValueError as e:
                return _unbalanced(mj, e, lambda: mj.MjSpec.from_string(text), inertia, repairs, expected)
        if isinstance(source, (str, bytes, os.PathLike)):
            # refuses a FIFO, a directory, ... (the file, its includes, its assets) before
            # MuJoCo opens one
            path = os.fsdecode(source)
            check_files(_read_regular_file(source, "MJCF"), os.path.dirname(os.path.abspath(path)))
            try:
                return mj.MjModel.from_xml_path(path)
            except ValueError as e:
                return _unbalanced(mj, e, lambda: mj.MjSpec.from_file(path), inertia, repairs, expected)
    except UnicodeDecodeError as e:
        raise ConfigError(f"invalid mjcf: the XML text is not UTF-8: {e}", "mjcf", expected) from None
    except ValueError as e:  # MuJoCo's XML and compiler errors
        if isinstance(e, ConfigError):
            raise
        raise ConfigError(f"invalid mjcf: MuJoCo cannot load it: {e}", "mjcf", expected) from None
    raise ConfigError(f"invalid mjcf: expected {expected}, got {type(source).__name__}", "mjcf", expected)


#: The MJCF elements that name a file MuJoCo reads, and their attributes.
_FILE_ATTRIBUTES = {
    "include": ("file",),
    "mesh": ("file",),
    "hfield": ("file",),
    "skin": ("file",),
    "model": ("file",),
    "texture": ("file", "fileright", "fileleft", "fileup", "filedown", "filefront", "fileback"),
}
#: The <compiler> directory that each kind of asset is looked up in (besides ``assetdir``).
_ASSET_DIR = {"mesh": "meshdir", "skin": "meshdir", "hfield": "meshdir", "texture": "texturedir"}


def check_files(data: bytes, base: str) -> None:
    """Refuses an MJCF model (its bytes ``data``, its directory ``base``) that names a file
    MuJoCo would read which is not a regular file, or that, with its included files, is larger
    than :data:`avservo.chain.MAX_MODEL_BYTES`; each file is checked before it is read (and
    included files are read here, non-blocking). A file that does not exist is left to MuJoCo's
    own error."""
    from .chain import _Deadline, _file_kind, _read_regular_file, _size_limit

    expected = "an MJCF file path, the MJCF XML text, or a mujoco.MjModel"
    _size_limit(len(data), "MJCF", expected)
    deadline, used = _Deadline("mjcf"), [len(data)]
    dirs: dict[str, str] = {}

    def walk(data: bytes, where: str) -> None:
        try:
            root = ET.fromstring(data)
        except ET.ParseError as e:
            raise ConfigError(
                f"invalid mjcf: MuJoCo cannot load it: {where} is not well-formed XML: {e}", "mjcf", expected
            ) from None
        for comp in root.iter("compiler"):
            for key in ("meshdir", "texturedir", "assetdir"):
                if comp.get(key) is not None:
                    dirs[key] = comp.get(key, "")
        for k, el in enumerate(root.iter()):
            if k % 1024 == 0:
                deadline.check()
            for attr in _FILE_ATTRIBUTES.get(el.tag, ()):  # type: ignore[arg-type]
                name = el.get(attr)
                if not name:
                    continue
                for path in _candidates(base, el.tag, name, dirs):  # type: ignore[arg-type]
                    try:
                        st = os.stat(path)
                    except (OSError, ValueError):
                        continue  # missing: MuJoCo says so
                    if not stat.S_ISREG(st.st_mode):
                        raise ConfigError(
                            f"invalid mjcf: <{el.tag} {attr}={name!r}> in {where}: {path!r} is not a "
                            f"regular file ({_file_kind(st.st_mode)}), which MuJoCo would read",
                            "mjcf",
                            "files MuJoCo reads (includes, meshes, textures) that are regular files",
                        )
                    if el.tag == "include":
                        inner = _read_regular_file(path, "MJCF", used[0])
                        used[0] += len(inner)
                        walk(inner, repr(path))
                    break

    walk(data, "the model")


def _candidates(base: str, tag: str, name: str, dirs: dict[str, str]) -> list[str]:
    """The paths MuJoCo may open for a file ``name`` of an element ``tag`` of a model in
    ``base``: its own directory (``meshdir`` or ``texturedir``), ``assetdir``, and ``base``."""
    if os.path.isabs(name):
        return [name]
    out = []
    for key in (_ASSET_DIR.get(tag), "assetdir"):
        if key and key in dirs:
            out.append(os.path.join(base, dirs[key], name))
    out.append(os.path.join(base, name))
    return out


#: The start of MuJoCo's message for a body that breaks the triangle inequality ("inertia must
#: satisfy A + B >= C; use 'balanceinertia' to fix").
_TRIANGLE_REFUSAL = "inertia must satisfy A + B >= C"


def _unbalanced(
    mj: Any, error: ValueError, spec_of: Any, inertia: str, repairs: list | None, expected: str
) -> Any:
    """MuJoCo refused the model with ``error``: re-raised as a ConfigError, naming the body and
    ``inertia="balance"`` when it is the triangle inequality, or, with ``inertia="balance"``,
    the model with those bodies repaired (``spec_of()`` parses it again as an ``MjSpec``)."""
    from .chain import INERTIA_BALANCE_MARGIN, _balance_hint, _triangle_text

    if isinstance(error, ConfigError) or _TRIANGLE_REFUSAL not in str(error):
        raise error
    first = str(error).split("\n", 1)[0]
    has_spec = hasattr(mj, "MjSpec")
    if inertia == "check":
        found = _unphysical_bodies(mj, spec_of(), 0.0) if has_spec else []
        if found:
            _, name, _, w = found[0]
            where = f"body {name!r} <inertial>"
            why = "principal moments with each <= the sum of the other two, as for every rigid body"
            raise ConfigError(
                f"invalid MJCF: {where}: {_triangle_text(w)}, which MuJoCo refuses ({first}); "
                f"{_balance_hint('SerialChain.from_mjcf')} (expected {why})",
                f"mjcf {where}",
                why,
            ) from None
        raise ConfigError(
            f"invalid mjcf: MuJoCo cannot load it: {error}; {_balance_hint('SerialChain.from_mjcf')}",
            "mjcf",
            expected,
        ) from None
    if not has_spec:
        raise ConfigError(
            f'invalid inertia: "balance" needs mujoco.MjSpec (mujoco >= 3.2) to repair an MJCF model; '
            f"this mujoco {getattr(mj, '__version__', '?')} has none. MuJoCo refused the model: {first}",
            "inertia",
            'mujoco >= 3.2 for inertia="balance" on MJCF, or "check"',
        ) from None
    spec = spec_of()
    done: list = []
    # first the bodies that break the inequality; then, if MuJoCo's own diagonalization still
    # puts one on the wrong side, those within half the margin the repair leaves
    for margin in (0.0, 0.5 * INERTIA_BALANCE_MARGIN):
        for body, name, tensor, _ in _unphysical_bodies(mj, spec, margin):
            done.append(_repair_body(body, name, tensor))
        try:
            model = spec.compile()
        except ValueError as e:
            if _TRIANGLE_REFUSAL not in str(e):
                raise ConfigError(
                    f"invalid mjcf: MuJoCo cannot load it after balancing its inertias: {e}", "mjcf", expected
                ) from None
            error = e
            continue
        if repairs is not None:
            repairs.extend(done)
        return model
    raise ConfigError(
        f"invalid mjcf: MuJoCo still refuses an inertia after balancing every explicit <inertial> "
        f"(an inertia from geoms or a mesh?): {error}",
        "mjcf",
        expected,
    ) from None


def _unphysical_bodies(mj: Any, spec: Any, margin: float) -> list[tuple[Any, str, NDArray[np.float64], Any]]:
    """``(spec body, name, tensor in its <inertial> frame, principal moments)`` of the bodies
    whose explicit ``<inertial>`` MuJoCo uses and whose principal moments ``I_1 <= I_2 <= I_3``
    have ``I_1 + I_2 - I_3 < margin * trace`` (``margin`` 0: those that break the triangle
    inequality). Bodies with a negative moment are left to MuJoCo's own refusal."""
    from .chain import _principal

    kinds = mj.mjtInertiaFromGeom
    from_geoms = int(spec.compiler.inertiafromgeom)
    auto = int(kinds.mjINERTIAFROMGEOM_AUTO)
    if from_geoms == int(kinds.mjINERTIAFROMGEOM_TRUE):
        return []  # every inertia comes from the geoms
    out = []
    for i, body in enumerate(spec.bodies):
        if i == 0 or (from_geoms == auto and not bool(body.explicitinertial)):
            continue  # the world, or a body whose inertia comes from its geoms
        tensor = _spec_tensor(body)
        if not np.all(np.isfinite(tensor)):
            continue
        w, _ = _principal(tensor)
        if w[0] < 0 or not w[0] + w[1] - w[2] < margin * float(w.sum()):
            continue
        out.append((body, body.name or f"body{i}", tensor, w))
    return out


def _spec_tensor(body: Any) -> NDArray[np.float64]:
    """The inertia tensor of a spec body's ``<inertial>``, in its frame: ``fullinertia`` (M11,
    M22, M33, M12, M13, M23) when given, else the diagonal ``diaginertia``."""
    full = np.asarray(body.fullinertia, dtype=float)
    if not np.isnan(full[0]):
        xx, yy, zz, xy, xz, yz = (float(v) for v in full)
        return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    return np.diag(np.asarray(body.inertia, dtype=float))


def _repair_body(body: Any, name: str, tensor: NDArray[np.float64]) -> Any:
    """Balance a spec body's ``<inertial>`` in place (in the form it was written) and return the
    :class:`avservo.chain.InertiaRepair`."""
    from .chain import _repair

    out, rec = _repair(f"mjcf body {name!r} <inertial>", name, tensor)
    if not np.isnan(float(np.asarray(body.fullinertia, dtype=float)[0])):
        body.fullinertia = [out[0, 0], out[1, 1], out[2, 2], out[0, 1], out[0, 2], out[1, 2]]
    else:
        body.inertia = np.diag(out).tolist()
    return rec


class MjcfOrigin:
    """The compiled MJCF a chain was read from (:meth:`avservo.SerialChain.from_mjcf`), which
    ``avservo.simulate(sc, plant="mujoco")`` runs as the plant: ``model`` (the ``MjModel``,
    never changed: each run steps a copy), ``label`` (the file's name, "MJCF" for text, "MjModel"
    for a model) and the chain as it was read, to refuse a chain edited since (its armature and
    friction excepted: they are written into the run's copy). Shared, not copied, by the
    chain's copies."""

    #: The chain's fields a run writes into the model instead of requiring them unchanged.
    WRITTEN = ("armature", "friction")

    def __init__(self, model: Any, source: Any, chain: Any) -> None:
        self.model = model
        if isinstance(source, (str, os.PathLike)) and not (isinstance(source, str) and _xml_text(source)):
            self.label = os.path.basename(os.fspath(source))
        else:
            self.label = "MjModel" if type(source).__name__ == "MjModel" else "MJCF"
        self._read = self._fields(chain)

    @classmethod
    def _fields(cls, chain: Any) -> dict[str, Any]:
        d = chain.to_core()
        return {k: v for k, v in d.items() if k not in cls.WRITTEN}

    def check(self, chain: Any) -> None:
        """Refuses a chain whose kinematics, inertias, gravity or limits differ from the MJCF's."""
        now = self._fields(chain)
        for k, v in self._read.items():
            if not np.array_equal(np.asarray(now[k], dtype=object), np.asarray(v, dtype=object)):
                raise ConfigError(
                    f"invalid robot: plant='mujoco' runs the MJCF {self.label!r} the chain was read "
                    f"from, but the chain's {k!r} was changed since (only the joints' armature and "
                    "friction can be); run the edited chain on "
                    "plant=avservo.plants.mujoco.rebuilt_model(scenario), or edit the MJCF",
                    "robot",
                    "the chain as SerialChain.from_mjcf read it",
                )

    def __copy__(self) -> MjcfOrigin:
        return self

    def __deepcopy__(self, memo: dict[int, Any]) -> MjcfOrigin:
        return self


def _xml_text(source: str) -> bool:
    from .chain import _looks_like_xml

    return bool(_looks_like_xml(source))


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
        from . import _convert as cv
        from .chain import _real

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
    from .chain import (
        Joint,
        Link,
        _add_armature,
        _Deadline,
        _pose,
        _rot_axis,
        inertial_to_params,
        params_to_inertial,
    )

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
    _add_armature(out, armature)
    return out

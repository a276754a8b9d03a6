"""MJCF (MuJoCo) input for :meth:`avservo.SerialChain.from_mjcf`, through the ``mujoco`` package:
the model loaded and compiled, its inertias balanced on request, and the record of the file a
chain came from (:class:`MjcfOrigin`, the plant of ``plant="mujoco"``).

MuJoCo compiles the file (defaults, ``inertiafromgeom``, ``fullinertia``, angle units, included
files), and :mod:`avservo.models.mjcf_tree` reads the chain from the compiled
:class:`mujoco.MjModel`. ``mujoco`` is imported only when this module is used.

Before MuJoCo reads anything, the model is read here: the text and every file MuJoCo would
open (``<include>`` d files, recursively, and the assets: meshes, textures, height fields,
skins, attached models) must be regular files (a FIFO would block MuJoCo's read forever, a
device never end), and the text and the included files together at most
:data:`avservo.models.files.MAX_MODEL_BYTES`.
"""

from __future__ import annotations

import os
import stat
import xml.etree.ElementTree as ET
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._errors import ConfigError
from .files import _Deadline, _file_kind, _looks_like_xml, _read_regular_file, _size_limit
from .inertia import INERTIA_BALANCE_MARGIN, _balance_hint, _principal, _repair, _triangle_text

INSTALL = 'pip install "avservo[mujoco]"'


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
    it again, appending an :class:`avservo.models.inertia.InertiaRepair` per body to ``repairs``."""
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
    than :data:`avservo.models.files.MAX_MODEL_BYTES`; each file is checked before it is read (and
    included files are read here, non-blocking). A file that does not exist is left to MuJoCo's
    own error."""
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
    :class:`avservo.models.inertia.InertiaRepair`."""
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
    return bool(_looks_like_xml(source))

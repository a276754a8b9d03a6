"""Denavit–Hartenberg input (:meth:`avservo.SerialChain.from_dh`): the table and the inertials
validated, the chain built by the Rust core, the DH frames added."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .. import _convert as cv
from .geometry import _pose, _rot_x, inertial_to_params
from .parts import _call, _matrix


def build_chain(
    cls: Any,
    rows: ArrayLike,
    convention: str,
    masses: ArrayLike | None,
    coms: ArrayLike | None,
    inertias: ArrayLike | None,
    armature: ArrayLike | None,
    friction: ArrayLike | None,
    gravity: ArrayLike,
    limits: ArrayLike | None,
    joint_names: list[str] | None,
    name: str,
) -> Any:
    """The chain of :meth:`avservo.SerialChain.from_dh` (built by ``cls.from_core``)."""
    conv = {"standard": False, "modified": True}
    if convention not in conv:
        raise cv._fail("convention", "'standard' or 'modified'", convention)
    try:
        r = np.asarray(rows, dtype=float)
    except (TypeError, ValueError):
        r = None
    if r is None or r.ndim != 2 or r.shape[1] != 4 or r.shape[0] == 0:
        raise cv._fail("rows", "an (n, 4) array of (theta_offset, d, a, alpha) rows", rows)
    n = r.shape[0]
    r = _matrix(r, (n, 4), "rows")
    m = np.zeros(n) if masses is None else np.asarray(cv.vector(masses, n, "masses", nonneg=True))
    c = np.zeros((n, 3)) if coms is None else _matrix(coms, (n, 3), "coms")
    ic = np.zeros((n, 3, 3)) if inertias is None else _matrix(inertias, (n, 3, 3), "inertias")
    arm = np.zeros(n) if armature is None else np.asarray(cv.vector(armature, n, "armature", nonneg=True))
    fr = np.zeros(n) if friction is None else np.asarray(cv.vector(friction, n, "friction", nonneg=True))
    g = np.asarray(cv.vector(gravity, 3, "gravity"))
    lim = None
    if limits is not None:
        try:
            lim = np.asarray(limits, dtype=float)
        except (TypeError, ValueError):
            lim = np.full((0,), np.nan)
        if lim.shape != (n, 2) or np.isnan(lim).any() or np.any(lim[:, 0] > lim[:, 1]):
            raise cv._fail("limits", f"an ({n}, 2) array of [lower, upper] rows, lower <= upper", limits)
    if joint_names is not None and (len(joint_names) != n or len(set(joint_names)) != n):
        raise cv._fail("joint_names", f"{n} distinct names", joint_names)
    params = np.array([inertial_to_params(m[i], c[i], ic[i]) for i in range(n)])
    d, flange = _call("chain_from_dh", r, conv[convention], params, arm, fr, g)
    if joint_names is not None:
        d = dict(d, joint_names=[str(s) for s in joint_names])
    chain = cls.from_core(d, name=name)
    if lim is not None:
        for j, (lo, hi) in zip(chain.joints, lim, strict=True):
            j.lower, j.upper = float(lo), float(hi)
    for i in range(n):
        if conv[convention]:
            t = np.eye(4)
        else:
            _, dd, aa, al = r[i]
            t = _pose(_rot_x(al), [aa, 0.0, dd])
        chain.frames[f"dh{i + 1}"] = (i, t)
    chain.frames["flange"] = (n - 1, np.asarray(flange, dtype=float).reshape(4, 4))
    return chain

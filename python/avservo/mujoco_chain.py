"""Any :class:`avservo.SerialChain` as a MuJoCo model, and the Section IV controller
(the chain controller of :class:`avservo.AdaptiveController`) driving it: an independent physics
engine as the plant of a chain :class:`avservo.Scenario`.

``mjcf_chain(chain, points, camera)`` writes nested bodies, one per joint: the body sits at the
joint's origin (``pos``, ``quat`` from ``origin_xyz``, ``origin_rotation``), carries a hinge about
the joint's axis with the joint's ``armature`` and viscous ``damping`` (= friction), and an
explicit ``<inertial>`` (mass, centre of mass, the full tensor about the centre of mass). Each
feature point is a site ``point{i}`` on its link; the camera (for rendering only) is a MuJoCo
camera at the pinhole's pose. Gravity is the chain's, contacts are disabled, the integrator is
RK4, and every joint has a motor with gear 1 and no limits. Joint limits are not enforced (as in
avservo's own plant; joint-limit avoidance is a null-space objective of the controller).

MuJoCo requires each body's principal moments to obey the triangle inequality and a positive
mass; a link that does not (the PUMA 560's link 1 of the classic tables is a lone 0.35 kg m^2
about its axis) raises :class:`avservo.ConfigError`. A massless link that carries inertia gets
a mass of 1e-9 kg at its frame origin.

:class:`avservo.mujoco_plant.MujocoPlant` drives this model in the core's one sampled-data loop
(``avservo.simulate(scenario, plant="mujoco")``): the points' positions and velocities come from
MuJoCo's sites (``site_xpos`` and ``mj_jacSite``), projected through the scenario's true camera.
MuJoCo is optional: this module imports without it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _convert as cv
from ._errors import ConfigError
from .models.pinhole import PinholeCamera

__all__ = ["mjcf_chain"]


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError as e:  # pragma: no cover - exercised only without mujoco
        raise ImportError("the MuJoCo plant needs MuJoCo: pip install mujoco (or avservo[mujoco])") from e
    return mujoco


def _f(v: Any) -> str:
    return " ".join(repr(float(x)) for x in np.ravel(v))


def _quat(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    t = np.trace(r)
    if t > 0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = [0.0] * 4
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    q = np.array(q)
    return q / np.linalg.norm(q)


def _resolved(chain: Any, points: Any) -> list[tuple[int, NDArray[np.float64]]]:
    out = []
    for i, p in enumerate(points or ()):
        link, offset = (p.link, p.offset) if hasattr(p, "link") else p
        try:
            out.append(chain.resolve_point(link, offset))
        except ConfigError as e:
            raise cv._fail(f"points[{i}]", "a point on the chain (link, offset)", e) from None
    return out


def mjcf_chain(
    chain: Any,
    points: Any = (),
    camera: PinholeCamera | None = None,
    timestep: float = 5e-4,
    image_size: tuple[int, int] = (640, 480),
) -> str:
    """The MJCF of ``chain`` (an :class:`avservo.SerialChain`) with a site ``point{i}`` per
    feature point (``FeaturePoint`` or ``(link, offset)``) and, if given, the camera ``camera``
    (its ``fovy`` from alpha_y and the image height; rendering only)."""
    h = cv.scalar(timestep, "timestep", positive=True)
    sites: dict[int, list[str]] = {}
    for i, (link, off) in enumerate(_resolved(chain, points)):
        sites.setdefault(link, []).append(f'<site name="point{i}" pos="{_f(off)}" size="0.008"/>')
    body_open = []
    for i, (j, lk) in enumerate(zip(chain.joints, chain.links, strict=True)):
        mass = float(lk.mass)
        inertia = np.asarray(lk.inertia, dtype=float)
        ev = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
        tol = 1e-12 * max(1.0, float(ev.max()))
        if ev[0] + ev[1] < ev[2] - tol:
            raise cv._fail(
                f"robot.links[{i}] ({lk.name}).inertia",
                "principal moments obeying the triangle inequality (MuJoCo requires a physical body)",
                f"principal moments {ev[0]:.4g}, {ev[1]:.4g}, {ev[2]:.4g}",
            )
        com = np.asarray(lk.com, dtype=float)
        if mass <= 0.0:
            mass, com = 1e-9, np.zeros(3)
        full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
        rng = ' limited="false"'  # as avservo's own plant: limits are the null space's business
        quat = _f(_quat(np.asarray(j.origin_rotation, float)))
        body_open.append(
            f'<body name="{lk.name}" pos="{_f(j.origin_xyz)}" quat="{quat}">'
            f'<joint name="{j.name}" type="hinge" axis="{_f(j.axis)}" armature="{float(j.armature)!r}" '
            f'damping="{float(j.friction)!r}"{rng}/>'
            f'<inertial pos="{_f(com)}" mass="{mass!r}" fullinertia="{_f(full)}"/>'
            + "".join(sites.get(i, []))
        )
    bodies = "".join(body_open) + "</body>" * len(body_open)
    cam = ""
    if camera is not None:
        r = np.asarray(camera.rotation, dtype=float)
        fovy = math.degrees(2.0 * math.atan(0.5 * image_size[1] / float(camera.alpha_y)))
        cam = (
            f'<camera name="camera" pos="{_f(camera.position)}" '
            f'xyaxes="{_f(np.concatenate([r[:, 0], -r[:, 1]]))}" fovy="{fovy!r}"/>'
        )
    act = "".join(f'<motor joint="{j.name}" gear="1" ctrllimited="false"/>' for j in chain.joints)
    g = _f(chain.gravity_acceleration)
    return (
        f'<mujoco model="avservo_chain"><compiler angle="radian" autolimits="false"/>'
        f'<option timestep="{h!r}" integrator="RK4" gravity="{g}"><flag contact="disable"/></option>'
        f"<worldbody>{cam}{bodies}</worldbody><actuator>{act}</actuator></mujoco>"
    )


class _View:
    """The camera's exact view of the sites point0..point{m-1} of a model of :func:`mjcf_chain`
    at the current (forward-computed) state: ``view()`` returns the true depths (m,), the image
    points and their velocities (2m each, ``[u0, v0, u1, ...]``) through the pinhole
    ``camera``."""

    def __init__(self, mujoco: Any, model: Any, data: Any, camera: PinholeCamera, m: int) -> None:
        self._mj, self._model, self._data = mujoco, model, data
        self._sids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"point{i}") for i in range(m)]
        self._r = np.asarray(camera.rotation, dtype=float).T  # rows: the camera's u, v, optical axes
        self._c = np.asarray(camera.position, dtype=float)
        self._a = np.array([camera.alpha_x, camera.alpha_y], dtype=float)
        self._p0 = np.array([camera.u0, camera.v0], dtype=float)
        self._jac = np.zeros((3, model.nv))

    def __call__(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        mujoco, model, data = self._mj, self._model, self._data
        m = len(self._sids)
        z, x, xd = np.zeros(m), np.zeros((m, 2)), np.zeros((m, 2))
        for i, sid in enumerate(self._sids):
            mujoco.mj_jacSite(model, data, self._jac, None, sid)
            p = self._r @ (data.site_xpos[sid] - self._c)
            pd = self._r @ (self._jac @ data.qvel)
            z[i] = p[2]
            x[i] = self._a * p[:2] / p[2] + self._p0
            xd[i] = (self._a * pd[:2] - (x[i] - self._p0) * pd[2]) / p[2]
        return z, x.ravel(), xd.ravel()

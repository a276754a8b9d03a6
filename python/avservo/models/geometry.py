"""Rotations, poses and rigid-body inertials of serial chains: URDF roll-pitch-yaw, rotations
about an axis (Rodrigues), 4x4 homogeneous poses, and the 10 standard inertial parameters of a
link about its frame origin (Pinocchio's order)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["inertial_to_params", "matrix_to_rpy", "params_to_inertial", "rpy_to_matrix"]


def _rot_x(a: float) -> NDArray[np.float64]:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> NDArray[np.float64]:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> NDArray[np.float64]:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_to_matrix(rpy: ArrayLike) -> NDArray[np.float64]:
    """URDF roll-pitch-yaw to a rotation matrix: ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = (float(v) for v in np.asarray(rpy, dtype=float).reshape(3))
    return _rot_z(y) @ _rot_y(p) @ _rot_x(r)


def matrix_to_rpy(rot: ArrayLike) -> NDArray[np.float64]:
    """Roll, pitch, yaw with ``rpy_to_matrix(matrix_to_rpy(R)) == R`` to rounding, also at and
    near the gimbal lock (pitch = +-pi/2): yaw is taken first, then roll and pitch from
    ``Rz(-yaw) R = Ry(pitch) Rx(roll)``, whose entries are well conditioned everywhere."""
    r = np.asarray(rot, dtype=float).reshape(3, 3)
    yaw = math.atan2(r[1, 0], r[0, 0]) if math.hypot(r[0, 0], r[1, 0]) > 1e-12 else 0.0
    rp = _rot_z(-yaw) @ r  # = Ry(pitch) Rx(roll)
    roll = math.atan2(-rp[1, 2], rp[1, 1])
    pitch = math.atan2(-rp[2, 0], rp[0, 0])
    return np.array([roll, pitch, yaw])


def _rot_axis(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    """Rotation by ``angle`` about the unit ``axis`` (Rodrigues)."""
    k = _skew(np.asarray(axis, dtype=float))
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def _pose(rot: ArrayLike, xyz: ArrayLike) -> NDArray[np.float64]:
    t = np.eye(4)
    t[:3, :3] = rot
    t[:3, 3] = xyz
    return t


def _skew(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _shift(mass: float, c: NDArray[np.float64]) -> NDArray[np.float64]:
    """m (|c|^2 I - c c^T): the parallel-axis term."""
    return mass * (float(c @ c) * np.eye(3) - np.outer(c, c))


def inertial_to_params(mass: float, com: ArrayLike, inertia: ArrayLike) -> NDArray[np.float64]:
    """The 10 standard parameters ``[m, m c, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` about the frame
    origin (Pinocchio's ``Inertia.toDynamicParameters`` order) from mass, centre of mass and the
    inertia tensor about the centre of mass (all in that frame)."""
    c = np.asarray(com, dtype=float).reshape(3)
    io = np.asarray(inertia, dtype=float).reshape(3, 3) + _shift(mass, c)
    return np.array(
        [mass, *(mass * c), io[0, 0], io[0, 1], io[1, 1], io[0, 2], io[1, 2], io[2, 2]], dtype=float
    )


def params_to_inertial(p: ArrayLike) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """Inverse of :func:`inertial_to_params`: (mass, com, inertia about the com)."""
    p = np.asarray(p, dtype=float).reshape(10)
    m = float(p[0])
    c = p[1:4] / m if m > 0 else np.zeros(3)
    io = np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
    return m, c, io - _shift(m, c)

"""Physical inertias: the check that an inertia tensor is one of a rigid body, and the repair of
``inertia="balance"`` (:meth:`avservo.SerialChain.from_urdf`, :meth:`avservo.SerialChain.from_mjcf`),
with its warning and its records."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _convert as cv

__all__ = [
    "INERTIA_BALANCE_MARGIN",
    "INERTIA_MODES",
    "INERTIA_RTOL",
    "InertiaRepair",
    "InertiaRepairWarning",
    "balance_inertia",
]


#: Relative tolerance of the physical-inertia checks (principal moments >= 0 and the triangle
#: inequality), relative to the sum of the principal moments.
INERTIA_RTOL = 1e-9

#: ``inertia="balance"`` puts a repaired inertia this far (relative to the sum of its principal
#: moments before) inside the triangle inequality, ``I_1 + I_2 - I_3 = margin * (I_1 + I_2 + I_3)``,
#: not on it: a tensor exactly on the boundary is refused at random by an engine that
#: diagonalizes it again and compares exactly (MuJoCo 4.0 refused over a third of such rotated
#: tensors, none with this margin), while 1e-12 is far below any inertia's precision and far
#: above the rounding of a diagonalization.
INERTIA_BALANCE_MARGIN = 1e-12

#: The values of the ``inertia`` argument of :meth:`SerialChain.from_urdf` and
#: :meth:`SerialChain.from_mjcf`.
INERTIA_MODES = ("check", "balance")


class InertiaRepairWarning(UserWarning):
    """Issued by :meth:`SerialChain.from_urdf` and :meth:`SerialChain.from_mjcf` with
    ``inertia="balance"`` for every inertia they repaired (the link, the old and new principal
    moments, the relative change); :attr:`SerialChain.repairs` keeps the same records."""


class InertiaRepair(NamedTuple):
    """One inertia that ``inertia="balance"`` repaired (see :func:`balance_inertia` for the rule).

    ``where`` names it as the refusal would (``"urdf link 'b' <inertia>"``, ``"mjcf body 'b'
    <inertial>"``) and ``link`` is that URDF link or MJCF body. ``moments_before`` and
    ``moments_after`` are the principal moments (kg m^2, ascending, along the same principal
    axes); ``relative_change`` is ``|I_after - I_before|_F / |I_before|_F``. ``inertia_before`` and
    ``inertia_after`` are the 3x3 tensors in the frame the file writes them in (URDF: the
    ``<inertial><origin>`` frame; MJCF: the ``<inertial>`` frame, a diagonal for ``diaginertia``),
    so ``inertia_after`` can be written back to fix the file."""

    where: str
    link: str
    moments_before: tuple[float, float, float]
    moments_after: tuple[float, float, float]
    relative_change: float
    inertia_before: NDArray[np.float64]
    inertia_after: NDArray[np.float64]


def _inertia_mode(value: Any) -> str:
    """The ``inertia`` argument validated: ``"check"`` or ``"balance"``."""
    if isinstance(value, str) and value in INERTIA_MODES:
        return value
    raise cv._fail(
        "inertia",
        '"check" (refuse an inertia no rigid body has, the default) or "balance" (repair one that '
        "breaks the triangle inequality by the smallest change, with a warning)",
        value,
    )


def _principal(inertia: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The principal moments ``w`` (3,), ascending, and axes ``v`` (3x3, columns) of a symmetric
    inertia tensor: ``inertia = v @ diag(w) @ v.T``. A diagonal tensor's are read off exactly (its
    diagonal sorted, ``v`` a permutation); otherwise ``numpy.linalg.eigh`` of the tensor scaled
    to unit size (no overflow near 1e308), scaled back."""
    a = np.asarray(inertia, dtype=float).reshape(3, 3)
    if not np.any(a - np.diag(np.diag(a))):
        order = np.argsort(np.diag(a), kind="stable")
        return np.diag(a)[order].copy(), np.eye(3)[:, order]
    scale = float(np.abs(a).max())
    w, v = np.linalg.eigh(0.5 * (a / scale + (a / scale).T))
    return w * scale, v


def balance_inertia(
    inertia: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The rule of ``inertia="balance"``: ``(repaired tensor, principal moments before, after)``.

    With principal moments ``I_1 <= I_2 <= I_3`` that break the triangle inequality
    (``I_3 > I_1 + I_2``), the two smaller moments are raised and the largest lowered, each by
    ``s = (I_3 - I_1 - I_2 + margin) / 3`` with ``margin = INERTIA_BALANCE_MARGIN * (I_1 + I_2 +
    I_3)``, along the same principal axes: ``I' = I + s (1 - 2 e_3 e_3^T)`` (``e_3`` the axis of
    ``I_3``), which leaves ``I_1' + I_2' - I_3' = margin``. Of all the tensors that satisfy
    ``I_1 + I_2 - I_3 >= margin`` this is the nearest one, in the Frobenius norm (the set is
    convex and invariant under rotations, so its nearest point keeps the principal axes, and the
    moments move perpendicularly onto the plane ``I_1 + I_2 - I_3 = margin``), and in the
    largest change of a moment. The trace grows by ``s``. MuJoCo's ``balanceinertia`` instead
    sets all three moments to their mean (keeping the trace), a far larger change: moments 1, 1,
    2.06 become 1.353 each where this rule gives 1.02, 1.02, 2.04, and a thin rod becomes a
    sphere. A tensor that satisfies the inequality with at least that margin is returned
    unchanged (a copy). Negative moments are not repaired here: callers refuse them."""
    a = cv.array(inertia, (3, 3), "inertia", "a 3x3 inertia tensor of finite numbers")
    w, v = _principal(a)
    total = float(w.sum())
    s = (w[2] - w[0] - w[1] + INERTIA_BALANCE_MARGIN * total) / 3.0
    if not s > 0.0:
        return a.copy(), w, w.copy()
    e = v[:, 2]
    out = a + s * (np.eye(3) - 2.0 * np.outer(e, e))
    return out, w, np.array([w[0] + s, w[1] + s, w[2] - s])


def _moments_text(w: ArrayLike) -> str:
    return ", ".join(f"{float(x):.6g}" for x in w)


def _triangle_text(w: NDArray[np.float64]) -> str:
    """``principal moments a, b, c kg m^2 break the triangle inequality (c > a + b) by x %``."""
    pair = float(w[0] + w[1])
    by = f"by {100.0 * (w[2] - pair) / pair:.3g} %" if pair > 0 else "(a lone moment about one axis)"
    return (
        f"principal moments {_moments_text(w)} kg m^2 break the triangle inequality "
        f"({w[2]:.6g} > {w[0]:.6g} + {w[1]:.6g}) {by}"
    )


def _balance_hint(loader: str) -> str:
    return (
        f'pass inertia="balance" to {loader} to repair it (the smallest change of the principal '
        "moments that makes it physical, reported in a warning and in chain.repairs; MuJoCo's "
        "balanceinertia instead sets all three to their mean), or fix the file"
    )


def _repair(where: str, link: str, inertia: NDArray[np.float64]) -> tuple[NDArray[np.float64], InertiaRepair]:
    """The inertia balanced (:func:`balance_inertia`) and its record."""
    out, before, after = balance_inertia(inertia)
    rel = float(np.linalg.norm(out - inertia) / np.linalg.norm(inertia))
    rec = InertiaRepair(
        where,
        link,
        tuple(float(x) for x in before),
        tuple(float(x) for x in after),
        rel,
        np.array(inertia, dtype=float),
        out.copy(),
    )
    return out, rec


def _warn_repairs(repairs: list[InertiaRepair], loader: str) -> None:
    """One :class:`InertiaRepairWarning` per repair, pointing at the caller of ``loader``."""
    import warnings

    for r in repairs:
        b = np.asarray(r.moments_before)
        warnings.warn(
            f'{loader}(inertia="balance"): {r.where}: {_triangle_text(b)}; balanced to '
            f"{_moments_text(r.moments_after)} kg m^2 (relative change {100.0 * r.relative_change:.3g} %; "
            "the principal axes, the mass and the centre of mass are kept). Fix the file "
            "with chain.repairs[i].inertia_after to silence this.",
            InertiaRepairWarning,
            stacklevel=3,
        )

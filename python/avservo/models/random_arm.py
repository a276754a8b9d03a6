"""Random serial arms with the geometry, masses and inertias of real 6- and 7-joint arms, for
robustness studies (the stiffness check and the gain design are measured on them).

:func:`random_arm` draws one from a seeded generator. Three families, each a standard DH table
with its lengths drawn around real arms:

- ``"ur"`` (6 joints, UR3/5/10-like): shoulder height 0.08-0.20 m, upper arm 0.25-0.65 m,
  forearm 0.20-0.60 m, three wrist offsets of 0.07-0.20 m;
- ``"spherical"`` (6 joints, PUMA/KUKA/ABB-like, spherical wrist): base height 0.30-0.70 m,
  shoulder offset 0-0.20 m, upper arm 0.30-0.70 m, elbow offset 0-0.10 m, forearm 0.30-0.70 m,
  flange 0.05-0.15 m;
- ``"anthropomorphic"`` (7 joints, iiwa/Panda-like, alternating axes): base 0.30-0.40 m, upper
  arm 0.30-0.45 m, forearm 0.30-0.40 m, flange 0.08-0.15 m, and (half of them) the Panda's
  elbow offsets of 0-0.09 m.

Masses are drawn log-uniformly per role (base-side links 2-10 kg, upper arm 2-12 kg, forearm
1-5 kg, wrist links 0.3-2 kg, last link 0.1-0.8 kg: the range of UR, Panda, iiwa and PUMA
data); each link is a solid cylinder of radius 0.03-0.10 m along the segment to the previous
frame (compact when that segment is short), its centre of mass 30-70 % along it plus up to
2 cm off, its inertia tensor scaled by 0.7-1.5. Joint limits are +-pi, +-2 pi or +-(2.4..3.0)
rad at random. No armature, no friction: what a URDF gives.

``variant`` draws the variations vendor models carry (see :data:`VARIANTS`):

- ``"plain"``: as above;
- ``"damped"``: a URDF's ``<dynamics damping>``, viscous friction of 1-10 N m s/rad (log-uniform)
  on every joint, and no armature: on the light wrist it makes a passive mode that a 1 kHz
  RK4 cannot integrate (the gain design names the joint and the armature that fixes it);
- ``"geared"``: small reflected rotor inertias, 0.01-0.5 kg m^2 on the three base-side joints
  and 1e-3-0.05 kg m^2 on the wrist (log-uniform), and light damping of 0.01-0.5 N m s/rad;
- ``"top-heavy"``: heavy shoulders and light wrists, the base-side and upper-arm masses times
  1.5-2.5 and the wrist and last links' times 0.2-0.5.

The variant's draws come after the arm's own, so the same seed gives the same geometry and
masses (before the variant's scaling) in every variant.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["random_arm", "FAMILIES", "VARIANTS"]

FAMILIES = {"ur": 6, "spherical": 6, "anthropomorphic": 7}
VARIANTS = ("plain", "damped", "geared", "top-heavy")

_HALF = math.pi / 2


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _logu(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _dh(family: str, rng: np.random.Generator) -> tuple[NDArray[np.float64], list[str]]:
    """Rows (theta_offset, d, a, alpha) and the role of each link."""
    if family == "ur":
        rows = [
            (0.0, _u(rng, 0.08, 0.20), 0.0, _HALF),
            (0.0, 0.0, -_u(rng, 0.25, 0.65), 0.0),
            (0.0, 0.0, -_u(rng, 0.20, 0.60), 0.0),
            (0.0, _u(rng, 0.08, 0.20), 0.0, _HALF),
            (0.0, _u(rng, 0.07, 0.12), 0.0, -_HALF),
            (0.0, _u(rng, 0.07, 0.12), 0.0, 0.0),
        ]
        roles = ["base", "upper", "fore", "wrist", "wrist", "last"]
    elif family == "spherical":
        rows = [
            (0.0, _u(rng, 0.30, 0.70), _u(rng, 0.0, 0.20), -_HALF),
            (-_HALF, 0.0, _u(rng, 0.30, 0.70), 0.0),
            (0.0, 0.0, _u(rng, 0.0, 0.10), -_HALF),
            (0.0, _u(rng, 0.30, 0.70), 0.0, _HALF),
            (0.0, 0.0, 0.0, -_HALF),
            (0.0, _u(rng, 0.05, 0.15), 0.0, 0.0),
        ]
        roles = ["base", "upper", "fore", "wrist", "wrist", "last"]
    elif family == "anthropomorphic":
        off = _u(rng, 0.0, 0.09) if rng.uniform() < 0.5 else 0.0
        rows = [
            (0.0, _u(rng, 0.30, 0.40), 0.0, -_HALF),
            (0.0, 0.0, 0.0, _HALF),
            (0.0, _u(rng, 0.30, 0.45), off, _HALF),
            (0.0, 0.0, -off, -_HALF),
            (0.0, _u(rng, 0.30, 0.40), 0.0, _HALF),
            (0.0, 0.0, off, _HALF),
            (0.0, _u(rng, 0.08, 0.15), 0.0, 0.0),
        ]
        roles = ["base", "base", "upper", "upper", "fore", "wrist", "last"]
    else:
        raise ValueError(f"unknown family {family!r}; expected one of {sorted(FAMILIES)}")
    return np.array(rows, dtype=float), roles


_MASS = {
    "base": (2.0, 10.0),
    "upper": (2.0, 12.0),
    "fore": (1.0, 5.0),
    "wrist": (0.3, 2.0),
    "last": (0.1, 0.8),
}
_RADIUS = {
    "base": (0.05, 0.10),
    "upper": (0.04, 0.09),
    "fore": (0.035, 0.08),
    "wrist": (0.03, 0.06),
    "last": (0.03, 0.05),
}


def _frame(row: NDArray[np.float64]) -> NDArray[np.float64]:
    th, d, a, al = row
    c, s = math.cos(th), math.sin(th)
    ca, sa = math.cos(al), math.sin(al)
    return np.array(
        [[c, -s * ca, s * sa, a * c], [s, c * ca, -c * sa, a * s], [0, sa, ca, d], [0, 0, 0, 1.0]]
    )


def random_arm(seed: Any = 0, family: str | None = None, variant: str = "plain") -> Any:
    """A random arm (an :class:`avservo.SerialChain` from a DH table, with the frames
    ``"dh1"``..``"dhN"`` and ``"flange"``) from ``np.random.default_rng(seed)`` (``seed`` may
    be a Generator); ``family`` one of :data:`FAMILIES` (None: drawn too), ``variant`` one of
    :data:`VARIANTS` (see the module docs). Its ``name`` says the family, the variant (unless
    plain) and the seed."""
    from .._errors import ConfigError
    from .chain import SerialChain

    if variant not in VARIANTS:
        raise ConfigError(
            f"invalid variant: expected one of {', '.join(VARIANTS)}, got {variant!r}",
            "variant",
            f"one of {', '.join(VARIANTS)}",
        )

    if not isinstance(seed, np.random.Generator):
        from .. import _convert as cv

        seed = cv.integer(seed, "seed", lo=0, expected="an integer >= 0 or a numpy.random.Generator")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    if family is None:
        family = str(rng.choice(sorted(FAMILIES)))
    rows, roles = _dh(family, rng)
    n = len(rows)
    masses, coms, inertias = [], [], []
    for i in range(n):
        role = roles[i]
        m = _logu(rng, *_MASS[role])
        r = _u(rng, *_RADIUS[role])
        # the segment from this frame's origin back to the previous one, in this frame
        back = np.linalg.solve(_frame(rows[i]), np.array([0.0, 0.0, 0.0, 1.0]))[:3]
        length = float(np.linalg.norm(back))
        if length < 2 * r:
            axis = np.array([0.0, 0.0, 1.0])
            length = 2 * r
            com = np.zeros(3)
        else:
            axis = back / length
            com = _u(rng, 0.3, 0.7) * back
        com = com + rng.uniform(-0.02, 0.02, 3)
        ia = 0.5 * m * r * r
        it = m * (3 * r * r + length * length) / 12.0
        tensor = it * (np.eye(3) - np.outer(axis, axis)) + ia * np.outer(axis, axis)
        masses.append(m)
        coms.append(com)
        inertias.append(tensor * _u(rng, 0.7, 1.5))
    lim = []
    for _ in range(n):
        k = int(rng.integers(3))
        w = math.pi if k == 0 else 2 * math.pi if k == 1 else _u(rng, 2.4, 3.0)
        lim.append((-w, w))
    friction, armature = np.zeros(n), np.zeros(n)
    light = [r in ("wrist", "last") for r in roles]
    if variant == "damped":
        friction = np.array([_logu(rng, 1.0, 10.0) for _ in range(n)])
    elif variant == "geared":
        armature = np.array([_logu(rng, 1e-3, 0.05) if lt else _logu(rng, 0.01, 0.5) for lt in light])
        friction = np.array([_logu(rng, 0.01, 0.5) for _ in range(n)])
    elif variant == "top-heavy":
        for i in range(n):
            k = _u(rng, 0.2, 0.5) if light[i] else _u(rng, 1.5, 2.5) if roles[i] in ("base", "upper") else 1.0
            masses[i] *= k
            inertias[i] = inertias[i] * k
    tag = "" if variant == "plain" else f"{variant}-"
    name = f"random-{family}-{tag}{seed if not isinstance(seed, np.random.Generator) else 'rng'}"
    arm = SerialChain.from_dh(
        rows,
        masses=masses,
        coms=coms,
        inertias=inertias,
        limits=lim,
        joint_names=[f"j{i + 1}" for i in range(n)],
        name=name,
    )
    for j, f, a in zip(arm.joints, friction, armature, strict=True):
        j.friction, j.armature = float(f), float(a)
    return arm

"""The finite ranges of a scenario's numbers, in one table.

A number can be finite and still mean nothing: a link of 1e308 m, a mass of 1e-300 kg, a gain
of 5e-324, a joint that turns 1e308 rad/s. Each kind of quantity has a range here, and every
setting of that kind is refused outside it, by the validation that runs before anything else
(:meth:`avservo.Scenario.validate`): a :class:`avservo.ConfigError` naming the field, with the
range in the message, e.g.::

    invalid robot.link_lengths: expected a vector of 3 finite numbers >= 0, each 0 or within
    1e-6..1000 m, got [1e+308, 0.5, 0.5]

The ranges are wide (they refuse absurd values, not unusual ones): the table of
``docs/robustness.md`` lists them, and :func:`markdown` prints it. Speeds have a second bound,
like a Courant number: a joint's initial speed and the desired path's angular rate may turn at
most :data:`MAX_TURN_PER_STEP` rad in one integration step (``dt``, or the sampled loop's
``1 / (control_rate_hz x substeps)``).

The constants are module attributes; a program that needs another range may replace one
(``avservo.ranges.MASS = avservo.ranges.Range(...)``) before it builds its scenarios.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Range", "MAX_TURN_PER_STEP", "markdown", "NAMES"]


#: Arrays up to this size are checked entry by entry in Python (faster than numpy's calls).
_SMALL = 64


@dataclass(frozen=True)
class Range:
    """Values within ``lo..hi`` (``unit``), and also 0 when ``zero`` (a massless link, no
    armature) and +inf when ``inf`` (no limit)."""

    lo: float
    hi: float
    unit: str
    zero: bool = False
    inf: bool = False

    def contains(self, a: np.ndarray) -> bool:
        """Whether every entry of ``a`` is in the range."""
        if isinstance(a, float):  # a Python float or a numpy float64: without numpy's calls
            return self._holds(float(a))
        a = np.asarray(a, dtype=float)
        if a.size <= _SMALL:  # a scenario's vectors: the same comparisons, entry by entry
            return all(self._holds(v) for v in a.ravel().tolist())
        ok = (a >= self.lo) & (a <= self.hi)
        if self.zero:
            ok |= a == 0
        if self.inf:
            ok |= a == math.inf
        return bool(ok.all())

    def _holds(self, v: float) -> bool:
        """Whether the number ``v`` is in the range (False for NaN)."""
        return self.lo <= v <= self.hi or self.zero and v == 0 or self.inf and v == math.inf

    def contains_magnitudes(self, a: np.ndarray) -> bool:
        """Whether the magnitude of every nonzero entry of ``a`` is in the range (the entries of
        a matrix, whose zeros are structure)."""
        a = np.asarray(a, dtype=float)
        if a.size <= _SMALL:
            return all(v == 0 or self.lo <= abs(v) <= self.hi for v in a.ravel().tolist())
        m = np.abs(a)
        m = m[m != 0]
        return bool(((m >= self.lo) & (m <= self.hi)).all())

    def text(self) -> str:
        """The range in words, e.g. ``0 or within 1e-6..1000 m``."""
        return _text(self)


@functools.lru_cache(maxsize=256)
def _text(r: Range) -> str:
    """:meth:`Range.text` (every validation builds its expected form in words: once per range)."""
    unit = f" {r.unit}" if r.unit else ""
    core = f"within {_num(r.lo)}..{_num(r.hi)}{unit}"
    if r.zero:
        core = "0 or " + core
    if r.inf:
        core += " (or inf for none)"
    return core


def _num(v: float) -> str:
    """1e-06 as ``1e-6``, 1e+15 as ``1e15``, 1000 as ``1000``."""
    if v == 0 or 1e-2 <= abs(v) < 1e4:
        return f"{v:g}"
    mantissa, exponent = f"{v:.0e}".split("e")
    return f"{mantissa}e{int(exponent)}"


#: Link lengths; distances and depths (the paper camera's, an IBVS fixed depth); centres of
#: mass along a link; a rendered camera's marker and arm radii (m).
LENGTH = Range(1e-6, 1e3, "m", zero=True)
#: Coordinates: joint origins, centres of mass, point offsets, camera positions and heights (m).
POSITION = Range(-1e3, 1e3, "m")
#: Link masses (kg).
MASS = Range(1e-9, 1e6, "kg", zero=True)
#: Moments of inertia (kg m^2); the entries of a chain link's inertia tensor are at most
#: its upper end in magnitude.
INERTIA = Range(1e-15, 1e6, "kg m^2", zero=True)
#: Reflected rotor inertia of a joint (kg m^2).
ARMATURE = Range(1e-15, 1e6, "kg m^2", zero=True)
#: Viscous joint friction (N m s/rad).
FRICTION = Range(1e-15, 1e6, "N m s/rad", zero=True)
#: Gravity, each component (m/s^2).
GRAVITY = Range(-1e3, 1e3, "m/s^2")
#: Joint angles: initial, rest postures, position limits (which may also be -inf or inf) (rad).
ANGLE = Range(-1e3, 1e3, "rad")
#: Joint speeds (initial qd0) and the desired path's angular rate omega (rad/s); see also
#: :data:`MAX_TURN_PER_STEP`.
SPEED = Range(-1e3, 1e3, "rad/s")
#: Control and frame rates (Hz).
RATE = Range(1e-3, 1e6, "Hz")
#: Cut-off frequencies of the velocity filters (Hz; inf: the raw difference).
CUTOFF = Range(1e-3, 1e9, "Hz", inf=True)
#: The integration step dt and the run's duration (s).
TIME = Range(1e-9, 1e7, "s")
#: A camera's latency and a rendered camera's exposure (s).
LATENCY = Range(0.0, 1e3, "s")
#: Focal lengths in pixels, alpha_x and alpha_y (px).
FOCAL = Range(1e-3, 1e9, "px")
#: Image coordinates: principal points, path centres (px).
PIXEL = Range(-1e9, 1e9, "px")
#: Image sizes: path radii, pixel noise and quantisation (px).
PIXEL_SIZE = Range(1e-9, 1e9, "px", zero=True)
#: A rendered camera's image noise (8-bit levels).
LEVEL = Range(0.0, 255.0, "levels")
#: A rendered camera's hue tolerance (OpenCV hue units, 0-180 for the circle).
HUE = Range(1e-3, 90.0, "hue units")
#: Encoder resolution (rad).
RESOLUTION = Range(1e-12, 1.0, "rad", zero=True)
#: Actuator torque limits (N m) and rate limits (N m/s); a model's joint effort (N m) and
#: velocity (rad/s) limits.
TORQUE = Range(1e-9, 1e15, "N m, N m/s or rad/s", inf=True)
#: Gains of the controllers and the adaptation laws: a number, the diagonal entries, or the
#: entries of a matrix in magnitude; alpha, the IBVS lambda and the null-space gains.
GAIN = Range(1e-30, 1e15, "")
#: Estimated parameters: the initial dynamic and uncertain quantities, projection bounds.
PARAMETER = Range(-1e12, 1e12, "")

#: The angle a joint's initial speed and the desired path's angular rate may turn in one
#: integration step (rad): ``|qd0_i| h <= 1`` and ``|omega| h <= 1``.
MAX_TURN_PER_STEP = 1.0

#: The ranges by name, in the order of the documentation's table.
NAMES = (
    "LENGTH",
    "POSITION",
    "MASS",
    "INERTIA",
    "ARMATURE",
    "FRICTION",
    "GRAVITY",
    "ANGLE",
    "SPEED",
    "RATE",
    "CUTOFF",
    "TIME",
    "LATENCY",
    "FOCAL",
    "PIXEL",
    "PIXEL_SIZE",
    "LEVEL",
    "HUE",
    "RESOLUTION",
    "TORQUE",
    "GAIN",
    "PARAMETER",
)


def get(name: str) -> Range:
    """The range of this name in force (a program may have replaced the constant)."""
    return globals()[name]


def markdown() -> str:
    """The table of ranges as Markdown (name, range, what it bounds)."""
    import inspect

    src = inspect.getsource(inspect.getmodule(markdown))  # type: ignore[arg-type]
    lines = ["| range | values | for |", "|---|---|---|"]
    for name in NAMES:
        doc = _doc_of(src, name)
        doc = doc.replace(":data:", "")
        lines.append(f"| `{name}` | {get(name).text()} | {doc} |")
    return "\n".join(lines) + "\n"


def _doc_of(src: str, name: str) -> str:
    """The ``#:`` comment above ``name = Range(...)`` in this module's source."""
    out: list[str] = []
    for line in src.splitlines():
        s = line.strip()
        if s.startswith("#:"):
            out.append(s[2:].strip())
        elif s.startswith(f"{name} = Range("):
            return " ".join(out)
        else:
            out = []
    return ""

"""The exact identity of a serial chain's numbers (:func:`fingerprint`), by which
:meth:`avservo.SerialChain.to_core` keeps its last conversion, and the copy it hands out
(:func:`copied`)."""

from __future__ import annotations

from typing import Any

import numpy as np


class _Unkeyed(Exception):
    """A value :func:`fingerprint` does not key (the conversion then runs every time)."""


def _key(v: Any) -> Any:
    """A value's exact identity for :func:`fingerprint`: its type and its contents (an
    array's dtype, shape and bytes; a float's bits, so that -0.0 is not 0.0; an integer or
    string itself; a list or tuple entry by entry)."""
    if isinstance(v, np.ndarray):
        return ("a", v.dtype.str, v.shape, v.tobytes())
    if isinstance(v, (float, np.floating)):
        return (type(v).__name__, float(v).hex())
    if v is None or isinstance(v, (bool, int, str, np.integer, np.bool_)):
        return (type(v).__name__, v)
    if isinstance(v, (list, tuple)):
        return (type(v).__name__, tuple(_key(x) for x in v))
    raise _Unkeyed


def fingerprint(chain: Any) -> Any:
    """Everything :meth:`avservo.SerialChain.to_core` reads, as a comparable value (None when a
    field holds something else than arrays, numbers, strings and lists of them)."""
    try:
        key = (
            _key(chain.gravity_acceleration),
            tuple(tuple(_key(getattr(j, f)) for f in _JOINT_KEYS) for j in chain.joints),
            tuple((_key(lk.mass), _key(lk.com), _key(lk.inertia)) for lk in chain.links),
        )
    except (_Unkeyed, AttributeError, TypeError):
        return None
    return key


#: The joint fields :meth:`avservo.SerialChain.to_core` reads.
_JOINT_KEYS = (
    "name",
    "origin_xyz",
    "origin_rotation",
    "axis",
    "lower",
    "upper",
    "effort",
    "velocity",
    "armature",
    "friction",
)


def copied(d: dict[str, Any]) -> dict[str, Any]:
    """A copy of a converted chain whose arrays and lists are its own."""
    return {
        k: (v.copy() if isinstance(v, np.ndarray) else list(v) if isinstance(v, list) else v)
        for k, v in d.items()
    }

"""What the property suite (test_properties.py) and the settings walk (test_campaign.py) share:
the outcome classes of a case (the columns of scripts/campaign.py's table), the check that a
result is finite, and the dotted paths of a scenario's settings."""

from __future__ import annotations

import re
from typing import Any

import numpy as np

#: Outcome classes (the columns of the campaign's table).
GOOD, UNCLEAR, WRONG_TYPE, ACCEPTED, LEAK, PANIC = (
    "good",
    "unclear error",
    "wrong exception type",
    "bad value accepted",
    "NaN/inf leak",
    "panic",
)


def arrays_of(res: Any):
    """The float arrays of a result (SimResult, dict)."""
    items = res.items() if isinstance(res, dict) else vars(res).items()
    for k, v in items:
        if isinstance(v, np.ndarray) and v.dtype.kind == "f":
            yield k, v


def nonfinite(res: Any) -> str | None:
    """The name of a float array of a result that is not finite (None if all are)."""
    for k, v in arrays_of(res):
        if not np.all(np.isfinite(v)):
            return k
    return None


def get_path(obj: Any, path: str) -> Any:
    """The setting at a dotted path (``robot.links[2].mass``)."""
    for part in path.split("."):
        m = re.match(r"^(\w+)(?:\[(\d+)\])?$", part)
        assert m is not None, path
        obj = getattr(obj, m.group(1))
        if m.group(2) is not None:
            obj = obj[int(m.group(2))]
    return obj


def set_path(obj: Any, path: str, value: Any) -> None:
    parts = path.split(".")
    parent = get_path(obj, ".".join(parts[:-1])) if len(parts) > 1 else obj
    setattr(parent, parts[-1], value)


def diverged(e: Any) -> tuple[str, str]:
    """The class of a DivergenceError: it says why, and its ``partial`` is finite."""
    if not isinstance(e.cause, str) or not e.cause:
        return UNCLEAR, f"DivergenceError without a cause: {e}"
    if e.partial is not None:
        bad = nonfinite(e.partial)
        if bad:
            return LEAK, f"partial.{bad} of DivergenceError({e.cause})"
    return GOOD, "DivergenceError"


def unexpected(e: BaseException) -> tuple[str, str]:
    """The class of an exception no public function should raise: a panic, or a builtin."""
    if type(e).__name__ == "PanicException":
        return PANIC, repr(e)[:300]
    return WRONG_TYPE, f"{type(e).__name__}: {e}"[:300]

"""The memory a run or a batch records, checked before anything is allocated.

A recorded run holds ``rows x columns`` numbers of 8 bytes: every recorded array (t, q, qd, the
image arrays, u, the depths, s, the estimates and V), continuous or sampled, for the paper's arm
and any chain. A batch (:func:`avservo.simulate_many`) holds the records of all its runs at once
(with ``summary=True``, the records of the runs in progress). A run or batch whose estimate
exceeds the limit is refused before it starts with a :class:`avservo.ConfigError` that names the
estimate, the limit and the knob to turn (``duration``, ``record_every``,
``sampling.control_rate_hz``, or the number of ``scenarios``).

The limit is, by default, 50 % of the memory available when the run starts (``MemAvailable``
of ``/proc/meminfo`` on Linux; 4 GiB is assumed where it cannot be read). Change it with
:func:`set_memory_limit`::

    >>> import avservo
    >>> avservo.set_memory_limit(2e9)           # 2 GB
    >>> avservo.set_memory_limit(float("inf"))  # no limit
    >>> avservo.set_memory_limit(None)          # back to 50 % of the available memory

An allocation that the system refuses all the same (another process took the memory, an
address-space limit) raises Python's ``MemoryError``, never aborts the process.
"""

from __future__ import annotations

import math
from typing import Any

from .. import _convert as cv
from .. import _core

__all__ = ["set_memory_limit", "memory_limit", "estimate_bytes", "DEFAULT_FRACTION"]

#: The default limit: this fraction of the available memory.
DEFAULT_FRACTION = 0.5


def set_memory_limit(nbytes: float | None = None) -> None:
    """Sets the limit (bytes, > 0; ``float("inf")`` for none) on what a run or batch records,
    or restores the default (50 % of the available memory) with ``None``. The setting is
    process-wide."""
    if nbytes is None:
        _core.set_memory_limit(None)
        return
    if isinstance(nbytes, float) and math.isinf(nbytes) and nbytes > 0:
        _core.set_memory_limit(math.inf)
        return
    v = cv.scalar(nbytes, "memory_limit", positive=True)
    _core.set_memory_limit(v)


def memory_limit() -> float:
    """The limit in force, in bytes (``inf`` if there is none)."""
    return float(_core.memory_limit()[0])


def _human(b: float) -> str:
    return f"{b / 1e9:.2f} GB" if b >= 1e9 else f"{b / 1e6:.1f} MB"


def estimate_bytes(scenario: Any, record_every: int = 1, core: Any = None) -> float:
    """The bytes :func:`avservo.simulate` would record for ``scenario`` (validated first, or
    ``core``, its dict as its validation made it): rows x columns x 8 over every recorded
    array."""
    from ..config.scenario import Scenario

    every = cv.integer(record_every, "record_every", lo=1, hi=cv.MAX_RECORD_EVERY)
    if not isinstance(scenario, Scenario):
        raise cv._fail("scenario", "an avservo.Scenario", scenario)
    if scenario.is_chain:
        total, n, m, dims = _core.chain_record_bytes(scenario.to_core() if core is None else core, every)
        if scenario.sampling is None:
            return float(total)
        return _sampled(scenario, n, m, dims)
    if scenario.sampling is None:
        return float(_core.record_bytes(scenario._to_core() if core is None else core, every))
    return _sampled(scenario, 3, 1, (10, 6, 3))


def _sampled(sc: Any, n: int, m: int, dims: tuple[int, int, int]) -> float:
    rate = cv.scalar(sc.sampling.control_rate_hz, "sampling.control_rate_hz", positive=True)
    duration = cv.scalar(sc.duration, "duration", positive=True)
    rows = math.floor(duration * rate + 0.5) + 1.0
    return float(_core.sampled_record_bytes(rows, n, m, dims))


def _estimate_or_zero(scenario: Any, record_every: int, core: Any = None) -> float:
    """:func:`estimate_bytes`, or 0 when the scenario cannot be built here: then the run itself
    reports what is wrong (with a null-space callback's own exception) and checks its memory
    in the core before it allocates."""
    try:
        return estimate_bytes(scenario, record_every, core)
    except Exception:  # noqa: BLE001 - reported by the run, in its own words
        return 0.0


def check_run(scenario: Any, record_every: int = 1, core: Any = None) -> None:
    """Refuses a run whose record would exceed the limit, naming ``duration`` (or
    ``record_every`` when it is not 1), the estimate and the limit."""
    from .._errors import ConfigError

    need = _estimate_or_zero(scenario, record_every, core)
    lim, source = _core.memory_limit()
    if need <= lim:
        return
    field = "record_every" if record_every != 1 else "duration"
    how = (
        "shorten duration or lower sampling.control_rate_hz"
        if scenario.sampling is not None
        else "raise record_every, shorten duration, or keep a summary only"
    )
    expected = f"a record within the memory limit of {_human(lim)} ({source}); {how}"
    raise ConfigError(
        f"invalid {field}: expected {expected}, got an estimated {_human(need)}", field, expected
    )


def check_batch(estimates: list[float], field: str, how: str) -> None:
    """Refuses a batch whose runs together would record more than the limit."""
    from .._errors import ConfigError

    total = float(sum(estimates))
    lim, source = _core.memory_limit()
    if math.isfinite(total) and total <= lim:
        return
    expected = f"a batch within the memory limit of {_human(lim)} ({source}); {how}"
    raise ConfigError(
        f"invalid {field}: expected {expected}, got the records of {len(estimates)} runs: an estimated "
        f"{_human(total)}",
        field,
        expected,
    )

"""Exception classes of avservo."""

from __future__ import annotations

from typing import Any

__all__ = ["ConfigError", "DivergenceError"]


class ConfigError(ValueError):
    """A scenario or argument value is wrong.

    ``field`` names it as in the Python API (e.g. ``"gains.kp"``) and ``expected`` says the
    form it must have; both are also in the message.
    """

    def __init__(self, message: str, field: str | None = None, expected: str | None = None) -> None:
        super().__init__(message)
        self.field = field
        self.expected = expected

    def __reduce__(self):  # picklable (e.g. across Dask workers)
        return (type(self), (str(self), self.field, self.expected))


class DivergenceError(RuntimeError):
    """The closed loop left the region where the controller is defined.

    ``t`` is the time (s) of the integration step in which it happened, ``cause`` says why
    (a non-finite state, z_hat leaving (0, inf), Jhat Jhat^T losing rank, ...), and ``partial``
    holds the :class:`avservo.SimResult` of the steps recorded before (or ``None``).
    """

    def __init__(self, message: str, t: float, cause: str, partial: Any = None) -> None:
        super().__init__(message)
        self.t = float(t)
        self.cause = cause
        self.partial = partial

    def __reduce__(self):  # picklable (e.g. across Dask workers)
        return (type(self), (str(self), self.t, self.cause, self.partial))

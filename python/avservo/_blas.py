"""Small dense linear algebra on one BLAS thread.

The stiffness check and the gain design decompose matrices of about 100 x 100 (the
linearised closed loop) a few dozen times per run. For that size a threaded BLAS/LAPACK gains
nothing and loses much when the cores are busy: OpenBLAS' threads spin while they wait, and
``simulate_many``'s worker threads each start their own. On a shared 2-core machine one
``eigvals`` of 107 x 107 took 335 ms with OpenBLAS' default two threads and 21 ms with one.
With ``threadpoolctl`` installed (a dependency of avservo), those functions run with BLAS
limited to one thread and restore the previous limit afterwards; without it they run as they
are. The limit only changes the speed, never the verdict (it is made from eigenvalues).
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])


def one_blas_thread() -> contextlib.AbstractContextManager[Any]:
    """A context in which BLAS runs on one thread (a no-op without threadpoolctl)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def single_threaded_blas(fn: F) -> F:
    """Decorates ``fn`` to run inside :func:`one_blas_thread`."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with one_blas_thread():
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]

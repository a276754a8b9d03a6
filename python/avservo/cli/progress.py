"""The command line's progress bar: how far the runs and the writing of one command have come.

A run holds no GIL, and its loop reports the simulated time it has reached every 16 steps
(``_core.progress()``: the runs started so far in this process, and the latest one's time); a
thread polls that every :data:`POLL_S` and moves a tqdm bar on stderr. Writing is measured by
the files that exist: the bar counts the expected paths written since the phase began. The bar
appears only on a terminal, only once the phase has taken :data:`DELAY_S` (a short run prints
nothing), and it is erased when the phase ends, before the summary.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["Progress"]

#: A phase shows its bar once it has taken this long (s): "every run longer than about a second".
DELAY_S = 1.0
#: How often the bar is brought up to date (s).
POLL_S = 0.1


class Progress:
    """The bars of one command; ``enabled=False`` (not a terminal, ``--quiet``) shows none."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = bool(enabled)

    @contextmanager
    def simulating(self, duration_s: float, runs: int = 1) -> Iterator[None]:
        """The bar of ``runs`` runs of ``duration_s`` simulated seconds each, run one after
        the other (a comparison's controllers); a single run's check before its start (the
        stiffness check's short pilot runs) shows as that run's first seconds."""
        if not self.enabled:
            yield
            return
        from .. import _core

        first, _ = _core.progress()

        def done() -> float:
            started, t = _core.progress()
            k = min(started - first, runs)
            if k <= 0:
                return 0.0
            return (k - 1) * duration_s + min(t, duration_s) if runs > 1 else min(t, duration_s)

        with _bar(runs * duration_s, "s", "simulating", done):
            yield

    @contextmanager
    def writing(self, paths: Sequence[Path]) -> Iterator[None]:
        """The bar of writing ``paths`` (those that exist from an earlier command count once
        rewritten)."""
        if not self.enabled or not paths:
            yield
            return
        since = time.time_ns()

        def written() -> float:
            n = 0
            for p in paths:
                try:
                    n += p.stat().st_mtime_ns >= since
                except OSError:
                    pass
            return float(n)

        with _bar(float(len(paths)), "file", "writing", written):
            yield


@contextmanager
def _bar(total: float, unit: str, desc: str, read: Callable[[], float]) -> Iterator[None]:
    """A tqdm bar of ``total``, made once DELAY_S has passed and moved to ``read()`` every
    POLL_S by a thread, erased at the end."""
    from tqdm import tqdm

    fmt = "{desc}: {percentage:3.0f}%|{bar}| {n:.5g}/{total:.5g} " + unit + " [{elapsed}<{remaining}]"
    bars: list[Any] = []
    stop = threading.Event()
    began = time.time()  # tqdm's clock: the bar's elapsed time counts from the phase's start

    def poll() -> None:
        if stop.wait(DELAY_S):
            return
        bar = tqdm(total=total, desc=desc, file=sys.stderr, leave=False, bar_format=fmt)
        bar.start_t = began
        bars.append(bar)
        while True:
            bar.n = min(read(), total)
            bar.refresh()
            if stop.wait(POLL_S):
                return

    thread = threading.Thread(target=poll, name="avservo-progress", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
        for bar in bars:
            bar.close()

"""Many runs at once: ``simulate_many`` runs scenarios in parallel, on this machine or, given a
``dask.distributed.Client``, on a Dask cluster.

Every scenario kind runs: the paper's continuous-time runs in one Rust batch (rayon, the GIL
released), and every other run (a sampled-data scenario, a chain scenario) is
:func:`avservo.simulate` itself on a pool of threads (the core releases the GIL during a run).
Each run is exactly what :func:`avservo.simulate` gives for the same scenario (bit for bit):
runs share nothing, so results never depend on the number of workers, on chunking, or on
where they ran.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .. import _convert as cv
from .. import _core
from .._errors import DivergenceError
from ..config.scenario import Scenario
from .loops import result as _result
from .prepare import resolve_controller
from .result import SimResult

__all__ = ["simulate_many", "summarize_many", "SUMMARY_FIELDS", "MAX_RUNS", "MAX_BATCH_STEPS"]

#: Most runs one batch (or sweep) takes: each holds a scenario copy and a row of results.
MAX_RUNS = 1_000_000

#: Most plant integration steps one batch (or sweep) takes in all (about 4 h of one core at
#: 1.5 us a step): a batch beyond it is refused before it starts, naming ``scenarios``.
MAX_BATCH_STEPS = 10**10

#: Columns of a summary (``summary=True``), in order.
SUMMARY_FIELDS = (
    "final_error_px",
    "peak_error_px",
    "rms_error_px",
    "tail_peak_error_px",
    "peak_torque_Nm",
    "steps",
    "diverged",
    "t_diverged",
    "cause",
)


def _check_scenarios(scenarios: Sequence[Any]) -> list[Any]:
    expected = "a sequence of avservo.Scenario"
    if isinstance(scenarios, Scenario):
        raise cv._fail("scenarios", f"{expected} (use simulate() for one)", scenarios)
    try:
        scs = list(scenarios)
    except TypeError:
        raise cv._fail("scenarios", expected, scenarios) from None
    for i, s in enumerate(scs):
        if not isinstance(s, Scenario):
            raise cv._fail(f"scenarios[{i}]", "an avservo.Scenario", s)
    return scs


def _in_rust_batch(sc: Any) -> bool:
    """Whether the Rust batch runs this scenario (the paper's continuous-time loop)."""
    return not sc.is_chain and sc.sampling is None


def _in_core_summaries(sc: Any, cfg: dict[str, Any]) -> bool:
    """Whether the core's batch of summaries runs this validated scenario outside the paper's
    continuous-time batch: a chain without a Python null-space callback (which would hold the
    GIL at every stage), in continuous time or behind sensors whose frames the core makes (not
    a rendered camera's)."""
    from ..config.rendered import RenderedCamera

    if sc.is_chain and (cfg.get("redundancy") or {}).get("kind") == "callback":
        return False
    return sc.sampling is None or not isinstance(sc.sampling.camera, RenderedCamera)


def _named(i: int, fn: Callable[[], Any]) -> Any:
    """``fn()``, with a ConfigError's field prefixed by ``scenarios[i]``."""
    from .._errors import ConfigError

    try:
        return fn()
    except ConfigError as e:  # name the scenario in the message
        field = f"scenarios[{i}].{e.field}" if e.field else f"scenarios[{i}]"
        raise ConfigError(f"scenarios[{i}]: {e}", field, e.expected) from None


def _check_every(i: int, sc: Any, every: int) -> None:
    """A sampled-data scenario records one row per control update: ``record_every`` 1."""
    from .._errors import ConfigError

    if sc.sampling is not None and every != 1:
        raise ConfigError(
            f"scenarios[{i}]: invalid record_every: expected 1 for a sampled-data scenario (it "
            f"records one row per control update), got {every}",
            "record_every",
            "1 for a sampled-data scenario",
        )


def _simulate_one(i: int, sc: Any, every: int, tail_from: float | None = None) -> Any:
    """One run outside the Rust batch: its result, or its DivergenceError (with ``tail_from``:
    its summary, :func:`_summary_of`). Like the Rust batch, it skips :func:`avservo.simulate`'s
    stiffness check (a pre-flight check of one interactive run, in Python, holding the GIL):
    every run of a batch is ``simulate(sc, check_stiffness=False)``, bit for bit."""
    from .simulate import simulate

    def run() -> Any:  # every is 1 for a sampled scenario (_check_every)
        return simulate(sc, record_every=every, check_stiffness=False)

    try:
        out = _named(i, run)  # a refusal names scenarios[i]
    except DivergenceError as e:
        out = e
    return out if tail_from is None else _summary_of(out, tail_from)


def _summary_of(item: Any, tail_from: float) -> dict[str, Any]:
    """The summary columns of one run's result (or DivergenceError), with the definitions of
    the Rust summary: image error the largest point error, RMS over the rows."""
    err = item if isinstance(item, DivergenceError) else None
    res = err.partial if err is not None else item
    e = res.image_error if res is not None and len(res) else np.zeros(0)
    t = np.asarray(res.t, dtype=float) if res is not None else np.zeros(0)
    u = np.asarray(res.u, dtype=float) if res is not None else np.zeros((0, 1))
    tail = e[t >= tail_from - 1e-12]
    return {
        "final_error_px": float(e[-1]) if len(e) else float("nan"),
        "peak_error_px": float(e.max()) if len(e) else 0.0,
        "rms_error_px": float(np.sqrt(np.mean(e * e))) if len(e) else float("nan"),
        "tail_peak_error_px": float(tail.max()) if len(tail) else float("nan"),
        "peak_torque_Nm": float(np.abs(u).max()) if u.size else 0.0,
        "steps": len(e),
        "diverged": err is not None,
        "t_diverged": float(err.t) if err is not None else float("nan"),
        "cause": err.cause if err is not None else None,
    }


#: What a worker of the thread pool returns for a run it did not start (a stop was requested).
_SKIPPED = object()


def _stopped(e: KeyboardInterrupt, partial: Any, finished: list[int]) -> KeyboardInterrupt:
    """``e`` with the runs that finished before the stop: ``partial`` (what the call returns,
    for those runs only, in input order) and ``finished`` (their indices)."""
    e.partial = partial  # type: ignore[attr-defined]
    e.finished = finished  # type: ignore[attr-defined]
    return e


def _run_chunk_python(
    scs: list[tuple[int, Any]], workers: int | None, every: int, tail_from: float | None = None
) -> list[Any]:
    """Runs (index in the batch, scenario) pairs outside the Rust batch on a pool of threads,
    results in order; with ``tail_from`` each run's summary (:func:`_summary_of`), taken as it
    ends, so that only the runs in progress hold their records. On Ctrl-C
    (which reaches the main thread only) no worker starts another run, the runs in progress
    are asked to stop until they have, and the ``KeyboardInterrupt`` carries the finished runs
    (:func:`_stopped`)."""
    import threading
    from concurrent.futures import ThreadPoolExecutor, wait

    if len(scs) <= 1 or workers == 1:
        out: list[Any] = []
        try:
            for i, sc in scs:
                out.append(_simulate_one(i, sc, every, tail_from))
        except KeyboardInterrupt as e:
            raise _stopped(e, out, list(range(len(out)))) from None
        return out
    stop = threading.Event()

    def one(i: int, sc: Any) -> Any:
        return _SKIPPED if stop.is_set() else _simulate_one(i, sc, every, tail_from)

    pool = ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1)
    futures = [pool.submit(one, i, sc) for i, sc in scs]
    try:
        return [f.result() for f in futures]
    except KeyboardInterrupt as e:
        stop.set()
        for f in futures:
            f.cancel()
        # a worker may start its run just after the request (a run clears the flag when it
        # starts): ask again until every run has ended
        while not all(f.done() for f in futures):
            _core.request_interrupt()
            wait(futures, timeout=0.005)
        ok = [
            i
            for i, f in enumerate(futures)
            if not f.cancelled() and f.exception() is None and f.result() is not _SKIPPED
        ]
        raise _stopped(e, [futures[i].result() for i in ok], ok) from None
    finally:
        pool.shutdown(wait=True)


def _empty_summary() -> dict[str, Any]:
    """The columns of a summary of no runs, with the dtypes of a non-empty one."""
    out: dict[str, Any] = {k: np.array([], dtype=float) for k in SUMMARY_FIELDS}
    out["steps"] = np.array([], dtype=np.int64)
    out["diverged"] = np.array([], dtype=bool)
    out["cause"] = []
    return out


def _workers(workers: int | None) -> int | None:
    if workers is None:
        return None
    return cv.integer(
        workers, "workers", lo=1, hi=65536, expected="an integer in 1..65536, or None for every core"
    )


def _record_every(k: int) -> int:
    return cv.integer(k, "record_every", lo=1, hi=cv.MAX_RECORD_EVERY)


def _chunks(n: int, size: int) -> list[range]:
    return [range(i, min(i + size, n)) for i in range(0, n, size)]


def _progress_bar(total: int, progress: bool | None, expected_s: float):
    """A tqdm bar, or None: shown when asked (progress=True) or, by default, when stderr is a
    terminal and the batch is expected to take more than a few seconds."""
    if progress is False:
        return None
    if progress is None and not (expected_s > 3.0 and sys.stderr.isatty()):
        return None
    from tqdm.auto import tqdm  # a dependency (pyproject.toml)

    return tqdm(total=total, unit="run", desc="avservo", file=sys.stderr)


def _plant_steps(sc: Any) -> float:
    """The plant's RK4 steps of one (validated) run: duration / dt, or duration x control rate x
    substeps in the sampled-data mode."""
    if sc.sampling is not None:
        return float(sc.duration) * float(sc.sampling.control_rate_hz) * float(sc.sampling.substeps)
    return max(1.0, float(sc.duration) / float(sc.dt))


def _check_steps(total: float, runs: int, field: str, knob: str) -> None:
    """Refuses a batch of more than MAX_BATCH_STEPS plant steps in all."""
    from .._errors import ConfigError

    if total <= MAX_BATCH_STEPS:
        return
    expected = f"at most {MAX_BATCH_STEPS:.0e} plant steps in all ({knob})"
    raise ConfigError(
        f"invalid {field}: expected {expected}, got {runs} runs of {total:.3e} steps in all",
        field,
        expected,
    )


def _check_memory(scs: list[Any], fast: list[int], every: int, summary: bool, workers: int | None) -> None:
    """Refuses a batch whose records, held at once, exceed the memory limit: every run's with
    ``summary=False``; with ``summary=True`` those of the runs in progress outside the Rust batch
    (which keeps no trajectories)."""
    from ..design.memory import _estimate_or_zero, check_batch

    fast_set = set(fast)
    est = []
    for i, sc in enumerate(scs):
        if summary and i in fast_set:
            continue
        if not summary and i in fast_set:
            est.append(float(_named(i, lambda sc=sc: _core.record_bytes(sc._to_core(), every))))
        else:
            est.append(_estimate_or_zero(sc, every))
    if summary:
        est = sorted(est, reverse=True)[: workers or os.cpu_count() or 1]
        how = "shorten the runs, or use fewer workers"
    else:
        how = "raise record_every, run fewer scenarios at once, or keep summaries (summary=True)"
    check_batch(est, "record_every" if every != 1 else "scenarios", how)


def _expected_seconds(scs: list[Any], workers: int | None) -> float:
    # about 1.5 us per RK4 step and core on the reference machine; rough, for the progress bar
    steps = sum(_plant_steps(s) for s in scs)
    return steps * 1.5e-6 / (workers or os.cpu_count() or 1)


# --- chunk runners: module-level so that Dask can ship them to workers -----------------------


def _run_chunk_records(cfgs: list[dict[str, Any]], workers: int | None, every: int) -> list[Any]:
    return _core.simulate_many(cfgs, workers, every)


def _run_chunk_summary(cfgs: list[dict[str, Any]], workers: int | None, tail_from: float) -> dict[str, Any]:
    return _core.summarize_many(cfgs, workers, tail_from)


def _run_chunk_chain_summary(
    cfgs: list[dict[str, Any]], workers: int | None, tail_from: float
) -> dict[str, Any]:
    return _core.chain_summarize_many(cfgs, workers, tail_from)


def _run_chunk_sampled_summary(
    items: list[tuple[Any, ...]], workers: int | None, tail_from: float
) -> dict[str, Any]:
    return _core.summarize_sampled_many(items, workers, tail_from)


def _dispatch(
    cfgs: list[Any],
    run: Callable[..., Any],
    extra: tuple[Any, ...],
    sink: Callable[[list[int], Any], None],
    *,
    workers: int | None,
    client: Any,
    chunk_size: int | None,
    bar: Any,
) -> None:
    """Runs ``run(chunk, workers, *extra)`` over chunks of cfgs, locally or on Dask, and hands
    each chunk's output to ``sink(positions in cfgs, output)``. A chunk that Ctrl-C stops hands
    over its finished runs (the ``KeyboardInterrupt``'s ``partial`` and ``finished``) before
    the interrupt goes on."""
    n = len(cfgs)
    if client is not None:
        size = chunk_size or max(1, min(256, -(-n // (4 * max(1, _dask_cores(client))))))
        parts = _chunks(n, size)
        # Dask already runs one task per worker thread: one Rust thread per task by default, so
        # that a worker with n threads does not start n x cores threads.
        per_task = 1 if workers is None else workers
        futures = [client.submit(run, cfgs[r.start : r.stop], per_task, *extra, pure=False) for r in parts]
        from dask.distributed import as_completed

        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for f in as_completed(futures):
                r = parts[index[f.key]]
                sink(list(r), f.result())
                if bar is not None:
                    bar.update(len(r))
        except KeyboardInterrupt:
            client.cancel(futures)
            raise
        return
    size = n if bar is None else chunk_size or max(4 * (workers or os.cpu_count() or 1), 16)
    for r in _chunks(n, size):
        try:
            out = run(cfgs[r.start : r.stop], workers, *extra)
        except KeyboardInterrupt as e:
            if hasattr(e, "finished"):
                sink([r.start + j for j in e.finished], e.partial)
            raise
        sink(list(r), out)
        if bar is not None:
            bar.update(len(r))


def _dask_cores(client: Any) -> int:
    try:
        return int(sum(client.ncores().values())) or 1
    except Exception:
        return 1


def simulate_many(
    scenarios: Sequence[Any],
    workers: int | None = None,
    record_every: int = 1,
    *,
    summary: bool = False,
    tail_from: float = 0.5,
    client: Any = None,
    chunk_size: int | None = None,
    progress: bool | None = None,
) -> list[SimResult | DivergenceError] | dict[str, Any]:
    """Runs many scenarios in parallel and returns their results in input order.

    - ``workers``: threads on this machine (default: every core). With ``client`` it is the
      threads per Dask task (default: 1, since Dask runs one task per worker thread).
    - Each run is ``avservo.simulate(sc, check_stiffness=False)``: a batch skips the stiffness
      check before the first step (run :func:`avservo.check_stiffness` on a scenario to check
      it once).
    - ``record_every=k`` keeps every k-th step (t_0, t_k, t_2k, ...) and the last one, so
      memory stays bounded for large batches; ``record_every=1`` results equal
      :func:`avservo.simulate` bit for bit.
    - ``summary=True`` keeps no trajectories and returns a dict of columns (numpy arrays, one
      entry per run): ``final_error_px``, ``peak_error_px``, ``rms_error_px``,
      ``tail_peak_error_px`` (the peak image error from ``tail_from`` seconds on),
      ``peak_torque_Nm``, ``steps``, ``diverged``, ``t_diverged`` (NaN if not) and ``cause``.
      Every run is then summarised in the core as it goes, recording nothing (the paper's arm
      and the chains, in continuous time and behind sensors): a divergence's ``cause`` is the
      core's (``simulate`` of that scenario adds its diagnosis, "likely cause: ..."). A
      rendered camera's frames and a null-space callback run Python code, so those runs are
      recorded and summarised one by one.
    - Otherwise a list whose items are the results of :func:`avservo.simulate`
      (:class:`SimResult`, one layout for every scenario) or, for a run
      that diverged, the :class:`DivergenceError` (with its ``partial`` result): one divergence
      never aborts the others. Sampled-data scenarios record one row per control update
      (``record_every`` must be 1 for them). A bad scenario raises :class:`ConfigError`
      naming ``scenarios[i]`` before anything runs.
    - ``client``: a ``dask.distributed.Client``; the batch is split into chunks of
      ``chunk_size`` scenarios, each run by the Rust batch on a worker. Results are identical to
      a local run.
    - Each :class:`SimResult`'s ``wall_time`` is the batch's wall time divided by the number of
      runs.
    - ``progress``: a tqdm progress bar (True/False; default: only on a terminal and for
      batches expected to take more than a few seconds).
    - Fail fast: at most :data:`MAX_RUNS` scenarios and :data:`MAX_BATCH_STEPS` plant steps in
      all, and records within the memory limit (:func:`avservo.set_memory_limit`; with
      ``summary=False`` every run's record is held at once), all checked before any run starts
      (a :class:`ConfigError` naming ``scenarios`` or ``record_every``).
    - Ctrl-C stops the batch within 0.2 s, however many runs it has (no run starts after it,
      and the runs in progress stop): the ``KeyboardInterrupt`` keeps the runs that finished,
      ``partial`` (what this call returns, for those runs only, in input order) and
      ``finished`` (their indices into ``scenarios``).
    """
    summary = cv.boolean(summary, "summary")
    if progress is not None:
        progress = cv.boolean(progress, "progress")
    scs = _check_scenarios(scenarios)
    if len(scs) > MAX_RUNS:
        raise cv._fail("scenarios", f"at most {MAX_RUNS} scenarios in one batch", f"{len(scs)} scenarios")
    w = _workers(workers)
    every = _record_every(record_every)
    tail = cv.scalar(tail_from, "tail_from")
    if chunk_size is not None:
        chunk_size = cv.integer(chunk_size, "chunk_size", lo=1, expected="an integer >= 1, or None")
    if client is not None and not hasattr(client, "submit"):
        raise cv._fail("client", "a dask.distributed.Client (or None for this machine)", client)
    fast = [i for i, s in enumerate(scs) if _in_rust_batch(s)]
    other = [i for i, s in enumerate(scs) if not _in_rust_batch(s)]
    done: dict[int, Any] = {}  # by index: a run's item, or its summary columns

    def into(where: list[int], per_run: Any) -> Callable[[list[int], Any], None]:
        def sink(pos: list[int], out: Any) -> None:
            for j, p in enumerate(pos):
                i = where[p]
                if per_run:
                    done[i] = out[j]  # a summary already, with summary=True
                else:  # the Rust summary's columns
                    done[i] = {k: out[k][j] for k in SUMMARY_FIELDS}

        return sink

    bar, t0 = None, time.perf_counter()
    try:  # Ctrl-C at any point (checks included) keeps what finished
        cfgs = [_named(i, lambda i=i: scs[i]._validated()[0]) for i in fast]
        # summaries the core's batch keeps as the runs go: continuous-time chains, and the
        # sampled-data loops of the paper's controller (the exact frames)
        chains: list[int] = []
        chain_cfgs: list[dict[str, Any]] = []
        sampled: list[int] = []
        sampled_items: list[tuple[Any, ...]] = []
        for i in other:
            sc = scs[i]
            _check_every(i, sc, every)
            cfg, samp = _named(i, sc._validated)
            if not (summary and _in_core_summaries(sc, cfg)):
                continue
            if samp is None:
                chains.append(i)
                chain_cfgs.append(cfg)
            else:
                arg = _named(i, lambda sc=sc: resolve_controller("paper", sc)).arg
                sampled.append(i)
                sampled_items.append((sc.is_chain, cfg, samp, arg))
        if chains or sampled:
            taken = {*chains, *sampled}
            other = [i for i in other if i not in taken]
        if not scs:
            return _empty_summary() if summary else []
        _check_steps(
            sum(_plant_steps(s) for s in scs), len(scs), "scenarios", "run fewer or shorter scenarios"
        )
        _check_memory(scs, fast + chains + sampled, every, summary, w)
        bar = _progress_bar(len(scs), progress, _expected_seconds(scs, w))
        t0 = time.perf_counter()
        opts = {"workers": w, "client": client, "chunk_size": chunk_size, "bar": bar}
        if fast and summary:
            _dispatch(cfgs, _run_chunk_summary, (tail,), into(fast, False), **opts)
        elif fast:
            _dispatch(cfgs, _run_chunk_records, (every,), into(fast, True), **opts)
        if chains:
            _dispatch(chain_cfgs, _run_chunk_chain_summary, (tail,), into(chains, False), **opts)
        if sampled:
            _dispatch(sampled_items, _run_chunk_sampled_summary, (tail,), into(sampled, False), **opts)
        if other:
            copies = [(i, scs[i].copy()) for i in other]
            _dispatch(
                copies, _run_chunk_python, (every, tail if summary else None), into(other, True), **opts
            )
    except KeyboardInterrupt as e:
        finished = sorted(done)
        wall = time.perf_counter() - t0
        raise _stopped(e, _assemble(scs, done, finished, fast, summary, wall), finished) from None
    finally:
        if bar is not None:
            bar.close()
    return _assemble(scs, done, list(range(len(scs))), fast, summary, time.perf_counter() - t0)


def _assemble(
    scs: list[Any], done: dict[int, Any], which: list[int], fast: list[int], summary: bool, wall: float
) -> Any:
    """The return value of :func:`simulate_many` for the runs ``which`` (in order)."""
    if summary:
        out: dict[str, Any] = _empty_summary()
        for k in SUMMARY_FIELDS:
            vals = [done[i][k] for i in which]
            out[k] = vals if k == "cause" else np.asarray(vals, dtype=out[k].dtype)
        return out
    results: list[Any] = []
    per_run = wall / max(1, len(which))
    fast_set = set(fast)
    for i in which:
        sc, item = scs[i], done[i]
        if i not in fast_set:
            if isinstance(item, DivergenceError) and item.partial is not None:
                item.partial.wall_time = per_run
            elif item is not None:
                item.wall_time = per_run
            results.append(item)
        elif isinstance(item, DivergenceError):
            if isinstance(item.partial, dict):
                item.partial = _result(item.partial, sc.copy(), per_run)
            results.append(item)
        else:
            results.append(_result(item, sc.copy(), per_run))
    return results


def summarize_many(scenarios: Sequence[Any], **kwargs: Any) -> dict[str, Any]:
    """``simulate_many(scenarios, summary=True, **kwargs)``."""
    return simulate_many(scenarios, summary=True, **kwargs)  # type: ignore[return-value]

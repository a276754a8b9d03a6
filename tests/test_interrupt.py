"""Ctrl-C stops a long run: SIGINT sent to a child process running a long simulation, batch or
sweep makes it raise KeyboardInterrupt within 0.2 s (the caller polls for Ctrl-C every 10 ms,
every loop looks at the stop flag every 16 steps, and a batch's workers before every run), with
no panic and nothing left running. A batch or sweep keeps the runs that finished: the
interrupt's ``partial`` (what the call returns, for those runs, in order) and ``finished``
(their indices)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

SETUP = """
import time, sys
import avservo
paper = avservo.paper_scenario()
long_paper = paper.copy(); long_paper.duration = 1e5           # 1e8 steps: about a minute
sampled = paper.copy(); sampled.duration = 200.0
sampled.sampling = avservo.Sampling(control_rate_hz=2000, substeps=1000)
chain = avservo.scenario("ur5-triangle"); chain.duration = 400.0
short_chain = chain.copy(); short_chain.duration = 4.0  # 100 of them: about 8 s
many = [paper] * 2000                                          # 2000 runs of 20 s: about 20 s

from avservo.run import batch                      # a batch says "running" when its runs start
_dispatch = batch._dispatch
def dispatch(*a, **k):
    print("running", flush=True)
    return _dispatch(*a, **k)
batch._dispatch = dispatch
"""

CASES = {
    "simulate, continuous (summary batch of one)": "avservo.summarize_many([long_paper])",
    "simulate, sampled": "avservo.simulate(sampled)",
    "simulate, chain": "avservo.simulate(chain)",
    "simulate_many, Rust batch": "avservo.summarize_many([long_paper, long_paper], workers=2)",
    "simulate_many, chain batch": "avservo.summarize_many([chain, chain], workers=2)",
    "summarize_many, 2000 short runs": "avservo.summarize_many(many)",
    "simulate_many, 2000 short runs recorded": "avservo.simulate_many(many, record_every=1000)",
    "sweep, 2000 short runs": (
        "avservo.sweep(paper, {'camera.distance': avservo.Uniform(-0.1, 0.1)}, 2000, as_frame=False)"
    ),
    "simulate_many, 100 short chain runs": "avservo.simulate_many([short_chain] * 100, workers=2)",
}


@pytest.mark.skipif(os.name != "posix", reason="SIGINT to a child process")
@pytest.mark.parametrize("call", list(CASES.values()), ids=list(CASES))
def test_ctrl_c_stops_a_long_run_within_0_2_s(call):
    script = SETUP + textwrap.dedent(f"""
        if "many" not in {call!r} and "sweep" not in {call!r}:
            print("running", flush=True)
        try:
            {call}
        except KeyboardInterrupt as e:
            stamp = time.time()
            print("interrupted", repr(stamp), flush=True)
            finished, partial = getattr(e, "finished", None), getattr(e, "partial", None)
            if finished is not None:
                n = len(partial) if isinstance(partial, list) else len(partial["steps"])
                same = True
                if n and "many" in {call!r}:  # a kept run is the run on its own
                    one = avservo.summarize_many([paper if "chain" not in {call!r} else short_chain])
                    kept = partial["final_error_px"] if isinstance(partial, dict) else [
                        r.image_error[-1] for r in partial]
                    same = all(abs(v - one["final_error_px"][0]) < 1e-9 for v in kept)
                print("finished", len(finished), n, finished == sorted(set(finished)) and same, flush=True)
            sys.exit(0)
        print("finished", flush=True)
    """)
    child = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout.readline().strip() == "running"
        time.sleep(0.5)  # well inside the run (a batch's runs started)
        sent = time.time()
        child.send_signal(signal.SIGINT)
        out, err = child.communicate(timeout=20)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 0, err
    assert "Panic" not in err, err
    word, stamp = out.split()[:2]
    assert word == "interrupted", out
    assert float(stamp) - sent < 0.2, f"stopped {float(stamp) - sent:.3f} s after SIGINT"
    if "many" in call or "sweep" in call:
        # the partial batch: as many results as finished indices, in order, some and not all
        lines = [x for x in out.splitlines() if x != "running"]
        assert len(lines) == 2 and lines[1].startswith("finished "), out
        _, k, n, ordered = lines[1].split()
        assert int(k) == int(n) and ordered == "True", out
        if "short" in call or "sweep" in call:
            assert 0 < int(k) < (100 if "chain" in call else 2000), out

"""Ctrl-C stops a long run: SIGINT sent to a child process running a long simulation, batch or
sweep makes it raise KeyboardInterrupt within 0.2 s (the loops poll for a stop request at least
every 20 ms of wall time), with no panic and nothing left running."""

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
"""

CASES = {
    "simulate, continuous (summary batch of one)": "avservo.summarize_many([long_paper])",
    "simulate, sampled": "avservo.simulate(sampled)",
    "simulate, chain": "avservo.simulate(chain)",
    "simulate_many, Rust batch": "avservo.summarize_many([long_paper, long_paper], workers=2)",
    "simulate_many, chain batch": "avservo.summarize_many([chain, chain], workers=2)",
}


@pytest.mark.skipif(os.name != "posix", reason="SIGINT to a child process")
@pytest.mark.parametrize("call", list(CASES.values()), ids=list(CASES))
def test_ctrl_c_stops_a_long_run_within_0_2_s(call):
    script = SETUP + textwrap.dedent(f"""
        print("running", flush=True)
        try:
            {call}
        except KeyboardInterrupt:
            print("interrupted", repr(time.time()), flush=True)
            sys.exit(0)
        print("finished", flush=True)
    """)
    child = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout.readline().strip() == "running"
        time.sleep(0.5)  # well inside the run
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

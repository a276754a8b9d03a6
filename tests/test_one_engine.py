"""The paper's Section V run through the one tracker equals the trajectory of the Section III
tracker it replaced: ``tests/data/paper_x_every10.npy`` holds that tracker's image path x(t)
(every 10th step of the 20 s run at 1 kHz), recorded before the two trackers became one."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import avservo

REFERENCE = Path(__file__).resolve().parent / "data" / "paper_x_every10.npy"


def test_paper_run_equals_the_replaced_section_iii_tracker():
    res = avservo.simulate(avservo.paper_scenario())
    ref = np.load(REFERENCE)
    x = res.x[::10]
    assert x.shape == ref.shape == (2001, 2)
    worst = float(np.abs(x - ref).max())
    # the two differ only in the rounding of a few reordered products
    assert worst <= 1e-12, f"{worst:.3e} px"

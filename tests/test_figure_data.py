"""What the figures draw, checked against the run's arrays (tests/test_plot.py checks their
labels, scales and files): the depth figure's true and estimated depths, the animation's field
of view for a camera whose two scale factors differ."""

from __future__ import annotations

import math

import numpy as np
import pytest

import avservo

pytest.importorskip("matplotlib")

import avservo.plot as plot  # noqa: E402
from avservo.plot import animate  # noqa: E402


@pytest.mark.parametrize("name", ["paper", "puma560-two-points"])
def test_depth_figure_draws_the_true_depth_solid_and_the_estimate_dashed(name):
    import matplotlib.pyplot as plt

    sc = avservo.scenario(name)
    sc.duration = 0.5
    res = avservo.simulate(sc)
    fig = plot.depth(res)
    try:
        lines = fig.axes[0].get_lines()

        def drawn(style, y):
            return [ln for ln in lines if ln.get_linestyle() == style and np.array_equal(ln.get_ydata(), y)]

        for i in range(res.z.shape[1]):
            solid, dashed = drawn("-", res.z[:, i]), drawn("--", res.z_hat[:, i])
            assert len(solid) == 1 and "true" in solid[0].get_label(), i
            assert len(dashed) == 1 and "estimated" in dashed[0].get_label(), i
        assert not np.allclose(res.z, res.z_hat)  # the two are told apart
    finally:
        plt.close(fig)


def test_field_of_view_takes_each_half_angle_from_its_own_scale_factor():
    cam = avservo.Camera(distance=2.0, alpha_x=800.0, alpha_y=500.0, height=0.4)
    hx, hy = animate.field_of_view(cam, (640, 480))
    assert hx == pytest.approx(math.atan(320 / 800))
    assert hy == pytest.approx(math.atan(240 / 500))

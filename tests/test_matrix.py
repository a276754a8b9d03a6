"""Every named scenario through every entry point (the preset x entry-point matrix).

One :class:`avservo.Scenario` class and one :class:`avservo.SimResult` layout serve the paper's
arm and any chain: each cell runs a short piece of the scenario through one entry point and
checks what that entry point promises (the layout, bit-identical batches, a sweep row per run,
a comparison row per controller, the figures, the animation frame, the standalone controller
reproducing the loop's torque, the MuJoCo plant tracking like avservo's).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

import avservo
from avservo.presets import comparison_presets

NAMES = avservo.scenarios()
#: Simulated time of each cell (s): long enough for every sensor to deliver frames.
DURATION = 0.06
CONTROLLERS = ("paper", "no_adaptation", "fixed_depth", "ibvs", "ibvs_pd_gravity", "computed_torque")


def _short(name: str, sampled: bool) -> avservo.Scenario:
    sc = avservo.scenario(name)
    sc.duration = DURATION
    if sampled and sc.sampling is None:
        sc.sampling = avservo.Sampling(control_rate_hz=2000.0, substeps=2)
    if not sampled:
        sc.sampling = None
        # the realistic presets predict the image behind their camera and learn from its
        # frames: without one there is nothing to predict or learn from (refused otherwise:
        # tests/test_image_prediction.py, tests/test_composite.py)
        sc.gains.image_prediction = "none"
        sc.gains.composite = 0.0
    return sc


def _check_layout(res: avservo.SimResult, sc: avservo.Scenario) -> None:
    """The one layout: images (T, m, 2), depths (T, m), joints (T, n); every value finite."""
    t, n, m = len(res), sc.dof, sc.n_points
    assert isinstance(res, avservo.SimResult) and t >= 2
    for key in ("x", "xdot", "x_d", "xd_d"):
        assert getattr(res, key).shape == (t, m, 2), key
    for key in ("z", "z_hat"):
        assert getattr(res, key).shape == (t, m), key
    for key in ("q", "qd", "u"):
        assert getattr(res, key).shape == (t, n), key
    assert res.image_error.shape == (t,) and res.point_errors.shape == (t, m)
    for key, a in res.arrays().items():
        assert np.all(np.isfinite(a)), key


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("sampled", [False, True], ids=["continuous", "sampled"])
def test_simulate(name, sampled):
    sc = _short(name, sampled)
    res = avservo.simulate(sc, check_stiffness=False)
    _check_layout(res, sc)
    assert (res.x_meas is not None) == sampled
    if not sampled:  # V (26)/(46) non-increasing in the continuous-time loop
        assert res.lyapunov_increase() <= 1e-6


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_every_controller_sampled(name, controller):
    sc = _short(name, True)
    try:
        res = avservo.simulate(sc, controller=controller, check_stiffness=False)
    except avservo.DivergenceError as e:  # allowed (a baseline may fail): finite partial rows
        assert e.partial is None or all(np.all(np.isfinite(a)) for a in e.partial.arrays().values())
        return
    _check_layout(res, sc)
    assert res.controller == controller


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("sampled", [False, True], ids=["continuous", "sampled"])
def test_batch_equals_simulate(name, sampled):
    sc = _short(name, sampled)
    one = avservo.simulate(sc, check_stiffness=False)
    many = avservo.simulate_many([sc, sc], workers=2)
    assert all(r == one for r in many)  # bit for bit, whatever the worker
    cols = avservo.summarize_many([sc], workers=1)
    assert cols["final_error_px"][0] == pytest.approx(one.image_error[-1], rel=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_sweep(name):
    sc = _short(name, name in comparison_presets())
    q = float(sc.q0[0])
    table = avservo.sweep(sc, {"q0[0]": avservo.Grid([q, q + 0.01])}, as_frame=False, workers=1)
    assert list(table["q0[0]"]) == [q, q + 0.01]
    assert np.all(np.isfinite(table["final_error_px"]))


@pytest.mark.parametrize("name", NAMES)
def test_compare(name):
    sc = _short(name, True)
    cmp = avservo.compare(sc, ("paper", "ibvs"))
    assert [r["controller"] for r in cmp.rows] == ["paper", "ibvs"]
    assert np.isfinite(cmp.rows[0]["final_error_px"])


@pytest.mark.parametrize("name", NAMES)
def test_figures_and_animation_frame(name, tmp_path):
    pytest.importorskip("matplotlib")
    from avservo import animate, plot

    res = avservo.simulate(_short(name, False), check_stiffness=False)
    files = plot.save_all(res, tmp_path, dpi=30)
    assert set(files) == set(plot.FIGURES) and all(p.stat().st_size > 1000 for p in files.values())
    fig = animate.frame(res, DURATION / 2)
    assert fig.axes
    plot._pyplot().close("all")


@pytest.mark.parametrize("name", NAMES)
def test_standalone_controller_reproduces_the_loop(name):
    """AdaptiveController(sc), built from the controller's side, gives the torque the sampled
    loop applied at its first update (ideal sensors: the measurement is the state)."""
    sc = _short(name, True)
    sc.sampling.camera = sc.sampling.encoders = sc.sampling.actuators = None
    sc.gains.image_prediction = "none"
    sc.gains.composite = 0.0
    res = avservo.simulate(sc, check_stiffness=False)
    ctl = avservo.AdaptiveController(sc)
    est = ctl.estimates
    m = sc.n_points
    x, xdot = res.x_meas[0].reshape(m, 2), res.xdot_meas[0].reshape(m, 2)
    if m == 1 and not sc.is_chain:
        x, xdot = x[0], xdot[0]
    out = ctl.evaluate(0.0, res.q[0], res.qd[0], x, xdot, est["theta_d"], est["theta_k"], est["theta_z"])
    np.testing.assert_allclose(out.u, res.u_cmd[0], rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_mujoco_plant(name, controller):
    """The one sampled loop against MuJoCo's model of the same arm: every controller, with the
    preset's own sensors and actuators, tracks as against avservo's plant (the two plants
    integrate the same dynamics with RK4 at the same step: roundoff apart, measured <= 7e-13
    px over these 0.06 s)."""
    pytest.importorskip("mujoco")
    sc = _short(name, True)
    try:
        theirs = avservo.simulate(sc, controller=controller, plant="mujoco")
    except avservo.ConfigError as e:
        # a chain whose link inertia MuJoCo cannot hold (principal moments 0, 0, I: a rod on its
        # joint axis, as the paper's arm and the PUMA 560 presets have) is refused, naming it
        assert sc.is_chain and e.field.startswith("robot.links[") and "triangle inequality" in str(e)
        return
    ours = avservo.simulate(sc, controller=controller, check_stiffness=False)
    _check_layout(theirs, sc)
    assert theirs.controller == controller and len(theirs) == len(ours)
    assert sorted(theirs.arrays()) == sorted(ours.arrays())
    assert np.abs(theirs.x - ours.x).max() < 1e-9
    assert np.abs(theirs.x_meas - ours.x_meas).max() < 1e-9  # the same camera sensor
    assert np.abs(theirs.q_meas - ours.q_meas).max() < 1e-9  # the same encoders


def test_cli_runs_every_name(tmp_path):
    """``python -m avservo run NAME`` for every name of avservo.scenarios()."""
    import subprocess
    import sys

    for name in NAMES:
        p = subprocess.run(
            [sys.executable, "-m", "avservo", "run", name, "--duration", "0.02", "--no-stiffness-check"],
            capture_output=True,
            text=True,
            cwd=tmp_path,
            env={**os.environ, "MPLBACKEND": "Agg"},
            timeout=300,
        )
        assert p.returncode == 0, (name, p.stderr)

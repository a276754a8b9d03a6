"""The realistic 6-joint comparison preset ``ur5-triangle-realistic``: the UR5 with three
feature points behind a 60 Hz camera (one frame of latency, 0.3 px noise), encoders, the
UR5's effort limits and a 1 kHz controller, with gains retuned for that loop."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import avservo
from avservo.config.baselines import DEFAULT_CONTROLLERS
from avservo.presets import comparison_presets

NAME = "ur5-triangle-realistic"
UR5_URDF = Path(__file__).parent / "data" / "ur5.urdf"
#: V non-increasing up to rounding, relative to V(0) (as in test_chain_scenario).
V_RTOL = 1e-9


def preset(duration: float | None = None):
    sc = comparison_presets()[NAME].scenario()
    if duration is not None:
        sc.duration = duration
    return sc


def worst_error(res) -> np.ndarray:
    """Per row, the largest point error (px)."""
    return res.image_error


def urdf_efforts() -> list[float]:
    root = ET.parse(UR5_URDF).getroot()
    joints = [j for j in root.iter("joint") if j.get("type") in ("revolute", "continuous")]
    return [float(j.find("limit").get("effort")) for j in joints]


@pytest.fixture(scope="module")
def run20():
    """The preset's full 20 s run with the paper's controller (about 0.5 s of compute)."""
    return avservo.simulate(preset())


def test_the_preset_is_what_it_says():
    p = comparison_presets()[NAME]
    assert p.settle_px == 3.0 and "paper" in p.controllers
    sc = p.scenario()
    assert sc.robot.dof == 6 and len(sc.points) == 3 and sc.duration == 20.0
    s = sc.sampling
    assert s.control_rate_hz == 1000.0
    assert s.camera.rate_hz == 60.0 and s.camera.latency_frames == 1 and s.camera.noise_px == 0.3
    assert isinstance(s.encoders, avservo.Encoders)
    # the UR5's effort limits, as its URDF carries them
    assert urdf_efforts() == [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
    assert list(s.actuators.max_torque) == urdf_efforts()
    # the designed gains: the image loop within the camera's delay, the damping in the joints,
    # K_s = kappa_s M_hat(q0) (the wrist damped at the shoulder's rate), Kv a token
    g = sc.gains
    assert g == avservo.design_gains(sc)
    delay = 1.0 / 60.0 + 0.5 / 60.0 + 0.5e-3  # latency, half a frame, half a control period
    assert g.alpha <= avservo.design.PHASE / delay and g.kp == pytest.approx(g.alpha * g.kv)
    from avservo.design import believed_model

    mass = believed_model(sc)[0].inertia(np.asarray(sc.q0, dtype=float))
    k_s = np.asarray(g.k_s)
    kappa = k_s[0, 0] / (0.5 * (mass + mass.T))[0, 0]
    np.testing.assert_allclose(k_s, kappa * 0.5 * (mass + mass.T), rtol=1e-12)
    assert kappa > 10.0 * g.alpha  # s settles well inside the image loop


def test_the_run_sees_the_camera_it_is_given(run20):
    r = run20
    assert r.x.shape == (20001, 3, 2) and r.u.shape == (20001, 6)
    # frames are held: the measured image changes at most 60 times a second (+1 at the start)
    changes = np.count_nonzero(np.any(np.diff(r.x_meas, axis=0) != 0, axis=(1, 2)))
    assert 60 * 20 - 5 <= changes <= 60 * 20 + 1
    # the measurement lags the truth by the latency plus half a frame (16.7 + 8.3 ms), and what
    # is left at that lag is the 0.3 px noise
    x, xm = np.asarray(r.x), np.asarray(r.x_meas)
    rms = [np.sqrt(np.mean((xm[k + 100 :] - x[100 : len(x) - k]) ** 2)) for k in range(50)]
    lag = int(np.argmin(rms))
    assert 17 <= lag <= 34, lag
    assert 0.25 < rms[lag] < 0.4


def test_the_paper_controller_converges_within_the_limits(run20):
    r = run20
    e = worst_error(r)
    late = r.t >= 10.0
    # measured: 1.65 px worst, 0.86 px RMS over the second half (3 points, 0.3 px noise each)
    assert e[late].max() < 2.0
    assert np.sqrt(np.mean(e[late] ** 2)) < 1.0
    assert e[-1] < 1.5 and e[0] > 20.0
    limits = np.array(urdf_efforts())
    assert np.all(np.abs(r.u) <= limits + 1e-9)
    # the torques stay inside the limits (measured: no period saturated)
    assert r.saturation.shape == (6,) and r.saturation.max() < 0.01
    assert np.all(np.isfinite(r.lyapunov))


def test_the_retuned_gains_keep_V_non_increasing_where_the_proof_applies():
    # the proof of (46) is for the continuous-time loop with exact measurements: the preset's
    # scenario and gains without the sampled loop
    sc = preset()
    sc.sampling = None
    sc.gains.image_prediction = "none"  # no camera, nothing to predict
    sc.gains.composite = 0.0  # nor frames to learn from
    r = avservo.simulate(sc)
    assert r.lyapunov_increase() <= V_RTOL
    assert worst_error(r)[r.t >= 10.0].max() < 1.0  # measured: 0.49 px


def test_the_own_gains_of_ur5_triangle_do_not_run_behind_this_camera():
    sc = preset(2.0)
    sc.gains = avservo.scenario("ur5-triangle").gains
    with pytest.raises(avservo.DivergenceError, match="rank"):
        avservo.simulate(sc, check_stiffness=False)


@pytest.fixture(scope="module")
def cmp4():
    """The preset's comparison, every default controller, over 4 s."""
    return avservo.compare(preset(4.0), settle_px=3.0)


def test_the_comparison_runs_every_controller_within_the_limits(cmp4):
    cmp = cmp4
    sc = cmp.scenario
    names = list(comparison_presets()[NAME].controllers)
    assert names == list(DEFAULT_CONTROLLERS)  # the paper's, its variants, IBVS, computed torque
    assert [row["controller"] for row in cmp.rows] == names
    limits = np.array(urdf_efforts())
    clipped = []
    for name in names:
        r = cmp.results[name]
        assert not isinstance(r, avservo.DivergenceError), (name, r)
        assert r.x.shape == (4001, 3, 2)
        assert np.all(np.abs(r.u) <= limits + 1e-9), name
        clipped.append(bool(np.any(np.abs(r.u_cmd) > limits + 1e-9)))
    # the limits bind: some controller (IBVS, computed torque) commands more than the arm can give
    assert any(clipped)
    # the table's row is the run's
    row = dict(zip(names, cmp.rows, strict=True))["paper"]
    assert row["final_error_px"] == worst_error(cmp.results["paper"])[-1]
    # the comparison's run is simulate's (same seed, same loop)
    np.testing.assert_array_equal(cmp.results["paper"].u, avservo.simulate(sc, check_stiffness=False).u)


def test_the_comparison_figures_show_every_controller_and_point(cmp4):
    pytest.importorskip("matplotlib")
    from avservo import plot

    fig = plot.compare_errors(cmp4)
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    names = list(comparison_presets()[NAME].controllers)
    assert set(names) <= set(lines)
    # the variants are dashed: fixed_depth's run coincides with the paper's on this path and
    # would hide it
    assert lines["fixed_depth"].get_linestyle() == "--" and lines["paper"].get_linestyle() == "-"
    fig = plot.compare_paths(cmp4)
    panels = [ax for ax in fig.axes if ax.has_data()]  # one per controller
    assert [ax.get_title() for ax in panels] == names
    for ax in panels:
        paths = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 4001]
        assert len(paths) == 3 + 3  # the controller's path of every point, and the 3 desired paths
    plot._pyplot().close("all")


def test_cli_compare_writes_the_table_and_figures(tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "cmp"
    p = subprocess.run(
        [sys.executable, "-m", "avservo", "compare", NAME, "--out", str(out), "--duration", "1"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stderr
    for f in ("comparison.csv", "comparison.md", "compare_paths.png", "compare_errors.png"):
        assert (out / f).stat().st_size > 0
    md = (out / "comparison.md").read_text()
    for name in ("paper", "no_adaptation", "fixed_depth", "ibvs", "computed_torque"):
        assert f"| {name} |" in md

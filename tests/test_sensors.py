"""The sensors of avservo.Sampling measured through a run (python/avservo/config/sampling.py down to
rust/loops/sensors.rs): what the controller saw (``x_meas``, ``xdot_meas``, ``q_meas``, ``qd_meas``)
against the true arrays of the same run and the documented sensor models. The sensors' own
statistics and filter responses at many thousand frames are in tests/core/sensors.rs.

The runs: the UR5 with three feature points (``ur5-triangle``), a 1 kHz controller with one
plant step a period (so every frame is exposed at a recorded row), IBVS with the true depth (a
controller that stays on the path behind any of these cameras)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import avservo

CONTROL = 1000.0


def run(camera=None, encoders=None, duration=2.0, seed=3):
    sc = avservo.scenario("ur5-triangle")
    sc.duration = duration
    sc.sampling = avservo.Sampling(
        control_rate_hz=CONTROL, substeps=1, camera=camera, encoders=encoders, seed=seed
    )
    return avservo.simulate(sc, controller="ibvs")


def exposure_rows(rate_hz: float, rows: int) -> np.ndarray:
    """The row (plant grid point, one a period) each frame k = 0, 1, ... is exposed at: the one
    nearest k / rate_hz."""
    k = np.arange(int(rows * rate_hz / CONTROL) + 2)
    i = np.ceil(k * CONTROL / rate_hz - 0.5).astype(int)
    return i[i < rows]


def seen_frame(rate_hz: float, latency: float, rows: int) -> np.ndarray:
    """Per row j, the newest frame delivered by then (-1: one from before the start): exposed
    before row j (a frame exposed at a control instant is exposed after that instant's update)
    and at least ``latency`` earlier."""
    expo = exposure_rows(rate_hz, rows)
    j = np.arange(rows)[:, None]
    ok = (expo[None, :] < j) & (expo[None, :] / CONTROL + latency <= j / CONTROL + 1e-9)
    return np.where(ok.any(axis=1), ok.shape[1] - 1 - np.argmax(ok[:, ::-1], axis=1), -1)


def lowpass_of_differences(y: np.ndarray, t: np.ndarray, cutoff_hz: float) -> np.ndarray:
    """The documented velocity estimator over samples y at times t: v starts at 0 and moves by
    a (dy / dt - v), a = 1 - exp(-2 pi f_c dt), at each sample after the first."""
    v = np.zeros_like(y)
    for k in range(1, len(y)):
        dt = t[k] - t[k - 1]
        a = 1.0 if math.isinf(cutoff_hz) else 1.0 - math.exp(-2 * math.pi * cutoff_hz * dt)
        v[k] = v[k - 1] + a * ((y[k] - y[k - 1]) / dt - v[k - 1])
    return v


@pytest.mark.parametrize(
    ("rate_hz", "latency"),
    [
        (250.0, dict(latency_frames=0)),
        (250.0, dict(latency_frames=1)),
        (250.0, dict(latency_frames=2)),
        (250.0, dict(latency_frames=5)),
        (250.0, dict(latency=0.006)),  # 1.5 frames, in seconds
        (300.0, dict(latency_frames=0)),
        (300.0, dict(latency_frames=1)),
        (300.0, dict(latency_frames=2)),
        (300.0, dict(latency_frames=5)),
    ],
)
def test_the_controller_sees_the_true_image_the_latency_earlier(rate_hz, latency):
    # 250 frames/s divides the 1 kHz control rate; 300 does not (frames 3 or 4 rows apart)
    cutoff = 15.0
    cam = avservo.CameraSensor(rate_hz=rate_hz, noise_px=0.0, velocity_cutoff_hz=cutoff, **latency)
    r = run(camera=cam, duration=0.5)
    lat = latency.get("latency_frames", 0) / rate_hz if "latency_frames" in latency else latency["latency"]
    expo = exposure_rows(rate_hz, len(r))
    seen = seen_frame(rate_hz, lat, len(r))
    # the frames and their velocity estimates: the frame before the start shows the initial image
    t_frames = np.concatenate([[-1.0 / rate_hz], r.t[expo]])
    x_frames = np.concatenate([r.x[:1], r.x[expo]])
    v_frames = lowpass_of_differences(x_frames, t_frames, cutoff)
    np.testing.assert_allclose(r.x_meas, x_frames[seen + 1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.xdot_meas, v_frames[seen + 1], rtol=1e-9, atol=1e-6)
    # the latency is real: the measurement lags the image where it moves
    assert np.abs(r.x_meas - r.x).max() > 0.1


def frame_noise(noise_px: float, quantization_px: float = 0.0, duration: float = 10.0):
    """The pixel noise of every frame of a 250 frames/s camera one frame late, (frames, 6), and
    the run."""
    rate = 250.0
    cam = avservo.CameraSensor(
        rate_hz=rate, latency_frames=1, noise_px=noise_px, quantization_px=quantization_px
    )
    r = run(camera=cam, duration=duration)
    expo = exposure_rows(rate, len(r))
    rows = expo + 4  # frame k arrives one frame (4 rows) after its exposure
    keep = rows < len(r)
    noise = r.x_meas[rows[keep]] - r.x[expo[keep]]
    return noise.reshape(len(noise), -1), r


def test_pixel_noise_is_zero_mean_with_the_configured_deviation_and_independent():
    sigma = 0.5
    noise, _ = frame_noise(sigma)
    n = len(noise)
    assert n > 2400
    assert np.all(np.abs(noise.mean(axis=0)) < 5 * sigma / math.sqrt(n))
    np.testing.assert_allclose(noise.std(axis=0, ddof=1), sigma, rtol=0.1)
    # across points and axes in a frame, and from one frame to the next (standard error 0.02)
    corr = np.corrcoef(noise.T)
    off = corr[~np.eye(6, dtype=bool)]
    assert np.abs(off).max() < 0.1, corr
    lag = np.corrcoef(noise[:-1].T, noise[1:].T)[:6, 6:]
    assert np.abs(lag).max() < 0.1, lag


def test_quantised_pixels_lie_on_the_grid():
    step = 0.5
    noise, r = frame_noise(0.3, quantization_px=step, duration=2.0)
    k = r.x_meas / step
    np.testing.assert_allclose(k, np.round(k), rtol=0, atol=1e-9)
    # noise plus rounding: a deviation of sqrt(0.3^2 + 0.5^2 / 12) px
    np.testing.assert_allclose(noise.std(), math.sqrt(0.3**2 + step**2 / 12), rtol=0.1)


@pytest.mark.parametrize("cutoff_hz", [200.0, 30.0, math.inf])
def test_encoders_quantise_and_filter_the_differences_at_the_control_rate(cutoff_hz):
    res = 2 * math.pi / 2**12
    r = run(encoders=avservo.Encoders(resolution=res, velocity_cutoff_hz=cutoff_hz), duration=1.0)
    k = r.q_meas / res
    np.testing.assert_allclose(k, np.round(k), rtol=0, atol=1e-9)
    assert np.all(np.abs(r.q_meas - r.q) <= 0.5 * res * (1 + 1e-9))
    want = lowpass_of_differences(r.q_meas, r.t, cutoff_hz)
    np.testing.assert_allclose(r.qd_meas, want, rtol=1e-9, atol=1e-9)
    assert np.abs(r.qd_meas).max() > 0.1  # the arm moved


def test_default_sensors_are_the_documented_ones():
    # "16-bit encoders"; a 60 frames/s camera one frame late, 0.3 px of noise, 15 Hz filter
    enc, cam = avservo.Encoders(), avservo.CameraSensor()
    assert enc.resolution == 2 * math.pi / 65536 and enc.velocity_cutoff_hz == 200.0
    core = cam._to_core()
    assert core == {
        "rate_hz": 60.0,
        "latency": 1 / 60,
        "noise_px": 0.3,
        "quantization_px": 0.0,
        "velocity_cutoff_hz": 15.0,
    }
    assert avservo.CameraSensor(rate_hz=50.0, latency_frames=2.5)._to_core()["latency"] == 0.05

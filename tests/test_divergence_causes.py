"""A run that diverges late says why, from the steps it recorded: a singular posture the arm was
approaching (read at the postures before the blow-up, not at the blown-up last one), or a mode
of the closed loop that grew while the arm was well conditioned."""

from __future__ import annotations

import math

import numpy as np
import pytest

import avservo
from avservo.design import arm_scenario
from avservo.design.messages import blowup_onset


def _behind_60_fps():
    camera = avservo.CameraSensor(rate_hz=60.0, latency_frames=1, noise_px=0.3, velocity_cutoff_hz=15.0)
    return avservo.Sampling(control_rate_hz=1000.0, substeps=2, camera=camera, encoders=avservo.Encoders())


def test_the_onset_is_where_the_final_blow_up_starts():
    """An early transient above the threshold is not the onset; the final stretch is."""
    qd = np.full((400, 2), 0.1)
    qd[5:20, 0] = 5.0  # the initial transient
    qd[300:, 1] = 0.1 * np.exp(np.arange(100) / 10.0) * np.sign(np.sin(np.arange(100)))
    k, speed = blowup_onset(qd), np.abs(qd).max(axis=1)
    assert 300 < k < 400
    assert speed[k] > 1.0 >= speed[k - 49 : k].max()  # ten times the median, 0.1 rad/s
    assert blowup_onset(np.full((10, 3), 0.2)) == 9


def test_a_loop_mode_that_grows_late_is_named_with_its_joint():
    """`paper-chain` behind a 1000 frames/s camera and 16-bit encoders, with its designed gains:
    the encoders' quantisation, integrated by the dynamic adaptation, drives a mode that grows
    late (with 20-bit encoders the run converges); the run diverges at 18.6 s with a non-finite
    state. The message names the growth, the joint and the time the speeds passed ten times
    their median, not a singular posture."""
    camera = avservo.CameraSensor(rate_hz=1000.0, latency=0.0, noise_px=0.0, velocity_cutoff_hz=math.inf)
    sc = avservo.scenario("paper-chain")
    sc.duration = 20.0
    sc.sampling = avservo.Sampling(
        control_rate_hz=1000.0, substeps=2, camera=camera, encoders=avservo.Encoders()
    )
    sc.gains = avservo.design_gains(sc)
    with pytest.raises(avservo.DivergenceError) as e:
        avservo.simulate(sc)
    msg = str(e.value)
    assert "a mode of the closed loop grew" in msg and "'joint1'" in msg, msg
    assert "singular posture" not in msg
    assert 17.0 < e.value.t < 20.0


def test_a_singular_posture_is_read_before_the_blow_up(monkeypatch):
    """Random arm 18 on the largest circle its joint ranges allow (the conditioning rule of
    path="excite" switched off) approaches a singular posture: 0.094 of q0's smallest singular
    value 20 ms before the run fails, while the blown-up last posture keeps 0.53 of it. The
    message names the singular posture."""
    monkeypatch.setattr(arm_scenario, "EXCITE_CONDITIONING", 0.0)
    arm = avservo.random_arm(18, variant="geared")
    sc = avservo.scenario_for(
        arm, ["flange"], duration=20.0, sampling=_behind_60_fps(), seed=18, path="excite"
    )
    with pytest.raises(avservo.DivergenceError) as e:
        avservo.simulate(sc)
    assert "approaching a singular posture" in str(e.value), str(e.value)
    assert "a mode of the closed loop grew" not in str(e.value)

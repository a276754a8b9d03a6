"""Stored reference trajectories beyond the paper's continuous run (which
tests/test_one_engine.py pins): a chain with two feature points in continuous time, and the
sampled-data loop behind a noisy, quantised, delayed camera with encoders, torque and rate
limits, on a chain with three points and on the paper's arm. Every recorded array is compared,
at the stored rows (the first 10, then every 50th), to 1e-9 of its largest magnitude.

Each scenario's gains are written out here (not the presets' or ``design_gains``'), so that a
change of a preset or of the design does not change the references; a change of the results
themselves must be deliberate: after one, regenerate the files with

    PYTHONPATH=python python3 tests/test_reference_runs.py --regenerate

and say in the commit why the trajectories changed."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

import avservo

DATA = Path(__file__).resolve().parent / "data"

#: Largest difference allowed, relative to each array's largest magnitude.
RTOL = 1e-9


def puma_two_points_continuous() -> avservo.Scenario:
    """The PUMA 560 with two feature points (preset ``puma560-two-points``), continuous time,
    3 s, the preset's gains."""
    sc = avservo.scenario("puma560-two-points")
    sc.duration = 3.0
    sc.gains = avservo.ChainGains(
        kp=0.1, kv=0.002, alpha=10.0, l_d=1.0, l_k=0.01, l_z=0.01, k_s=5.0, scale_by_estimate=True
    )
    return sc


def ur5_triangle_sampled() -> avservo.Scenario:
    """The UR5 with three feature points (``ur5-triangle``) at 1 kHz behind a 60 frames/s camera
    one frame late with 0.3 px noise and 0.1 px quantisation, 16-bit encoders, the UR5's effort
    limits and a torque-rate limit, 3 s."""
    sc = avservo.scenario("ur5-triangle")
    sc.duration = 3.0
    sc.gains = avservo.ChainGains(
        kp=2.3e-5,
        kv=5.4e-6,
        alpha=4.2,
        l_d=0.33,
        l_k=0.009,
        l_z=0.0025,
        k_s=np.diag([163.0, 231.0, 93.0, 9.8, 8.6, 8.3]).tolist(),
        scale_by_estimate=True,
    )
    sc.sampling = avservo.Sampling(
        control_rate_hz=1000.0,
        substeps=2,
        camera=avservo.CameraSensor(
            rate_hz=60.0, latency_frames=1, noise_px=0.3, quantization_px=0.1, velocity_cutoff_hz=10.0
        ),
        encoders=avservo.Encoders(resolution=2 * math.pi / 2**16, velocity_cutoff_hz=200.0),
        actuators=avservo.Actuators(max_torque=[150.0, 150.0, 150.0, 28.0, 28.0, 28.0], max_rate=2e4),
        seed=7,
    )
    return sc


def paper_sampled() -> avservo.Scenario:
    """The paper's arm at 1 kHz behind a 60 frames/s camera one frame late with 0.3 px noise and
    0.1 px quantisation, 16-bit encoders, torque limits of 1500/1500/800 N m and a torque-rate
    limit, 3 s."""
    sc = avservo.paper_scenario()
    sc.duration = 3.0
    sc.gains = avservo.Gains(
        kp=1.06e-4,
        kv=1.8e-5,
        alpha=5.9,
        l_d=[186.5, 340.6, 340.6, 109.2, 28.2, 23.2, 327.9, 104.8, 152.3, 340.6],
        l_k=[3130.0] * 4 + [0.0049] * 2,
        l_z=[0.0344, 0.00245, 0.00245],
        k_s=[[1123.0, 0.0, 0.0], [0.0, 1155.0, 193.0], [0.0, 193.0, 679.0]],
    )
    sc.sampling = avservo.Sampling(
        control_rate_hz=1000.0,
        substeps=2,
        camera=avservo.CameraSensor(
            rate_hz=60.0, latency_frames=1, noise_px=0.3, quantization_px=0.1, velocity_cutoff_hz=20.0
        ),
        encoders=avservo.Encoders(),
        actuators=avservo.Actuators(max_torque=[1500.0, 1500.0, 800.0], max_rate=5e4),
        seed=7,
    )
    return sc


REFERENCES = {
    "puma560_two_points_continuous": puma_two_points_continuous,
    "ur5_triangle_sampled": ur5_triangle_sampled,
    "paper_sampled": paper_sampled,
}


def path(name: str) -> Path:
    return DATA / f"reference_{name}.npz"


def stored_rows(n: int) -> np.ndarray:
    return np.unique(np.r_[np.arange(min(n, 10)), np.arange(0, n, 50)])


def recorded(name: str) -> dict[str, np.ndarray]:
    """The run's arrays at the stored rows (``saturation``, one number per joint, whole). The
    check before a run is skipped: it changes no result, and the references pin results only."""
    res = avservo.simulate(REFERENCES[name](), check_stiffness=False)
    rows = stored_rows(len(res))
    out = {k: v if k == "saturation" else v[rows] for k, v in res.arrays().items()}
    out["rows"] = rows
    return out


@pytest.fixture(scope="module", params=sorted(REFERENCES))
def pair(request):
    name = request.param
    with np.load(path(name)) as f:
        ref = dict(f)
    return name, ref, recorded(name)


def test_every_recorded_array_equals_the_reference(pair):
    name, ref, got = pair
    assert sorted(got) == sorted(ref), name
    np.testing.assert_array_equal(got["rows"], ref["rows"])
    for key in sorted(ref):
        a, b = got[key], ref[key]
        assert a.shape == b.shape, f"{name}: {key} {a.shape} vs {b.shape}"
        assert np.all(np.isfinite(a)), f"{name}: {key}"
        err = float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)) if b.size else 0.0
        assert err <= RTOL, f"{name}: {key} differs by {err:.3e} of its largest magnitude"


def test_the_references_are_the_runs_they_describe(pair):
    # several seconds each, the sensors and limits acting where the scenario has them
    name, ref, _ = pair
    assert ref["t"][-1] == 3.0 and len(ref["rows"]) == 70
    m = ref["x"].shape[1]
    assert m == {"puma560_two_points_continuous": 2, "ur5_triangle_sampled": 3, "paper_sampled": 1}[name]
    if "x_meas" in ref:
        assert np.abs(ref["x_meas"] - ref["x"]).max() > 0.5  # late, noisy frames
        assert ref["saturation"].max() > 0  # a limit bound


def regenerate() -> None:
    for name in REFERENCES:
        np.savez_compressed(path(name), **recorded(name))
        print(f"wrote {path(name)} ({path(name).stat().st_size} bytes)")


if __name__ == "__main__":
    if sys.argv[1:] != ["--regenerate"]:
        sys.exit(__doc__)
    regenerate()

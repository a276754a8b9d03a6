"""Validate first, bound every input (issue 31): one validation pass before the stability check
and the run, the settings a mode ignores validated or refused, finite ranges by field
(avservo.ranges, the table of docs/robustness.md), and float-to-integer conversions
range-checked before the cast (at 2^53, 2^63 and 2^64)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

import avservo
from avservo import ConfigError
from avservo import ranges as rg

DOCS = Path(__file__).resolve().parent.parent / "docs" / "robustness.md"


def short(sc, duration=0.01):
    sc.duration = duration
    return sc


def refused(call, field):
    with pytest.raises(ConfigError) as e:
        call()
    assert e.value.field == field, f"{e.value.field!r}: {e.value}"
    return str(e.value)


# --- the table ----------------------------------------------------------------------------------


def test_the_documented_table_is_the_ranges_in_force():
    assert rg.markdown() in DOCS.read_text(), "docs/robustness.md: paste avservo.ranges.markdown()"
    for name in rg.NAMES:
        assert isinstance(rg.get(name), rg.Range), name


def test_a_range_says_what_it_holds():
    r = rg.Range(1e-6, 1e3, "m", zero=True)
    assert r.contains(np.array([0.0, 1e-6, 0.5, 1e3])) and r.text() == "0 or within 1e-6..1000 m"
    for bad in (1e-7, -1e-6, 1e3 * (1 + 1e-15), math.inf, math.nan):
        assert not r.contains(np.array([bad])), bad
    assert rg.Range(1.0, 2.0, "Hz", inf=True).contains(np.array([math.inf]))
    assert rg.Range(1.0, 2.0, "", zero=False).contains_magnitudes(np.array([[0.0, -1.5], [2.0, 0.0]]))


# the conversions' shortcuts for plain floats (without numpy) take what the general path takes
_VALUES = [
    1.0,
    0.5,
    0.0,
    -0.0,
    -2.0,
    1e-7,
    1e-6,
    1e3,
    1e3 * (1 + 1e-15),
    1e15,
    2e15,
    1e-30,
    1e-31,
    math.inf,
    -math.inf,
    math.nan,
]


def _outcome(fn, *args, **kwargs):
    try:
        return ("ok", fn(*args, **kwargs))
    except ConfigError as e:
        return ("refused", str(e), e.field, e.expected)


def test_a_range_holds_a_number_as_it_holds_an_array():
    ranges = [rg.Range(1e-6, 1e3, "m", zero=True), rg.Range(1.0, 2.0, "Hz", inf=True), rg.GAIN]
    big = np.array(_VALUES * 5)  # beyond the entry-by-entry size: numpy's comparisons
    for r in ranges:
        for v in _VALUES:
            want = bool(((v >= r.lo) & (v <= r.hi)) | (r.zero & (v == 0)) | (r.inf & (v == math.inf)))
            assert r.contains(v) is want and r.contains(np.float64(v)) is want, (r, v)
            assert r.contains(np.array([v, 1.5])) is (want and r.contains(1.5)), (r, v)
        assert r.contains(big) is all(r.contains(v) for v in _VALUES)
        for v in _VALUES:
            m = np.array([[0.0, v], [-1.5, 0.0]])
            want = bool(v == 0 or r.lo <= abs(v) <= r.hi) and r.lo <= 1.5 <= r.hi
            assert r.contains_magnitudes(m) is want and r.contains_magnitudes(np.tile(m, 20)) is want, (r, v)


@pytest.mark.parametrize("n", [1, 3])
def test_plain_float_vectors_and_gains_convert_as_arrays_do(n):
    from avservo import _convert as cv

    options = [{}, {"positive": True}, {"nonneg": True}, {"inf_ok": True}, {"within": rg.LENGTH}]
    for v in _VALUES:
        for head in ([v] * n, [1.0] * (n - 1) + [v], (v,) * n):
            for opts in options:
                fast = _outcome(cv.vector, head, n, "f", **opts)
                slow = _outcome(cv.vector, np.array(head), n, "f", **opts)
                assert fast[0] == slow[0] and fast[2:] == slow[2:], (head, opts)  # the field, the form
                if fast[0] == "ok":
                    assert fast[1] == slow[1] and all(type(x) is float for x in fast[1])
                    assert [math.copysign(1, x) for x in fast[1]] == [math.copysign(1, x) for x in slow[1]]
            for zero_ok in (False, True):
                fast = _outcome(cv.gain, head, n, "g", zero_ok=zero_ok)
                slow = _outcome(cv.gain, np.array(head), n, "g", zero_ok=zero_ok)
                assert fast[0] == slow[0] and (fast[0] == "refused" or fast[1] == slow[1]), head
                assert fast[2:] == slow[2:]
        fast = _outcome(cv.gain, v, n, "g")
        slow = _outcome(cv.gain, np.float64(v), n, "g")
        assert fast[0] == slow[0] and (fast[0] == "refused" or fast[1] == slow[1]), v
    assert _outcome(cv.vector, [1.0, True, 2.0], 3, "f")[0] == "refused"
    assert _outcome(cv.vector, [1.0, 2.0], 3, "f")[0] == "refused"


# --- absurd magnitudes are configuration errors, by field, with the range -----------------------


@pytest.mark.parametrize(
    "path, value, needle",
    [
        ("robot.link_lengths", [1e308, 0.5, 0.5], "1e-6..1000 m"),
        ("robot.armature", [1e308] * 3, "1e6 kg m^2"),
        ("robot.masses", [1e308, 10.0], "1e6 kg"),
        ("robot.masses", [1e-300, 10.0], "1e-9..1e6 kg"),
        ("qd0", [1e308, 0.0, 0.0], "rad/s"),
        ("trajectory.omega", 1e308, "rad/s"),
        ("camera.alpha_x", 5e-324, "px"),
        ("gains.kp", 1e300, "1e15"),
        ("gains.l_d", 5e-324, "1e-30"),
    ],
)
def test_absurd_values_are_refused_before_the_run(path, value, needle):
    sc = short(avservo.paper_scenario())
    obj, name = sc, path
    if "." in path:
        head, name = path.rsplit(".", 1)
        obj = getattr(sc, head)
    setattr(obj, name, value)
    assert needle in refused(lambda: avservo.simulate(sc), path)


def test_chain_quantities_have_ranges_too():
    sc = short(avservo.scenario("ur5"))
    sc.robot.joints[2].armature = 1e300
    refused(lambda: avservo.simulate(sc), "robot.joints[2].armature")
    sc = short(avservo.scenario("ur5"))
    sc.robot.links[3].mass = 1e12
    refused(lambda: avservo.simulate(sc), "robot.links[3].mass")
    sc = short(avservo.scenario("ur5"))
    sc.robot.joints[0].origin_xyz = [0.0, 0.0, 1e9]
    refused(lambda: avservo.simulate(sc), "robot.joints[0].origin_xyz")
    sc = short(avservo.scenario("ur5"))
    sc.robot.joints[1].lower = -1e9  # a finite limit is an angle; -inf is unlimited
    refused(lambda: avservo.simulate(sc), "robot.joints[1].lower")
    sc.robot.joints[1].lower = -math.inf
    avservo.simulate(sc, check_stiffness=False)


def test_a_speed_keeps_the_step_courant_like_bound():
    sc = short(avservo.paper_scenario())
    sc.dt = 2e-3
    sc.duration = 0.02
    sc.qd0 = [600.0, 0.0, 0.0]  # 1.2 rad per step
    assert "per integration step" in refused(lambda: avservo.simulate(sc), "qd0")
    sc.qd0 = [0.0, 0.0, 0.0]
    sc.trajectory.omega = 800.0
    refused(lambda: avservo.simulate(sc), "trajectory.omega")
    sc.trajectory.omega = 1.0
    sc.trajectory.harmonics = [(5.0, 2.0, 0.0), (5.0, -900.0, 0.0)]  # every term's rate
    refused(lambda: avservo.simulate(sc), "trajectory.harmonics[1].omega")
    sc.trajectory.harmonics = []
    # the sampled loop's step is the plant's: 1 / (control rate x substeps)
    sc.trajectory.omega = 1.0
    sc.qd0 = [900.0, 0.0, 0.0]
    sc.sampling = avservo.Sampling(control_rate_hz=500.0, substeps=1)
    refused(lambda: avservo.simulate(sc), "qd0")
    sc.sampling.substeps = 2  # 0.9 rad per step
    sc.validate()


# --- one validation pass, before anything else -------------------------------------------------


@pytest.fixture
def no_stiffness_check(monkeypatch):
    """The stiffness check, replaced by a failure: validation must refuse first."""

    def check(*args, **kwargs):
        raise AssertionError("the stiffness check ran before the validation")

    monkeypatch.setattr(avservo.stiffness, "check_stiffness", check)


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda s: setattr(s, "control_rate_hz", 0), "sampling.control_rate_hz"),
        (lambda s: setattr(s, "control_rate_hz", -1), "sampling.control_rate_hz"),
        (lambda s: setattr(s, "encoders", "abc"), "sampling.encoders"),
        (
            lambda s: setattr(s, "camera", avservo.CameraSensor(latency="abc", latency_frames=1)),
            "sampling.camera.latency",
        ),
        (lambda s: setattr(s, "seed", -1), "sampling.seed"),
    ],
)
@pytest.mark.parametrize("kind", ["paper", "paper-chain", "ur5"])
def test_a_sampled_scenario_is_validated_before_the_stiffness_check(no_stiffness_check, kind, edit, field):
    sc = short(avservo.paper_scenario() if kind == "paper" else avservo.scenario(kind))
    sc.sampling = avservo.Sampling(control_rate_hz=1000.0)
    edit(sc.sampling)
    refused(lambda: avservo.simulate(sc), field)
    refused(lambda: avservo.simulate_many([sc]), f"scenarios[0].{field}")
    refused(sc.validate, field)


def test_settings_the_mode_ignores_are_validated_or_refused():
    sc = short(avservo.scenario("paper-chain"))
    sc.redundancy.q_rest = lambda: 1.0
    assert "no effect with redundancy.kind = 'none'" in refused(
        lambda: avservo.simulate(sc), "redundancy.q_rest"
    )
    sc.redundancy.q_rest = {1.0}
    refused(lambda: avservo.simulate(sc), "redundancy.q_rest")
    sampled = short(avservo.paper_scenario())
    sampled.sampling = avservo.Sampling(control_rate_hz=1000.0)
    refused(lambda: avservo.simulate(sampled, controller=avservo.IBVS(name=5)), "baseline.name")
    refused(lambda: avservo.simulate(sampled, controller=avservo.ComputedTorque(name=None)), "baseline.name")
    refused(
        lambda: avservo.simulate(sampled, controller=avservo.IBVS(depth="estimate", fixed_depth=1.0)),
        "baseline.depth",
    )
    refused(
        lambda: avservo.compare(sampled, ["paper", avservo.IBVS(lam=math.nan, name="x")]),
        "controllers[1].lam",
    )
    rendered = short(avservo.paper_scenario())
    rendered.sampling = avservo.Sampling(camera=avservo.RenderedCamera(window=0))
    refused(rendered.validate, "sampling.camera.window")
    rendered.sampling.camera = avservo.RenderedCamera(marker=avservo.Marker(radius=-1.0))
    refused(rendered.validate, "sampling.camera.marker.radius")
    refused(lambda: avservo.simulate_many([short(avservo.paper_scenario())], summary="no"), "summary")
    refused(lambda: avservo.simulate_many([short(avservo.paper_scenario())], progress="yes"), "progress")
    refused(
        lambda: avservo.sweep(sampled, {"camera.distance": avservo.Uniform(-0.1, 0.1)}, as_frame="no"),
        "as_frame",
    )
    sampled.dt = math.nan  # dt is unused behind a Sampling, and checked all the same
    refused(lambda: avservo.simulate(sampled), "dt")


# --- float-to-integer conversions: checked before the cast ---------------------------------------


@pytest.mark.parametrize("frames", [2.0**53, 2.0**63, 2.0**64, 1e20])
def test_a_huge_latency_is_refused_not_wrapped_to_an_ideal_camera(frames):
    sc = short(avservo.scenario("paper_realistic"), 0.02)
    sc.sampling.camera.latency_frames = frames
    msg = refused(lambda: avservo.simulate(sc), "sampling.camera.latency_frames")
    assert "at most 62 frames" in msg
    sc.sampling.camera.latency_frames = None
    sc.sampling.camera.latency = frames / sc.sampling.camera.rate_hz
    refused(lambda: avservo.simulate(sc), "sampling.camera.latency")


def test_a_latency_given_in_seconds_and_in_frames_must_agree():
    """latency_frames used to win silently over a latency set in seconds (the run at one frame,
    the repr showing 50 ms): two that disagree are refused by the seconds' field, naming both."""
    sc = short(avservo.scenario("paper_realistic"), 0.02)
    for cam in (avservo.CameraSensor, avservo.RenderedCamera):
        sc.sampling.camera = cam(rate_hz=60.0, latency=0.05, latency_frames=1)
        msg = refused(lambda: avservo.simulate(sc), "sampling.camera.latency")
        assert "latency_frames = 1 is 0.0166667 s at 60 Hz" in msg and "got 0.05" in msg
    # the same latency both ways, or the default seconds with frames, are one latency
    for cam in (
        avservo.CameraSensor(rate_hz=250.0, latency=0.004, latency_frames=1),
        avservo.CameraSensor(rate_hz=30.0, latency_frames=2),
    ):
        sc.sampling.camera = cam
        avservo.simulate(sc, check_stiffness=False)


def test_62_frames_of_latency_are_62_frames():
    for rate in (30.0, 60.0, 250.0):
        sc = short(avservo.paper_scenario(), 0.01)
        sc.sampling = avservo.Sampling(control_rate_hz=1000.0, camera=avservo.CameraSensor(rate_hz=rate))
        sc.sampling.camera.latency_frames = 62
        res = avservo.simulate(sc, check_stiffness=False)
        assert np.all(np.isfinite(res.x_meas))
        sc.sampling.camera.latency_frames = 63
        assert "63 frames at" in refused(lambda sc=sc: avservo.simulate(sc), "sampling.camera.latency_frames")
        sc.sampling.camera.latency_frames = None
        sc.sampling.camera.latency = 62 / rate
        avservo.simulate(sc, check_stiffness=False)


def test_a_camera_with_latency_is_never_ideal():
    """The wrap the issue found made x_meas equal x at every step: with a latency of 1 frame and
    noise, the measured image is not the true one."""
    sc = short(avservo.scenario("paper_realistic"), 0.2)
    sc.sampling.camera.latency_frames = 1
    res = avservo.simulate(sc, check_stiffness=False)
    assert not np.array_equal(res.x_meas, res.x)


@pytest.mark.parametrize("value, ok", [(2**53, True), (2**63 - 1, True), (2**63, False), (2**64, False)])
def test_integer_settings_at_2_53_2_63_2_64(value, ok):
    sc = short(avservo.paper_scenario())
    if ok:
        out = avservo.simulate_many([sc], record_every=value)
        assert len(out[0].t) == 2  # t = 0 and the last step
    else:
        refused(lambda: avservo.simulate_many([sc], record_every=value), "record_every")
    sc.sampling = avservo.Sampling(control_rate_hz=1000.0, seed=value)
    if value < 2**64:
        avservo.simulate(sc, check_stiffness=False)
    else:
        refused(lambda: avservo.simulate(sc), "sampling.seed")
    refused(
        lambda: avservo.sweep(sc, {"camera.distance": avservo.Uniform(-0.1, 0.1)}, samples=value), "samples"
    )


def test_animation_frame_counts_are_checked_before_the_cast(tmp_path):
    pytest.importorskip("matplotlib")
    from avservo.plot.animate import animate

    res = avservo.simulate(short(avservo.paper_scenario(), 0.05), check_stiffness=False)
    for kw, field in (
        ({"fps": math.inf}, "fps"),
        ({"fps": 2.0**64}, "fps"),
        ({"max_frames": 2.0**53}, "max_frames"),
        ({"duration": 1e308}, "duration"),
        ({"dpi": "80"}, "dpi"),
    ):
        with pytest.raises(ValueError) as e:
            animate(res, tmp_path / "a.gif", **kw)
        assert re.search(field, str(e.value)), (kw, str(e.value))

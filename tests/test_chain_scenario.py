"""Section IV scenarios (avservo.config): several feature points on a generic chain."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import avservo
from avservo import _core, cli

PRESETS = list(_core.chain_scenario_names())

#: V of (46) never increases in exact arithmetic; the recorded V (a sum of ~100 squares of
#: magnitude ~1e3) carries rounding of ~1e-14 V(0) and the RK4 truncation at dt = 1 ms is far
#: below that. 1e-9 V(0) leaves five orders of magnitude for that noise, while a genuine
#: violation (a wrong sign, a wrong projection) shows up as 1e-4 V(0) or more within 2 s.
V_RTOL = 1e-9


def _same(a, b, path="") -> None:
    """Recursive exact equality of two scenario dicts (arrays element-wise, inf == inf)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), (path, set(a) ^ set(b))
        for k in a:
            _same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, str) or isinstance(b, str):
        assert a == b, (path, a, b)
    elif isinstance(a, (list, tuple)) and a and isinstance(a[0], (dict, str)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{path}[{i}]")
    else:
        x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        assert x.shape == y.shape, (path, x.shape, y.shape)
        assert np.array_equal(x, y, equal_nan=True), (path, x, y)


def _short(name: str, duration: float = 2.0) -> avservo.Scenario:
    sc = avservo.scenario(name)
    sc.duration = duration
    return sc


# ------------------------------------------------------------------------ names and presets


def test_scenario_names():
    names = avservo.scenarios()
    assert names[0] == "paper"
    from avservo.presets import comparison_presets

    chains = {"paper-chain", "puma560", "ur5", "ur5-triangle", "puma560-two-points"}
    assert set(names[1:]) == chains | set(comparison_presets())
    assert isinstance(avservo.scenario("paper"), avservo.Scenario)
    for n in names[1:]:
        sc = avservo.scenario(n)
        # one class for every name; a comparison preset comes with its sampled-data loop
        assert isinstance(sc, avservo.Scenario) and sc.name == n
        assert (sc.sampling is not None) == (n in comparison_presets())
        assert sc.is_chain == (n in chains or sc.is_chain)
    with pytest.raises(avservo.ConfigError, match="ur5-triangle") as e:
        avservo.scenario("nope")
    assert e.value.field == "name" and "'nope'" in str(e.value)


@pytest.mark.parametrize("name", PRESETS)
def test_round_trip_of_every_preset(name):
    d = _core.chain_scenario_preset(name)
    sc = avservo.Scenario.from_core(d)
    _same(d, sc.to_core())
    again = avservo.Scenario.from_core(sc.to_core())
    _same(d, again.to_core())
    # a copy is independent; printing works
    c = sc.copy()
    c.points[0].offset[0] += 1.0
    c.gains.kp = 1.0
    _same(d, sc.to_core())
    assert name in repr(sc)


def test_preset_shapes_and_named_frames():
    sc = avservo.scenario("ur5-triangle")
    assert sc.dof == 6 and len(sc.points) == 3 and len(sc.trajectory) == 3
    assert all(isinstance(c, avservo.Circle) for c in sc.trajectory)
    assert sc.redundancy.kind == "rest_posture" and sc.redundancy.q_rest == sc.q0
    assert avservo.scenario("puma560-two-points").redundancy.kind == "joint_limits"
    # a point named by frame resolves like the preset's link-index form
    p = avservo.FeaturePoint("flange", [0.0, 0.0, 0.03])
    assert p.to_core(sc.robot, "p") == sc.points[0].to_core(sc.robot, "p")


# ------------------------------------------------------------------------------ bad values


def _add_point(sc):
    sc.points.append(avservo.FeaturePoint(5, [0.0, 0.0, 0.2]))
    sc.estimate.points.append(avservo.FeaturePoint(5, [0.0, 0.0, 0.2]))
    sc.trajectory.append(avservo.Circle())


BAD = [
    (lambda sc: setattr(sc.gains, "kp", [1.0, 2.0, 3.0]), "gains.kp", "6 diagonal entries"),
    (lambda sc: setattr(sc.gains, "k_s", np.eye(5)), "gains.k_s", "6x6"),
    (lambda sc: setattr(sc.gains, "l_k", [1.0, 2.0, 3.0]), "gains.l_k", "diagonal entries"),
    (lambda sc: setattr(sc.gains, "alpha", -1.0), "gains.alpha", "> 0"),
    (lambda sc: setattr(sc, "uncertain", ["link_translations", "elbow.q"]), "uncertain", "'elbow.q'"),
    (lambda sc: setattr(sc, "uncertain", "intrinsics"), "uncertain", "a list"),
    (_add_point, "points", "2m <= n"),
    (lambda sc: setattr(sc, "bounds", avservo.ChainBounds(0.99, 0.5)), "bounds", "z_hat"),
    (lambda sc: setattr(sc, "bounds", avservo.ChainBounds(0.0, 0.0)), "bounds", "relative > 0"),
    (lambda sc: setattr(sc.points[0], "link", 7), "points[0].link", "[-6, 6)"),
    (lambda sc: setattr(sc.points[0], "link", "tool0"), "points[0].link", "flange"),
    (lambda sc: setattr(sc.points[1], "offset", [1.0, 2.0]), "points[1].offset", "3 numbers"),
    (lambda sc: setattr(sc, "q0", [0.0] * 5), "q0", "6 finite numbers"),
    (lambda sc: setattr(sc, "qd0", [math.nan] * 6), "qd0", "finite"),
    (lambda sc: setattr(sc, "trajectory", sc.trajectory[:2]), "trajectory", "one per feature point"),
    (lambda sc: setattr(sc.estimate, "initial", {"nope.x": 1.0}), "estimate.initial", "camera.x"),
    (lambda sc: setattr(sc.estimate, "theta_d", "guess"), "estimate.theta_d", "'nominal'"),
    (lambda sc: setattr(sc.estimate, "theta_d", [0.0] * 3), "estimate.theta_d", "base"),
    (lambda sc: setattr(sc.camera, "rotation", np.ones((3, 3))), "camera.rotation", "rotation matrix"),
    (lambda sc: setattr(sc.camera, "alpha_x", 0.0), "camera.alpha_x", "> 0"),
    (lambda sc: setattr(sc.redundancy, "kind", "fancy"), "redundancy.kind", "callback"),
    (
        lambda sc: setattr(sc, "redundancy", avservo.Redundancy.manipulability(1.0, 9)),
        "redundancy.link",
        "[-6",
    ),
    (lambda sc: setattr(sc, "redundancy", avservo.Redundancy.callback(3)), "redundancy.psi", "callable"),
    (lambda sc: setattr(sc, "dt", 0.0), "dt", "> 0"),
    (lambda sc: setattr(sc, "estimate", "truth"), "estimate", "ChainEstimate"),
    (
        lambda sc: setattr(sc.estimate.robot.joints[1], "axis", [0, 0, 0]),
        "estimate.robot.joints[1].axis",
        "nonzero",
    ),
    # what V (46) needs of plant and controller together
    (
        lambda sc: setattr(sc.estimate.robot, "gravity_acceleration", np.array([0.0, 0.0, -5.0])),
        "estimate.robot.gravity_acceleration",
        "plant's gravity",
    ),
    (
        lambda sc: setattr(
            sc.gains, "l_z", 1e-2 * np.eye(8) + 1e-3 * np.eye(8, k=1) + 1e-3 * np.eye(8, k=-1)
        ),
        "gains.l_z",
        "diagonal",
    ),
]


@pytest.mark.parametrize("mutate, fld, fragment", BAD, ids=[b[1] + ":" + b[2] for b in BAD])
def test_bad_values_name_the_field(mutate, fld, fragment):
    sc = _short("ur5-triangle", 0.01)
    mutate(sc)
    with pytest.raises(avservo.ConfigError) as e:
        avservo.simulate(sc)
    assert e.value.field == fld, str(e.value)
    assert fld in str(e.value) and fragment in str(e.value)


def test_gain_sizes_follow_the_parameterisation():
    """l_d, l_k, l_z are sized by the core's parameterisation (chain_scenario_info)."""
    sc = _short("ur5-triangle", 0.01)
    info = sc.info()
    nd, nk, nz = (len(info[f"theta_{k}_names"]) for k in "dkz")
    assert len(info["theta_z0"]) == nz and len(info["theta_z_min"]) == nz
    assert set(info["quantity_names"]) >= {"camera.x", "alpha_x", "u0"}
    sc.gains.l_d, sc.gains.l_k, sc.gains.l_z = [1.0] * nd, [1e-3] * nk, np.eye(nz) * 1e-3
    res = avservo.simulate(sc)
    assert res.theta_d.shape[1] == nd and res.theta_k.shape[1] == nk and res.theta_z.shape[1] == nz
    sc.gains.l_k = [1e-3] * (nk + 1)
    with pytest.raises(avservo.ConfigError, match=f"gains.l_k: expected a scalar, {nk} diagonal"):
        avservo.simulate(sc)


def test_bad_record_every():
    with pytest.raises(avservo.ConfigError, match="record_every"):
        avservo.simulate(_short("ur5", 0.01), record_every=0)


# ------------------------------------------------------------------------------------ runs


@pytest.mark.parametrize("name", PRESETS)
def test_short_run_is_deterministic_and_v_non_increasing(name):
    sc = _short(name)
    a = avservo.simulate(sc, record_every=10)
    b = avservo.simulate(sc, record_every=10)
    assert a == b  # bit-identical
    n, m = sc.dof, len(sc.points)
    rows = 201
    shapes = {
        "t": (rows,), "q": (rows, n), "qd": (rows, n), "x": (rows, m, 2), "xdot": (rows, m, 2),
        "x_d": (rows, m, 2), "u": (rows, n), "z": (rows, m), "z_hat": (rows, m), "s": (rows, n),
        "lyapunov": (rows,),
    }  # fmt: skip
    for k, shape in shapes.items():
        assert getattr(a, k).shape == shape, k
    assert a.t[-1] == pytest.approx(2.0)
    for key in ("theta_d", "theta_k", "theta_z"):
        assert (
            getattr(a, key).shape[1]
            == len(a.parameter_names[key])
            == len(a.truth[key])
            == len(a.initial[key])
        )
        assert np.array_equal(getattr(a, key)[0], a.initial[key])
    assert np.all(a.theta_z >= a.theta_z_min) and np.all(a.theta_z <= a.theta_z_max)
    assert np.all(a.z_hat > 0) and np.all(a.z > 0)
    # V non-increasing up to rounding (see V_RTOL)
    assert np.diff(a.lyapunov).max() <= V_RTOL * a.lyapunov[0]
    assert a.lyapunov_increase() <= V_RTOL
    # the camera model of avservo.pinhole agrees with the core's at t = 0
    assert np.allclose(sc.initial_image(), a.x[0], atol=1e-9)
    assert np.allclose(sc.camera.depth([sc.robot.point(sc.q0, p.link, p.offset) for p in sc.points]), a.z[0])
    assert "SimResult" in repr(a) and name in repr(a)


def test_simulate_dispatches_to_chain():
    sc = _short("ur5", 0.1)
    res = avservo.simulate(sc)
    assert isinstance(res, avservo.SimResult) and len(res) == 101
    assert res == avservo.simulate(sc)
    assert res.scenario is not sc and res.scenario.name == "ur5"


def test_ur5_triangle_converges():
    """10 s of the preset: three points start 25 px from their desired positions (the initial
    pattern shifted by (25, -20) px, moving on 20 px circles) and track them within 0.31 px
    from t = 1 s on.

    Measured: 0.2715 px (max over the points and t in [1, 10] s; 0.2715 px too with a row every
    step), 0.0910 px at t = 10 s. The run is bit-deterministic for a build, so the margin only
    has to absorb round-off differences between platforms and compilers (libm, FMA contraction)
    on a smooth, converging run; 0.31 and 0.105 px (14 % and 15 % above) still fail if tracking
    gets noticeably worse (a changed gain, sign or regressor). If the preset is retuned on
    purpose, re-measure these two numbers."""
    sc = avservo.scenario("ur5-triangle")
    sc.duration = 10.0
    res = avservo.simulate(sc, record_every=10)
    e = res.point_errors
    assert np.allclose(e[0], 25.0)
    late = res.max_error_after(1.0)
    assert late.shape == (3,)
    assert late.max() < 0.31, late
    assert e[-1].max() < 0.105, e[-1]
    assert np.diff(res.lyapunov).max() <= V_RTOL * res.lyapunov[0]


def test_callback_redundancy_matches_the_builtin():
    """psi(q) = -2 (q - q0) is the preset's rest posture (gain 2, q_rest = q0): with its exact
    Jacobian the run is the same bit for bit; without, the core differentiates psi along qd
    numerically (central differences), which changes q by round-off only."""
    sc = _short("ur5", 0.5)
    q0 = np.array(sc.q0)
    base = avservo.simulate(sc, record_every=10)
    calls = []

    def psi(q):
        assert isinstance(q, np.ndarray) and q.shape == (6,)
        calls.append(1)
        return -2.0 * (q - q0)

    cb = sc.copy()
    cb.redundancy = avservo.Redundancy.callback(psi, lambda q: -2.0 * np.eye(6))
    res = avservo.simulate(cb, record_every=10)
    assert res == base
    assert len(calls) >= 4 * 500  # every RK4 stage of every step
    cb.redundancy = avservo.Redundancy.callback(psi)
    num = avservo.simulate(cb, record_every=10)
    assert np.abs(num.q - base.q).max() < 1e-10


def test_callback_exception_propagates():
    class Boom(Exception):
        pass

    def psi(q):
        if q[0] > -1.0:
            raise Boom("from psi")
        return np.zeros(6)

    sc = _short("ur5", 0.1)
    sc.redundancy = avservo.Redundancy.callback(psi)
    with pytest.raises(Boom, match="from psi"):
        avservo.simulate(sc)
    sc.redundancy = avservo.Redundancy.callback(lambda q: np.zeros(5))
    with pytest.raises(avservo.ConfigError, match=r"redundancy.psi.*shape \(6,\)"):
        avservo.simulate(sc)


def test_divergence_carries_a_partial_result():
    sc = _short("ur5", 5.0)
    sc.dt = 0.05  # far too coarse for these gains
    with pytest.raises(avservo.ConfigError, match="too stiff"):  # refused before the first step
        avservo.simulate(sc)
    with pytest.raises(avservo.DivergenceError) as e:
        avservo.simulate(sc, check_stiffness=False)
    p = e.value.partial
    assert isinstance(p, avservo.SimResult) and 0 < len(p) < 101
    assert p.t[-1] <= e.value.t and np.all(np.isfinite(p.q))


def test_look_at_and_project():
    cam = avservo.PinholeCamera.look_at(
        [2.0, 0.0, 1.0], [0.0, 0.0, 1.0], alpha=(500, 600), principal=(10, 20)
    )
    assert np.allclose(cam.rotation.T @ cam.rotation, np.eye(3)) and np.linalg.det(cam.rotation) > 0
    assert np.allclose(cam.rotation[:, 2], [-1.0, 0.0, 0.0])
    # the target is at the principal point; a point above it is higher in the image (smaller v)
    x = cam.project([[0.0, 0.0, 1.0], [0.0, 0.0, 1.5], [0.0, -0.5, 1.0]])
    assert np.allclose(x[0], [10.0, 20.0])
    assert x[1, 1] < 20.0 and np.isclose(x[1, 0], 10.0)
    assert np.isclose(x[1, 1], 20.0 - 600 * 0.5 / 2.0)
    assert np.isclose(x[2, 0], 10.0 - 500 * 0.5 / 2.0)  # looking along -x with z up, +y is right
    assert cam.depth([0.0, 0.0, 1.0]) == pytest.approx(2.0)
    with pytest.raises(avservo.ConfigError, match="up"):
        avservo.PinholeCamera.look_at([0, 0, 2], [0, 0, 0])


def test_hand_built_scenario():
    """A scenario assembled from the dataclasses (no estimate: the controller knows the truth)."""
    robot = avservo.ur5()
    for j, a in zip(robot.joints, [0.4, 0.4, 0.4, 0.1, 0.1, 0.1], strict=True):
        j.armature = a  # as the preset: the bare wrist is too light (stiff) for RK4 at 1 ms
    q0 = [0.0, -1.2, 1.4, -1.8, -math.pi / 2, 0.0]
    points = [
        avservo.FeaturePoint("flange", [0.0, 0.0, 0.05]),
        avservo.FeaturePoint("flange", [0.06, 0, 0.05]),
    ]
    r = np.array([robot.point(q0, p.link, p.offset) for p in points])
    cam = avservo.PinholeCamera.look_at(r.mean(axis=0) + [1.4, 0.5, 0.6], r.mean(axis=0))
    sc = avservo.Scenario(
        name="hand-built",
        robot=robot,
        camera=cam,
        points=points,
        trajectory=[avservo.Circle(list(x + [10.0, 0.0]), 10.0, 0.5, 0.0) for x in cam.project(r)],
        redundancy=avservo.Redundancy.rest_posture(q0, 2.0),
        q0=q0,
        duration=0.5,
    )
    d = sc.to_core()
    assert d["points"][0]["link"] == 5 and d["estimate"]["points"] == d["points"]
    res = avservo.simulate(sc)
    assert res.x.shape == (501, 2, 2)
    assert np.allclose(res.x[0], cam.project(r), atol=1e-9)
    # the nominal model is the truth, so theta_k(0) and theta_z(0) are exact
    assert np.allclose(res.initial["theta_k"], res.truth["theta_k"])
    assert np.allclose(res.initial["theta_z"], res.truth["theta_z"])


# ------------------------------------------------------------------------- figures and CLI


def test_chain_figures(tmp_path):
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    from avservo import plot
    from avservo.plot.estimates import _math_name

    res = avservo.simulate(_short("ur5-triangle", 1.0), record_every=10)
    fig = plot.plot_chain_image(res)
    ax = fig.axes[0]
    assert ax.yaxis_inverted() and "px" in ax.get_xlabel() and "px" in ax.get_ylabel()
    lines = ax.get_lines()
    for i in range(3):
        assert any(np.array_equal(ln.get_xdata(), res.x[:, i, 0]) for ln in lines)
        # the desired path: a wide light band under the actual one, in the point's colour
        band = [ln for ln in lines if np.array_equal(ln.get_ydata(), res.x_d[:, i, 1])]
        actual = [ln for ln in lines if np.array_equal(ln.get_ydata(), res.x[:, i, 1])]
        assert any(b.get_linewidth() >= 3 * a.get_linewidth() and b.get_color() == a.get_color()
                   for b in band for a in actual)  # fmt: skip
    closed = [ln for ln in lines if len(ln.get_xdata()) == 4]  # the triangles at t = 0 and the end
    assert len(closed) >= 2
    assert plot.plot_chain_errors(res).axes[0].get_yscale() == "log"
    labels = [t.get_text() for t in plot.plot_chain_estimates(res).axes[0].get_legend().get_texts()]
    # the 10 groups of coinciding curves moved most are named (each parameter of a group), the
    # rest under one "other" entry, and the truth line
    assert 3 <= len(labels) <= 13
    named = " ".join(labels)
    unnamed = [n for n in res.parameter_names["theta_k"] if _math_name(n) not in named]
    assert not unnamed or any("other" in s for s in labels)
    matplotlib.pyplot.close("all")
    paths = plot.chain_figures(res, tmp_path / "figs", dpi=50)
    assert [p.stem for p in paths] == list(plot.CHAIN_FIGURES)
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not matplotlib.pyplot.get_fignums()


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run(
        [sys.executable, "-m", "avservo", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=300,
    )


def test_cli_run_chain_writes_figures(tmp_path):
    p = _run("run", "ur5-triangle", "--out", "tmp", "--duration", "2", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    out = tmp_path / "tmp"
    from avservo.plot import CHAIN_FIGURES

    for name in CHAIN_FIGURES:
        f = out / f"{name}.png"
        assert f.is_file() and f.stat().st_size > 1000, f
    with np.load(out / "ur5-triangle.npz") as z:
        assert z["x"].shape == (2001, 3, 2)
        err = np.linalg.norm(z["x"] - z["x_d"], axis=2)
    for text in ("final error", "max after 1 s", "V non-increasing", "yes", "wall time", "ur5-triangle.npz"):
        assert text in p.stdout, text
    assert f"{err[-1, 2]:.4g} px" in p.stdout
    assert p.stderr == ""


def test_cli_run_unknown_name(capsys):
    assert cli.main(["run", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: unknown scenario 'nope'") and "ur5-triangle" in err and "paper" in err


def test_cli_run_paper_is_the_paper_command(tmp_path, capsys):
    assert cli.main(["run", "paper", "--out", str(tmp_path), "--duration", "0.1", "--no-figures"]) == 0
    out = capsys.readouterr().out
    assert "paper scenario" in out and (tmp_path / "paper.npz").is_file()
    assert cli.main(["run", "ur5", "--duration", "0.2", "--record-every", "10", "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    assert cli.main(["run", "ur5", "--record-every", "0"]) == 2


def test_a_users_urdf_end_to_end():
    """The issue's 'done when': load a URDF, place a camera, attach points, and run the paper's
    controller with uncertain link translations, point offsets, camera position and intrinsics
    (initial estimates 20 % short, 5 cm and 12 % off, principal point 20 px off) and unknown
    dynamics. The two points converge from 25 px to well under a pixel (measured 0.26 px at
    worst over t in [5, 10] s) and V (46) never increases."""
    robot = avservo.SerialChain.from_urdf(Path(__file__).parent / "data" / "ur5.urdf", tip_link="tool0")
    for j, a in zip(robot.joints, [0.4, 0.4, 0.4, 0.1, 0.1, 0.1], strict=True):
        j.armature = a
    q0 = np.array([0.0, -1.2, 1.4, -1.8, -math.pi / 2, 0.0])
    points = [
        avservo.FeaturePoint("tool0", (0.0, 0.0, 0.03)),
        avservo.FeaturePoint("tool0", (0.06, 0.0, 0.03)),
    ]
    r = np.array([robot.point(q0, *robot.resolve_point(p.link, p.offset)) for p in points])
    cam = avservo.PinholeCamera.look_at(r.mean(axis=0) + [1.4, 0.5, 0.6], r.mean(axis=0))
    uncertain = ["link_translations", "point_offsets", "camera_position", "intrinsics"]
    sc = avservo.Scenario(
        name="my-urdf",
        robot=robot,
        camera=cam,
        points=points,
        estimate=avservo.ChainEstimate(robot=robot, camera=cam, points=points),
        uncertain=uncertain,
        trajectory=[avservo.Circle(list(x + [25.0, -20.0]), 20.0, 0.5, 0.0) for x in cam.project(r)],
        redundancy=avservo.Redundancy.rest_posture(q0, 2.0),
        q0=list(q0),
        duration=10.0,
    )
    names = sc.info()["quantity_names"]
    initial = {}
    for name, value in zip(names, _quantity_values(sc, names), strict=True):
        if name in ("alpha_x", "alpha_y"):
            initial[name] = 0.88 * value
        elif name.startswith("camera."):
            initial[name] = value + 0.05
        elif name in ("u0", "v0"):
            initial[name] = value + 20.0
        else:
            initial[name] = 0.8 * value
    sc.estimate.initial = initial
    info = sc.info()
    assert not np.allclose(info["theta_k0"], info["theta_k_true"])
    res = avservo.simulate(sc, record_every=10)
    assert np.allclose(res.point_errors[0], 25.0)  # x_d(0) = centre + (0, radius)
    assert res.max_error_after(5.0).max() < 0.5, res.max_error_after(5.0)
    assert np.diff(res.lyapunov).max() <= V_RTOL * res.lyapunov[0]


def _quantity_values(sc: avservo.Scenario, names: list[str]) -> list[float]:
    """Nominal values of the uncertain quantities, read from the scenario's dataclasses."""
    core = sc.to_core()
    chain = core["estimate"]["robot"]
    cam = core["estimate"]["camera"]
    out = []
    for n in names:
        head, _, axis = n.rpartition(".")
        k = "xyz".index(axis) if axis in ("x", "y", "z") else None
        if n in ("alpha_x", "alpha_y", "u0", "v0"):
            out.append(float(cam[n]))
        elif head == "camera":
            out.append(float(np.asarray(cam["position"])[k]))
        elif head.startswith("point"):
            out.append(float(core["estimate"]["points"][int(head[5:])]["offset"][k]))
        else:
            j = list(chain["joint_names"]).index(head)
            out.append(float(np.asarray(chain["origin_xyz"])[j][k]))
    return out


def test_chain_controller_matches_the_simulation():
    """The standalone controller evaluates exactly what the closed loop evaluates: at the
    recorded states of a run, its torque equals the recorded one bit for bit; ``step`` advances
    its own estimates by dt times the rates (explicit Euler) and leaves them inside the bounds."""
    sc = _short("ur5-triangle", 0.05)
    res = avservo.simulate(sc)
    ctl = avservo.AdaptiveController(sc)
    est0 = ctl.estimates
    for k in (0, 17, 50):
        out = ctl.evaluate(
            res.t[k],
            res.q[k],
            res.qd[k],
            res.x[k],
            res.xdot[k],
            res.theta_d[k],
            res.theta_k[k],
            res.theta_z[k],
        )
        assert np.array_equal(out.u, res.u[k]), k
        assert np.array_equal(out.z_hat, res.z_hat[k])
    np.testing.assert_array_equal(ctl.estimates["theta_k"], est0["theta_k"])  # evaluate is pure
    out = ctl.step(0.0, res.q[0], res.qd[0], res.x[0].ravel(), res.xdot[0].ravel(), 1e-3)
    after = ctl.estimates
    np.testing.assert_allclose(
        after["theta_k"], est0["theta_k"] + 1e-3 * out.theta_k_rate, rtol=0, atol=1e-15
    )
    np.testing.assert_allclose(
        after["theta_d"], est0["theta_d"] + 1e-3 * out.theta_d_rate, rtol=0, atol=1e-15
    )
    with pytest.raises(avservo.ConfigError, match="x"):
        ctl.step(0.0, res.q[0], res.qd[0], res.x[0][:2], res.xdot[0], 1e-3)
    with pytest.raises(avservo.ConfigError, match="dt"):
        ctl.step(0.0, res.q[0], res.qd[0], res.x[0], res.xdot[0], 0.0)


# ------------------------------------------------------------- a point behind the camera


@pytest.mark.parametrize("sampled", [False, True], ids=["continuous", "sampled"])
def test_a_point_that_goes_behind_the_camera_stops_the_run_naming_it(sampled):
    """The camera (2) sees only points in front of it: a run whose point crosses the camera's
    plane stops with a DivergenceError naming the point, at the start of the step, with finite
    partial rows; the image plane itself is unbounded (no sensor edge)."""
    sc = avservo.scenario("paper-chain")
    sc.duration = 1.0
    q0 = np.asarray(sc.q0, dtype=float)
    tip = sc.robot.point(q0, sc.points[0].link, sc.points[0].offset)
    # the camera 10 cm from the point, looking at it; the arm starts moving towards it at 3 m/s,
    # with the depth known and the image gains negligible (nothing else can fail first)
    jac = sc.robot.point_jacobian(q0, sc.points[0].link, sc.points[0].offset)
    towards = np.linalg.lstsq(jac, -np.array([0.0, 0.0, 1.0]), rcond=None)[0]
    cam = avservo.PinholeCamera.look_at(tip + [0.0, 0.0, -0.1], tip, up=(1.0, 0.0, 0.0))
    sc.camera, sc.estimate, sc.bounds, sc.uncertain = cam, None, avservo.ChainBounds(), []
    sc.trajectory = [avservo.Circle(list(cam.project(tip[None])[0]), 1.0, 0.5, 0.0)]
    sc.gains.kp = sc.gains.kv = 1e-9
    sc.qd0 = list(3.0 * towards)
    if sampled:
        sc.sampling = avservo.Sampling(control_rate_hz=2000.0)
    with pytest.raises(avservo.DivergenceError, match="feature point 0 went behind the camera") as e:
        avservo.simulate(sc, check_stiffness=False)
    assert 0.0 < e.value.t < 0.5
    p = e.value.partial
    assert len(p) >= 1 and all(np.all(np.isfinite(a)) for a in p.arrays().values())
    assert np.all(p.z > 0) and p.t[-1] <= e.value.t


def test_relative_bounds_beside_explicit_ones_are_refused_not_ignored():
    sc = _short("paper-chain", 0.01)
    assert sc.bounds.min is not None  # the preset's explicit box
    sc.bounds.relative = 0.5
    with pytest.raises(avservo.ConfigError) as e:
        avservo.simulate(sc)
    assert e.value.field == "bounds.relative"
    # the dict form of explicit bounds still works
    sc = _short("paper-chain", 0.01)
    sc.bounds = {"min": sc.bounds.min, "max": sc.bounds.max}
    assert len(avservo.simulate(sc)) == 11


def test_a_chains_repr_is_short_and_names_its_joints():
    """A scenario printed its robot twice in full (about 10,000 characters for ur5-triangle)."""
    sc = avservo.scenario("ur5-triangle")
    r = repr(sc.robot)
    assert r.startswith("SerialChain(name='ur5', 6 joints ['shoulder_pan',") and "frames ['flange']" in r
    assert len(repr(sc)) < 3000

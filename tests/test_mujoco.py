"""The MuJoCo plant (avservo.plants.mujoco): an independent physics engine against avservo's model.

1. The MJCF built from a scenario's robot and camera fields loads, and MuJoCo's compiled model has
   the scenario's masses, inertias, joint axes, armature and camera pose.
2. At random states MuJoCo's rigid-body algorithms agree with avservo's closed forms: the mass
   matrix (mj_fullM, armature included) with ``robot.inertia``, the bias forces qfrc_bias with
   C(q, qd) qd + g(q), the site Jacobian (mj_jacSite) with ``robot.jacobian``, the site position
   with ``forward_kinematics``, and the projection through MuJoCo's camera with
   ``camera.project`` / ``image_velocity`` / ``depth``. Observed errors are ~1e-13 relative at
   worst (double-precision roundoff); the tolerance is 1e-11 relative to each quantity's scale.
3. The paper's controller, on its own, converges on the MuJoCo plant.
4. Trajectory agreement with avservo's own sampled-data plant (2 kHz, zero-order hold, RK4 at
   T/2), 5 s of the paper scenario, max |q_mujoco - q_ours| (rad), measured:

   ==================  ========  ===============================================
   MuJoCo timestep     max |dq|  reading
   ==================  ========  ===============================================
   T   (0.5 ms)        7.9e-13   RK4 truncation, dominated by MuJoCo's larger step
   T/2 (0.25 ms)       1.0e-15   the same RK4 on the same ODE: roundoff only
   T/4 (0.125 ms)      5.7e-14   RK4 truncation, now dominated by ours (at T/2)
   T/4 vs ours at T/4  2.0e-15   same step again: roundoff only
   ==================  ========  ===============================================

   RK4's global error goes as h^4: against ours at T/2, MuJoCo at T differs by (1 - 1/16) C T^4
   and at T/4 by (1/16 - 1/256) C T^4, a ratio of 16 (measured 14). The assertions allow 100x
   the roundoff level (platform-dependent summation order) and 10x the truncation level, and
   check the ratio within [8, 32].
5. Offscreen rendering (``MUJOCO_GL=egl``; skipped with the reason if no backend works): the
   rendered marker sphere on the feature point is where ``project_site`` puts it (measured
   within 0.41 px over 6 states; asserted 1 px).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

mujoco = pytest.importorskip(
    "mujoco", reason="MuJoCo is not installed (`pip install mujoco`); the MuJoCo plant tests are skipped"
)

import avservo  # noqa: E402
from avservo.plants import mujoco as mp  # noqa: E402

N_STATES = 20
SEED = 7
RTOL = 1e-11

ROBOTS = {
    "paper": {},
    # every field changed, unequal values: swapped links or hard-coded constants cannot hide
    "altered": {
        "link_lengths": [0.3, 0.7, 0.45],
        "link1_inertia": 0.8,
        "masses": [3.0, 7.0],
        "com": [0.2, 0.4],
        "inertia_transverse": [0.11, 0.37],
        "inertia_axial": [0.02, 0.05],
        "armature": [0.1, 2.0, 3.0],
        "gravity_acceleration": 9.80665,
    },
}


def scenario(name: str) -> avservo.Scenario:
    sc = avservo.paper_scenario()
    for k, v in ROBOTS[name].items():
        setattr(sc.robot, k, v)
    if name == "altered":
        sc.camera.distance, sc.camera.height = 2.3, 0.35
        sc.camera.alpha_x = sc.camera.alpha_y = 900.0
    return sc


def close(a, b, scale=None) -> float:
    """max |a - b| relative to the scale of b (at least 1)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    s = max(float(np.abs(b).max()), 1.0) if scale is None else scale
    return float(np.abs(a - b).max()) / s


def body(model, name):
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_model_matches_scenario(name):
    sc = scenario(name)
    model, data = mp.load_model(sc)
    r = sc.robot
    assert model.nq == model.nv == model.nu == 3
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert model.opt.timestep == pytest.approx(0.5 / 2000, rel=1e-15)
    np.testing.assert_allclose(model.opt.gravity, [0, 0, -r.gravity_acceleration], rtol=0, atol=0)
    b1, b2, b3 = (body(model, n) for n in ("link1", "link2", "link3"))
    assert model.body_mass[b1] == mp.LINK1_MASS
    np.testing.assert_array_equal(model.body_mass[[b2, b3]], r.masses)
    assert model.body_inertia[b1][2] == r.link1_inertia
    for b, i in ((b2, 0), (b3, 1)):
        # principal axes = the link frame: (I_a, I_t, I_t) with no re-ordering or rotation
        np.testing.assert_allclose(
            model.body_inertia[b], [r.inertia_axial[i], r.inertia_transverse[i], r.inertia_transverse[i]]
        )
        np.testing.assert_allclose(model.body_iquat[b], [1, 0, 0, 0], atol=1e-15)
        np.testing.assert_allclose(model.body_ipos[b], [r.com[i], 0, 0])
    np.testing.assert_allclose(
        model.body_pos[[b1, b2, b3]], [[0, 0, 0], [0, 0, r.link_lengths[0]], [r.link_lengths[1], 0, 0]]
    )
    np.testing.assert_array_equal(model.jnt_axis, [[0, 0, 1], [0, -1, 0], [0, -1, 0]])
    np.testing.assert_array_equal(model.dof_armature, r.armature)
    np.testing.assert_array_equal(model.dof_damping, 0)
    np.testing.assert_array_equal(model.dof_frictionloss, 0)
    np.testing.assert_array_equal(model.actuator_gear[:, 0], 1)
    assert not model.actuator_ctrllimited.any()
    # camera: at (d, 0, height), x (image u) along +y, y (image up) along +z, looking along -x
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, mp.CAMERA_NAME)
    np.testing.assert_allclose(data.cam_xpos[cam], [sc.camera.distance, 0, sc.camera.height], atol=1e-15)
    rot = data.cam_xmat[cam].reshape(3, 3)
    np.testing.assert_allclose(rot, [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-15)
    f = 400.0 / np.tan(np.radians(model.cam_fovy[cam]) / 2)
    assert f == pytest.approx(sc.camera.alpha_y, rel=1e-12)


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_dynamics_kinematics_and_camera_match(name):
    sc = scenario(name)
    model, data = mp.load_model(sc)
    robot, cam = sc.robot, sc.camera
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, mp.SITE_NAME)
    rng = np.random.default_rng(SEED)
    worst = dict.fromkeys(("M", "bias", "J", "fk", "x", "xdot", "z"), 0.0)
    for _ in range(N_STATES):
        q = rng.uniform(-np.pi, np.pi, 3)
        qd = rng.normal(0, 2, 3)
        r = robot.forward_kinematics(q)
        if cam.depth(r) < 0.3:  # the point must be in front of the camera
            q[0] += np.pi
            r = robot.forward_kinematics(q)
        data.qpos[:], data.qvel[:] = q, qd
        mujoco.mj_forward(model, data)
        m_full = np.zeros((3, 3))
        mujoco.mj_fullM(model, data, m_full)
        jacp = np.zeros((3, 3))
        mujoco.mj_jacSite(model, data, jacp, None, site)
        x, xdot, z = mp.project_site(model, data)
        jm = robot.jacobian(q)
        bias = robot.coriolis(q, qd) @ qd + robot.gravity(q)
        for key, got, want in (
            ("M", m_full, robot.inertia(q)),
            ("bias", data.qfrc_bias, bias),
            ("J", jacp, jm),
            ("fk", data.site_xpos[site], r),
            ("x", x, cam.project(r)),
            ("xdot", xdot, cam.image_velocity(r, jm @ qd)),
            ("z", z, cam.depth(r)),
        ):
            worst[key] = max(worst[key], close(got, want))
    assert max(worst.values()) < RTOL, worst


def test_unsupported_settings_raise_config_error():
    sc = avservo.paper_scenario()
    sc.camera.alpha_x = 1100.0
    with pytest.raises(avservo.ConfigError, match="alpha_x == alpha_y") as e:
        mp.mjcf(sc)
    assert e.value.field == "camera.alpha_x"
    with pytest.raises(avservo.ConfigError, match="positive mass and inertia") as e:
        bad = avservo.paper_scenario()
        bad.robot.inertia_axial = [0.0, 0.01]
        mp.mjcf(bad)
    assert e.value.field == "robot.inertia_axial"
    sc = avservo.paper_scenario()
    sc.sampling = avservo.Sampling(substeps=0)
    with pytest.raises(avservo.ConfigError, match="sampling.substeps"):
        avservo.simulate(sc, plant="mujoco")
    with pytest.raises(avservo.ConfigError, match="plant"):
        avservo.simulate(sc, plant="bullet")


def test_mujoco_is_optional(monkeypatch):
    # `import avservo` does not import MuJoCo
    code = "import sys, avservo, avservo.plants.mujoco; assert 'mujoco' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
    # without MuJoCo, the functions that need it say how to install it; mjcf (a string) works
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(ImportError, match="pip install mujoco"):
        avservo.simulate(avservo.paper_scenario(), plant="mujoco")
    assert "<mujoco" in mp.mjcf(avservo.paper_scenario())


@pytest.fixture(scope="module")
def runs():
    """5 s of the paper scenario at 2 kHz: ours (substeps 2 and 4) and MuJoCo at T, T/2, T/4."""
    sc = avservo.paper_scenario()
    sc.duration = 5.0
    sc.sampling = avservo.Sampling()  # 2 kHz, ideal sensors, RK4 at T/2
    ours4 = sc.copy()
    ours4.sampling.substeps = 4
    runs = {"ours": avservo.simulate(sc), "ours/4": avservo.simulate(ours4)}
    for k in (1, 2, 4):
        sk = sc.copy()
        sk.sampling.substeps = k  # MuJoCo's timestep T / k
        runs[f"mujoco/{k}"] = avservo.simulate(sk, plant="mujoco")
    return runs


def test_controller_converges_on_mujoco(runs):
    res = runs["mujoco/2"]
    assert isinstance(res, avservo.SimResult) and res.controller == "paper"
    assert len(res) == 10001 and res.t[-1] == pytest.approx(5.0)
    e = res.image_error
    assert e[0] == pytest.approx(40.9, abs=0.05)
    assert e[res.t >= 0.5].max() < 1.0
    assert np.all(np.isfinite(res.lyapunov)) and res.lyapunov.shape == (10001,)
    for key, width in (("theta_d", 10), ("theta_k", 6), ("theta_z", 3)):
        assert getattr(res, key).shape == (10001, width)
    assert np.all(res.z > 0) and np.all(res.z_hat > 0)


def test_agreement_with_our_plant(runs):
    ours = runs["ours"]
    dq = {k: float(np.abs(runs[f"mujoco/{k}"].q - ours.q).max()) for k in (1, 2, 4)}
    # same RK4 step (T/2): roundoff (measured 1.0e-15)
    assert dq[2] < 1e-13, dq
    # different steps: RK4 truncation, measured 7.9e-13 (T) and 5.7e-14 (T/4)
    assert 1e-14 < dq[1] < 1e-11, dq
    assert 1e-15 < dq[4] < 1e-12, dq
    assert 8 < dq[1] / dq[4] < 32, dq  # h^4: 16 expected
    # MuJoCo at T/4 against ours at T/4: roundoff again (measured 2.0e-15)
    assert float(np.abs(runs["mujoco/4"].q - runs["ours/4"].q).max()) < 1e-13
    # every recorded field agrees at the same step, the controller's side included
    same = runs["mujoco/2"]
    for key in ("qd", "x", "xdot", "u", "theta_d", "theta_k", "theta_z", "z", "z_hat", "lyapunov", "x_d"):
        a, b = getattr(same, key), getattr(ours, key)
        assert a.shape == b.shape, key
        assert close(a, b) < 1e-11, (key, close(a, b))


RENDER_SCRIPT = r"""
import json, sys
import numpy as np
import mujoco
import avservo
from avservo.plants import mujoco as mp

sc = avservo.paper_scenario()
model, data = mp.load_model(sc)
marker = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, mp.MARKER_NAME)
rng = np.random.default_rng(3)
out = []
for q in [sc.q0] + [rng.uniform([-0.3, -0.8, 0.2], [0.3, 0.2, 1.2]) for _ in range(5)]:
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    seg = mp.render_frame(model, data, segmentation=True)
    rgb = mp.render_frame(model, data)
    mask = (seg[..., 0] == marker) & (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM))
    rows, cols = np.nonzero(mask)
    x, _, z = mp.project_site(model, data)
    out.append({"x": x.tolist(), "n": int(mask.sum()), "rgb_shape": list(rgb.shape),
                "rgb_std": float(rgb.std()),
                "centroid": [float(cols.mean() + 0.5 - 400), float(rows.mean() + 0.5 - 400)]})
json.dump(out, sys.stdout)
"""


def test_rendered_marker_is_where_we_project_it():
    """Offscreen rendering (MUJOCO_GL=egl, in a subprocess: the backend is chosen at import).

    The centroid of the rendered marker sphere (radius 0.04 m, about 27 px at 1.5 m) must be within
    1 px of the projection of its centre: perspective moves a sphere's image centroid outward by
    about |x| (R / z)^2 (0.2-0.3 px here), and pixels quantise it (measured: 0.3 px at q0)."""
    env = {**os.environ, "MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"}
    proc = subprocess.run([sys.executable, "-c", RENDER_SCRIPT], env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"no offscreen OpenGL backend (MUJOCO_GL=egl): {proc.stderr.strip().splitlines()[-1:]}")
    for frame in json.loads(proc.stdout):
        assert frame["rgb_shape"] == [800, 800, 3] and frame["rgb_std"] > 1.0
        assert frame["n"] > 500, frame
        assert np.abs(np.subtract(frame["centroid"], frame["x"])).max() < 1.0, frame


def test_sensors_and_actuators_act_on_the_mujoco_plant():
    """The one sampled loop runs the realistic preset's camera sensor, encoders and torque
    limits against MuJoCo as against avservo's plant (measured: 2e-13 px apart over 0.5 s), and
    they act: the measurements differ from the truth and the limits clip."""
    sc = avservo.scenario("paper_realistic")
    sc.duration = 0.5
    sc.sampling.actuators = avservo.Actuators(max_torque=[60.0, 60.0, 60.0])
    a = avservo.simulate(sc, plant="mujoco")
    b = avservo.simulate(sc, check_stiffness=False)
    assert np.abs(a.x - b.x).max() < 1e-9 and np.abs(a.u - b.u).max() < 1e-6
    assert np.abs(a.x_meas - a.x).max() > 0.1  # the camera's latency and noise
    assert np.abs(a.q_meas - a.q).max() > 0.0  # the encoders' quantisation
    assert a.saturation.max() > 0.0 and np.abs(a.u).max() <= 60.0
    assert np.abs(a.u_cmd).max() > 60.0


VIEW_SCRIPT = r"""
import sys
import matplotlib
matplotlib.use("Agg")
import numpy as np
import avservo
from avservo.plot import camera_view

sc = avservo.paper_scenario()
sc.duration = 0.5
res = avservo.simulate(sc, plant="mujoco")
fig = camera_view(res, 0.4)
ax = fig.axes[0]
img = ax.images[0].get_array()
lines = {l.get_label(): l for l in ax.get_lines()}
now = lines["feature point now"].get_xydata()[0]
k = int(np.searchsorted(res.t, 0.4))
assert img.shape == (800, 800, 3), img.shape
assert np.allclose(now, res.x[k] + 400.0), (now, res.x[k])
assert ax.get_title() and ax.get_xlabel() and ax.get_ylabel()
# the zoom holds the paths; no text leaves the canvas
x0, x1 = sorted(ax.get_xlim())
assert x0 <= res.x_d[:, 0, 0].min() + 400.0 and res.x_d[:, 0, 0].max() + 400.0 <= x1 and x1 - x0 < 400
fig.canvas.draw()
bb, box = fig.get_tightbbox(fig.canvas.get_renderer()), fig.bbox_inches
assert box.x0 - 0.01 <= bb.x0 and bb.x1 <= box.x1 + 0.01 and box.y0 - 0.01 <= bb.y0 and bb.y1 <= box.y1 + 0.01
fig.savefig(sys.argv[1])
"""


def test_camera_view_draws_the_paths_over_the_rendered_frame(tmp_path):
    pytest.importorskip("matplotlib")
    env = {**os.environ, "MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"}
    out = tmp_path / "view.png"
    proc = subprocess.run(
        [sys.executable, "-c", VIEW_SCRIPT, str(out)], env=env, capture_output=True, text=True
    )
    if proc.returncode != 0 and "gl" in proc.stderr.lower() and "AssertionError" not in proc.stderr:
        pytest.skip(f"no offscreen OpenGL backend (MUJOCO_GL=egl): {proc.stderr.strip().splitlines()[-1:]}")
    assert proc.returncode == 0, proc.stderr
    assert out.stat().st_size > 10_000


def test_an_unstable_mujoco_run_stops_with_divergence_error():
    """The paper's gains with a 1 kHz hold are unstable (README, Deviations); MuJoCo would reset
    its state and carry on, so the loop must stop and say when and why."""
    sc = avservo.paper_scenario()
    sc.duration = 0.5
    sc.sampling = avservo.Sampling(control_rate_hz=1000.0)
    with pytest.raises(avservo.DivergenceError) as info:
        avservo.simulate(sc, plant="mujoco")
    e = info.value
    assert 0 < e.t < 0.1 and e.cause
    assert np.all(np.isfinite(e.partial.q)) and len(e.partial) >= 1

"""The user's own MuJoCo model as the plant: ``simulate(sc, plant="mujoco")`` on a chain read by
``SerialChain.from_mjcf`` runs the MJCF it came from (its integrator, limits, friction), and
``plant=`` an ``MjModel`` or an MJCF path runs that one; models that do not fit the chain are
refused naming ``plant``.

1. A 3-joint MJCF arm with RK4 and nothing avservo's plant lacks: its run equals avservo's own
   plant to roundoff (measured ~2e-13 px; asserted 1e-9), with the armature that
   ``from_mjcf(armature=...)`` added written into the run's copy of the model (without it the
   runs differ by ~1e-3 px).
2. The same arm with ``frictionloss`` and ``implicitfast``: MuJoCo's own physics acts (the runs
   differ by ~0.1 px; asserted > 1e-3), while the rebuilt model (``rebuilt_model``, the
   reference) still equals avservo's plant (asserted 1e-9 px).
"""

from __future__ import annotations

import numpy as np
import pytest

import avservo

mujoco = pytest.importorskip("mujoco", reason="the MuJoCo plant needs MuJoCo (pip install mujoco)")
from avservo.plants import mujoco as mp  # noqa: E402

ARM = """<mujoco model="arm3">
  <compiler angle="radian"/>
  <option integrator="{integrator}"/>
  <worldbody>
    <body name="l1" pos="0 0 0.2">
      <joint name="j1" axis="0 0 1" armature="0.05" damping="0.1"/>
      <inertial pos="0 0 0.05" mass="2" diaginertia="0.01 0.01 0.008"/>
      <body name="l2" pos="0 0 0.1">
        <joint name="{j2}" axis="0 1 0" armature="0.05" frictionloss="{frictionloss}"/>
        <inertial pos="0.15 0 0" mass="1.5" diaginertia="0.002 0.012 0.012"/>
        <body name="l3" pos="{l3} 0 0">
          <joint name="j3" axis="0 1 0" armature="0.02"/>
          <inertial pos="0.12 0 0" mass="1" diaginertia="0.001 0.006 0.006"/>
          <site name="tip" pos="0.25 0 0"/>
        </body>
      </body>
    </body>{extra}
  </worldbody>
</mujoco>
"""


def _xml(integrator="RK4", frictionloss=0.0, j2="j2", l3=0.3, extra=""):
    return ARM.format(integrator=integrator, frictionloss=frictionloss, j2=j2, l3=l3, extra=extra)


def _scenario(path, **kw):
    sc = avservo.scenario_for(avservo.SerialChain.from_mjcf(path, **kw), ["tip"])
    sc.duration = 0.5
    sc.sampling = avservo.Sampling()
    return sc


def _gap(a, b):
    return float(np.abs(a.x - b.x).max())


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    path = tmp_path_factory.mktemp("mj") / "arm.xml"
    path.write_text(_xml())
    return path


def test_the_file_a_chain_came_from_is_the_plant(plain):
    sc = _scenario(plain, armature=[0.1, 0.0, 0.2])
    own = avservo.simulate(sc, check_stiffness=False)
    theirs = avservo.simulate(sc, plant="mujoco")
    assert (own.plant, theirs.plant) == ("avservo", "mujoco (arm.xml)")
    assert "on mujoco (arm.xml)" in repr(theirs)
    assert _gap(theirs, own) < 1e-9
    # a path or a model given as plant= runs as it is: its own armature (the chain's extra is
    # not in it); the model is never changed by the run
    model = mujoco.MjModel.from_xml_path(str(plain))
    by_model = avservo.simulate(sc, plant=model)
    assert by_model.plant == "mujoco (MjModel)"
    assert _gap(avservo.simulate(sc, plant=str(plain)), by_model) == 0.0
    assert _gap(by_model, own) > 1e-3
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and model.opt.timestep == 0.002
    assert not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_ACTUATION


def test_the_models_own_physics_acts_and_the_rebuilt_model_is_the_reference(tmp_path):
    path = tmp_path / "arm.xml"
    path.write_text(_xml(integrator="implicitfast", frictionloss=0.3))
    sc = _scenario(path)
    own = avservo.simulate(sc, check_stiffness=False)
    theirs = avservo.simulate(sc, plant="mujoco")
    assert np.all(np.isfinite(theirs.x)) and _gap(theirs, own) > 1e-3
    ref = avservo.simulate(sc, plant=mp.rebuilt_model(sc))
    assert _gap(ref, own) < 1e-9


def test_the_paper_arm_runs_its_rebuilt_model():
    sc = avservo.paper_scenario()
    sc.duration = 0.05
    res = avservo.simulate(sc, plant="mujoco")
    assert res.plant == "mujoco (rebuilt)"
    with pytest.raises(avservo.ConfigError, match="chain scenario") as e:
        avservo.simulate(sc, plant=mp.rebuilt_model(sc))
    assert e.value.field == "plant"


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"j2": "elbow"}, r"hinges \['j1', 'j2', 'j3'\], in that order"),
        ({"extra": '<body name="free"><freejoint/><geom size="0.1"/></body>'}, "any other joint"),
        ({"l3": 0.35}, "the chain's kinematics"),
    ],
)
def test_a_model_that_does_not_fit_the_chain_is_refused(plain, tmp_path, kw, match):
    sc = _scenario(plain)
    other = tmp_path / "other.xml"
    other.write_text(_xml(**kw))
    with pytest.raises(avservo.ConfigError, match=match) as e:
        avservo.simulate(sc, plant=other)
    assert e.value.field == "plant"


def test_a_chain_edited_after_from_mjcf_is_refused_but_armature_and_friction_are_written(plain):
    sc = _scenario(plain)
    sc.robot.joints[1].friction = 0.7
    sc.robot.joints[0].armature = 0.3
    own = avservo.simulate(sc, check_stiffness=False)
    assert _gap(avservo.simulate(sc, plant="mujoco"), own) < 1e-9
    sc.robot.links[2].mass = 1.2
    with pytest.raises(avservo.ConfigError, match="was changed since") as e:
        avservo.simulate(sc, plant="mujoco")
    assert e.value.field == "robot"
    # the rebuilt model runs the edited chain
    assert _gap(avservo.simulate(sc, plant=mp.rebuilt_model(sc)), avservo.simulate(sc)) < 1e-9


def test_a_plant_of_another_form_is_refused():
    sc = avservo.scenario("ur5-triangle")
    for bad in ("bullet", 3, None, "/nonexistent/arm.xml"):
        with pytest.raises(avservo.ConfigError, match="mujoco.MjModel or an MJCF file path") as e:
            avservo.simulate(sc, plant=bad)
        assert e.value.field == "plant"


SYNTH = """<mujoco model="synth">
  <compiler angle="radian"/>
  <option gravity="0.3 -0.2 -9.80665" integrator="RK4"/>
  <worldbody>
    <body name="base" pos="0.1 0 0.2" euler="0 0 0.3">
      <inertial pos="0 0 0" mass="5" diaginertia="0.1 0.1 0.1"/>
      <body name="l1" pos="0 0 0.15" quat="0.9 0.1 0.3 -0.2">
        <joint name="j1" axis="0 0 1" armature="0.2" damping="0.4"/>
        <inertial pos="0.01 0.02 0.1" quat="0.8 0.2 -0.1 0.3" mass="3" diaginertia="0.03 0.025 0.012"/>
        <body name="l2" pos="0.02 0.1 0.2" euler="0.4 -0.2 0.1">
          <joint name="j2" axis="0.2 1 0.1" pos="0.03 -0.02 0.05" ref="0.35" armature="0.1"/>
          <inertial pos="0.1 0 0.02" mass="2" fullinertia="0.02 0.03 0.015 0.002 -0.001 0.003"/>
          <body name="l3" pos="0.3 0 0.01" euler="0.1 0.2 0.3">
            <joint name="j3a" axis="1 0 0" armature="0.05"/>
            <joint name="j3b" axis="0 0.6 0.8" pos="0 0.02 0.01" armature="0.05"/>
            <inertial pos="0 0 0.1" quat="0.7 0 0.7 0" mass="1.5" diaginertia="0.01 0.012 0.004"/>
            <site name="marker" pos="0.01 0.02 0.2"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>"""


def test_anchors_refs_and_two_hinges_in_one_body(tmp_path):
    """Joint anchors (``pos``), ``ref``, a fixed base body and two hinges in one body: the
    points are found on their bodies (measured 6e-13 px from avservo's plant over 0.01 s); a
    point on the massless link between the two hinges, which moves with no MuJoCo body, is
    refused naming it. (The window is 10 ms: this arm's designed loop diverges at 17 ms on
    either plant, docs/loop-design.md, "What is not met".)"""
    path = tmp_path / "synth.xml"
    path.write_text(SYNTH)
    arm = avservo.SerialChain.from_mjcf(path)
    sc = avservo.scenario_for(arm, ["marker", avservo.FeaturePoint("l2", (0.1, 0.0, 0.05))])
    sc.duration, sc.sampling = 0.01, avservo.Sampling()
    assert _gap(avservo.simulate(sc, plant="mujoco"), avservo.simulate(sc, check_stiffness=False)) < 1e-9
    sc = avservo.scenario_for(arm, [avservo.FeaturePoint("l3/j3a", (0.0, 0.1, 0.3))])
    sc.duration, sc.sampling = 0.02, avservo.Sampling()
    with pytest.raises(avservo.ConfigError, match="put it on link 'l3'") as e:
        avservo.simulate(sc, plant="mujoco")
    assert e.value.field == "points[0]"

"""Strict configuration: a misspelled field raises instead of being silently added, and numbers
are refused unless they are real (no bool, complex, str, Decimal, None, iterator, or an integer
too large for a float), always with avservo.ConfigError naming the field by the user's path."""

from __future__ import annotations

import copy
import dataclasses
import importlib
import inspect
import pickle
import pkgutil

import pytest

import avservo
from avservo._strict import is_strict

# ------------------------------------------------------------------------------------ fields


def _paper_objects():
    sc = avservo.paper_scenario()
    sc.sampling = avservo.Sampling(
        camera=avservo.CameraSensor(), encoders=avservo.Encoders(), actuators=avservo.Actuators()
    )
    return {
        "Scenario": sc,
        "Anthropomorphic3": sc.robot,
        "Camera": sc.camera,
        "Estimate": sc.estimate,
        "Gains": sc.gains,
        "Circle": sc.trajectory,
        "Sampling": sc.sampling,
        "CameraSensor": sc.sampling.camera,
        "Encoders": sc.sampling.encoders,
        "Actuators": sc.sampling.actuators,
        "IBVS": avservo.IBVS(),
        "ComputedTorque": avservo.ComputedTorque(),
        "Uniform": avservo.Uniform(-0.1, 0.1),
        "Normal": avservo.Normal(0.1),
        "Grid": avservo.Grid([1.0, 2.0]),
    }


def _chain_objects():
    sc = avservo.scenario("ur5-triangle")
    return {
        "ChainScenario": sc,
        "PinholeCamera": sc.camera,
        "FeaturePoint": sc.points[0],
        "ChainEstimate": sc.estimate,
        "ChainGains": sc.gains,
        "ChainBounds": sc.bounds,
        "Redundancy": sc.redundancy,
        "Joint": sc.robot.joints[0],
        "Link": sc.robot.links[0],
    }


OBJECTS = {**_paper_objects(), **_chain_objects()}

#: Dataclasses of the package that are not configuration (results and outputs) and so may
#: take any attribute. SerialChain is configuration but is not strict yet.
NOT_CONFIG = {"SimResult", "ChainResult", "ControlOutput", "Comparison", "ComparisonPreset", "BaseParameters"}
NOT_YET_STRICT = {"SerialChain"}


def _fresh(name):
    return copy.deepcopy(OBJECTS[name])


def _misspelled(field: str) -> str:
    return field + field[-1]  # "distance" -> "distancee"


def test_every_configuration_dataclass_is_strict():
    found = set()
    for info in pkgutil.iter_modules(avservo.__path__):
        if info.name in ("plot", "animate", "mujoco_plant", "mujoco_chain", "__main__"):
            continue  # optional dependencies; they define no configuration dataclasses
        mod = importlib.import_module(f"avservo.{info.name}")
        for name, cls in inspect.getmembers(mod, inspect.isclass):
            if cls.__module__ == mod.__name__ and dataclasses.is_dataclass(cls):
                found.add(name)
                if name not in NOT_CONFIG | NOT_YET_STRICT:
                    assert is_strict(cls), name
    assert set(OBJECTS) <= found
    assert found - NOT_CONFIG - NOT_YET_STRICT == set(OBJECTS)


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_misspelled_field_raises_with_suggestion(name):
    obj = _fresh(name)
    fields = [f.name for f in dataclasses.fields(obj)]
    for good in fields:
        bad = _misspelled(good)
        if bad in fields:
            continue
        with pytest.raises(AttributeError) as ei:
            setattr(obj, bad, 1.0)
        msg = str(ei.value)
        assert msg.startswith(f"{type(obj).__name__} has no field {bad!r}")
        assert f"did you mean {good!r}?" in msg
        assert msg.endswith("fields: " + ", ".join(fields))
        assert bad not in vars(obj)


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_valid_and_private_assignment_still_work(name):
    obj = _fresh(name)
    first = dataclasses.fields(obj)[0].name
    value = copy.deepcopy(getattr(obj, first))
    if type(obj).__dataclass_params__.frozen:
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(obj, first, value)
    else:
        setattr(obj, first, value)
        assert getattr(obj, first) is value
        obj._cache = 1  # private names stay free
        assert obj._cache == 1


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_copy_pickle_replace_keep_the_object_and_its_strictness(name):
    obj = _fresh(name)
    copies = [
        copy.deepcopy(obj),
        copy.copy(obj),
        pickle.loads(pickle.dumps(obj)),
        dataclasses.replace(obj),
    ]
    for c in copies:
        assert type(c) is type(obj) and repr(c) == repr(obj)
        with pytest.raises(AttributeError, match="has no field"):
            c.no_such_field = 1


def test_the_examples_of_the_issue():
    sc = avservo.paper_scenario()
    with pytest.raises(AttributeError, match=r"Camera has no field 'distnce' \(did you mean 'distance'\?\)"):
        sc.camera.distnce = 2.2
    with pytest.raises(AttributeError, match=r"Gains has no field 'Kp' \(did you mean 'kp'\?\)"):
        sc.gains.Kp = 0.3
    chain = avservo.scenario("ur5-triangle")
    with pytest.raises(AttributeError, match=r"ChainScenario has no field 'sampling'; fields: name, robot"):
        chain.sampling = avservo.Sampling()  # a ChainScenario has no sampled-data mode (yet)
    sc.camera.distance = 2.2
    sc.gains.kp = [0.3, 0.4]
    assert sc.camera.distance == 2.2 and sc.gains.kp == [0.3, 0.4]


def test_a_dataclass_subclass_may_add_fields():
    @dataclasses.dataclass
    class MyCamera(avservo.Camera):
        skew: float = 0.0

    cam = MyCamera()
    cam.skew = 0.1
    with pytest.raises(AttributeError, match="MyCamera has no field 'skwe'.*'skew'"):
        cam.skwe = 0.1


# ------------------------------------------------------------------------------ sweep paths


def _sweep_error(vary, base=None):
    base = base or avservo.paper_scenario()
    base.duration = 0.002
    with pytest.raises(avservo.ConfigError) as ei:
        avservo.sweep(base, vary, samples=1, progress=False)
    return ei.value


@pytest.mark.parametrize(
    "path, fragment",
    [
        ("camera.distnce", "did you mean 'distance'"),
        ("robot.link_length", "did you mean 'link_lengths'"),
        ("gains.Kp", "did you mean 'kp'"),
        ("duraton", "did you mean 'duration'"),
        ("camera.distance.real", "is a value"),
        ("gains.kp.imag", "is a value"),
        ("sampling.camera.noise_px", "sampling is None"),
        ("robot.base_parameters", "a field of Anthropomorphic3"),
    ],
)
def test_misspelled_or_impossible_sweep_path_is_a_config_error(path, fragment):
    e = _sweep_error({path: avservo.Uniform(-0.1, 0.1)})
    assert e.field == f"vary[{path!r}]"
    assert e.field in str(e) and fragment in str(e)


def test_sweep_path_through_sampling():
    base = avservo.paper_scenario()
    base.duration = 0.002
    base.sampling = avservo.Sampling(camera=avservo.CameraSensor(rate_hz=500, latency=0.0))
    table = avservo.sweep(
        base, {"sampling.camera.noise_px": avservo.Grid([0.0, 1.0])}, progress=False, as_frame=False
    )
    assert list(table["sampling.camera.noise_px"]) == [0.0, 1.0]
    e = _sweep_error({"sampling.camera.noise": avservo.Grid([0.0])}, base)
    assert "did you mean 'noise_px'" in str(e)

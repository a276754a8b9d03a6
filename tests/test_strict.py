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
        "RenderedCamera": avservo.RenderedCamera(),
        "Marker": avservo.Marker(),
        "IBVS": avservo.IBVS(),
        "ComputedTorque": avservo.ComputedTorque(),
        "Uniform": avservo.Uniform(-0.1, 0.1),
        "Normal": avservo.Normal(0.1),
        "Grid": avservo.Grid([1.0, 2.0]),
    }


def _chain_objects():
    sc = avservo.scenario("ur5-triangle")
    return {
        "Scenario": sc,
        "PinholeCamera": sc.camera,
        "FeaturePoint": sc.points[0],
        "ChainEstimate": sc.estimate,
        "ChainGains": sc.gains,
        "ChainBounds": sc.bounds,
        "Redundancy": sc.redundancy,
        "Joint": sc.robot.joints[0],
        "Link": sc.robot.links[0],
        "SerialChain": sc.robot,
    }


OBJECTS = {**_paper_objects(), **_chain_objects()}

#: Dataclasses of the package that are not configuration (results and outputs) and so may
#: take any attribute.
NOT_CONFIG = {
    "Range",  # avservo.ranges: the bounds of the validation, not a setting of a run
    "SimResult",
    "ControlOutput",
    "Comparison",
    "ComparisonPreset",
    "BaseParameters",
    "StiffnessReport",
    "LimitReport",
    "DetectionLog",
    "_View",
    "Modes",
    "LoopMode",
    "LoopTiming",
    "_Picture",
    "Prediction",
    "Excitation",
}
NOT_YET_STRICT: set[str] = set()


def _fresh(name):
    return copy.deepcopy(OBJECTS[name])


def _misspelled(field: str) -> str:
    return field + field[-1]  # "distance" -> "distancee"


def _modules(package):
    """The modules of ``package`` and its subpackages, except those that need optional
    dependencies (they define no configuration dataclasses)."""
    for info in pkgutil.iter_modules(package.__path__):
        if info.name in ("plot", "animate", "mujoco_plant", "mujoco_chain", "__main__"):
            continue
        mod = importlib.import_module(f"{package.__name__}.{info.name}")
        yield mod
        if info.ispkg:
            yield from _modules(mod)


def test_every_configuration_dataclass_is_strict():
    found = set()
    for info in pkgutil.walk_packages(avservo.__path__, "avservo."):
        parts = info.name.split(".")
        if parts[1] in ("plot", "cli", "__main__", "animate"):
            continue  # optional dependencies or the command line: no configuration dataclasses
        mod = importlib.import_module(info.name)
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
    with pytest.raises(
        AttributeError, match=r"Scenario has no field 'samplng' \(did you mean 'sampling'\?\)"
    ):
        chain.samplng = avservo.Sampling()
    chain.sampling = avservo.Sampling()  # the sampled-data mode of a chain scenario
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


# ----------------------------------------------------------------------------------- numbers


def _paper():
    # the realistic preset's gains: the paper's own are refused behind any camera sensor
    sc = avservo.scenario("paper_realistic")
    sc.duration = 0.002
    sc.sampling = avservo.Sampling(
        camera=avservo.CameraSensor(rate_hz=500.0, latency=0.0), actuators=avservo.Actuators(max_torque=1e4)
    )
    return sc


def _chain():
    sc = avservo.scenario("ur5-triangle")
    sc.duration = 0.002
    return sc


SCENARIOS = {"paper": _paper, "ur5-triangle": _chain}

#: (scenario, field path, size): the user's path is what the error must name; size None for a
#: scalar field, else the length of the vector or of the gain's diagonal.
FIELDS = [
    ("paper", "duration", None),
    ("paper", "camera.distance", None),
    ("paper", "sampling.camera.latency", None),
    ("paper", "q0", 3),
    ("paper", "robot.link_lengths", 3),
    ("paper", "sampling.actuators.max_torque", None),  # a number, or one per joint
    ("paper", "gains.kp", 2),
    ("paper", "gains.l_d", 10),
    ("ur5-triangle", "duration", None),
    ("ur5-triangle", "camera.alpha_x", None),
    ("ur5-triangle", "robot.links[2].mass", None),
    ("ur5-triangle", "q0", 6),
    ("ur5-triangle", "points[1].offset", 3),
    ("ur5-triangle", "robot.joints[0].axis", 3),
    ("ur5-triangle", "gains.kp", 6),
    ("ur5-triangle", "gains.k_s", 6),
]
IDS = [f"{w}:{p}" for w, p, _ in FIELDS]


def _parts(path):
    out = []
    for name in path.split("."):
        if name.endswith("]"):
            name, i = name[:-1].split("[")
            out += [name, int(i)]
        else:
            out.append(name)
    return out


def _get(obj, path):
    for p in _parts(path):
        obj = obj[p] if isinstance(p, int) else getattr(obj, p)
    return obj


def _set(obj, path, value):
    *head, last = _parts(path)
    for p in head:
        obj = obj[p] if isinstance(p, int) else getattr(obj, p)
    if isinstance(last, int):
        obj[last] = value
    else:
        setattr(obj, last, value)


def _good(sc, path, size):
    """A valid value of the field: a float for a scalar field, else a list of floats (a gain
    given as a number becomes its diagonal, so that refusals inside a list are tested too)."""
    import numpy as np

    v = np.asarray(_get(sc, path), dtype=float)
    if size is None:
        return float(v)
    return (np.full(size, float(v)) if v.ndim == 0 else v).tolist()


def _refused(kind_of_value, good):
    """A refused value of the given kind, shaped like the good one."""
    import decimal

    import numpy as np

    scalar = not isinstance(good, list)
    first = good if scalar else good[0]
    rest = [] if scalar else good[1:]

    def one(bad):
        return bad if scalar else [bad, *rest]

    return {
        "bool": lambda: True if scalar else [True] * len(good),
        "complex": lambda: one(complex(first)),
        "numpy complex": lambda: np.asarray(good, dtype=complex),  # zero imaginary part
        "str": lambda: str(first) if scalar else [str(x) for x in good],
        "Decimal": lambda: one(decimal.Decimal(str(first))),
        "None": lambda: one(None),
        "generator": lambda: (x for x in ([good] if scalar else good)),
        "iterator": lambda: iter([good] if scalar else good),
        "huge int": lambda: one(10**400),
        "object": lambda: one(object()),
    }[kind_of_value]()


REFUSED_KINDS = ["bool", "complex", "numpy complex", "str", "Decimal", "None", "generator", "iterator",
                 "huge int", "object"]  # fmt: skip


def _config_error(sc):
    with pytest.raises(avservo.ConfigError) as ei:
        avservo.simulate(sc)
    return ei.value


@pytest.mark.parametrize("kind", REFUSED_KINDS)
@pytest.mark.parametrize("which, path, size", FIELDS, ids=IDS)
def test_refused_number_kinds_name_the_field(which, path, size, kind):
    sc = SCENARIOS[which]()
    _set(sc, path, _refused(kind, _good(sc, path, size)))
    e = _config_error(sc)
    assert e.field == path
    assert str(e).startswith(f"invalid {path}: expected ")
    assert e.expected and e.expected in str(e)


@pytest.mark.parametrize("which, path, size", FIELDS, ids=IDS)
def test_numpy_and_python_reals_are_accepted(which, path, size):
    import numpy as np

    good = _good(SCENARIOS[which](), path, size)
    values = [np.asarray(good, dtype=np.float32), np.asarray(good)]
    if size is None:
        values += [np.float32(good), np.float64(good), np.longdouble(good)]
    else:
        values += [tuple(good), [np.float32(x) for x in good]]
    if all(float(x).is_integer() for x in np.atleast_1d(good)):
        values += [np.asarray(good, dtype=np.int64).tolist(), np.asarray(good, dtype=np.int32)]
    for v in values:
        sc = SCENARIOS[which]()
        _set(sc, path, v)
        avservo.simulate(sc)


def test_float32_where_a_scalar_or_a_vector_is_expected():
    import numpy as np

    sc = _paper()
    sc.sampling.actuators.max_torque = np.float32(5)
    sc.sampling.actuators.max_rate = np.float32(np.inf)
    sc.sampling.camera.velocity_cutoff_hz = np.float32(np.inf)
    sc.gains.k_s = np.float32(0)  # 0 switches the joint damping off, as the Python 0 does
    res = avservo.simulate(sc)
    assert np.abs(res.u).max() <= 5.0


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda: avservo.Grid("abc"), "Grid.values"),
        (lambda: avservo.Grid([1.0, 2j]), "Grid.values"),
        (lambda: avservo.Uniform(-1e308, 1e308), "Uniform"),
        (lambda: avservo.Uniform("0", 1), "Uniform.low"),
        (lambda: avservo.Normal(True), "Normal.std"),
        (lambda: avservo.simulate_many([_paper()], record_every=2**64), "record_every"),
        (lambda: avservo.simulate_many([_paper()], workers=2.0), "workers"),
        (lambda: avservo.simulate(_chain(), record_every=2**64), "record_every"),
        (lambda: avservo.sweep(_paper(), {"q0": avservo.Uniform(0, 1)}, samples=2.5), "samples"),
        (lambda: avservo.sweep(_paper(), {"q0": avservo.Uniform(0, 1)}, seed=-1), "seed"),
        (lambda: avservo.compare(_paper(), "paper"), "controllers"),
        (lambda: avservo.PinholeCamera().project("abc"), "points"),
        (lambda: avservo.ChainBounds.explicit("a", "b"), "min"),
        (lambda: avservo.Redundancy.rest_posture(x for x in range(6)), "q"),
    ],
)
def test_no_builtin_exception_for_a_bad_argument(call, field):
    with pytest.raises(avservo.ConfigError) as ei:
        call()
    assert ei.value.field == field and field in str(ei.value)


@pytest.mark.parametrize(
    "bounds, fragment",
    [
        ({"relatve": 0.3}, "did you mean 'relative'"),
        ({"min": [1.0]}, "both min and max"),
        ({1: 0.3}, "fields"),
    ],
)
def test_a_bounds_dict_is_checked_by_its_keys(bounds, fragment):
    sc = _chain()
    sc.bounds = bounds
    with pytest.raises(avservo.ConfigError, match=fragment) as ei:
        sc.to_core()
    assert ei.value.field == "bounds"
    sc.bounds = {"absolute": 0.1}  # 'relative' missing: its default, as ChainBounds(absolute=0.1)
    assert sc.to_core()["bounds"] == avservo.ChainBounds(absolute=0.1).to_core()


def test_chain_controller_and_callback_values():
    import numpy as np

    ctl = avservo.AdaptiveController(_chain())
    args = [np.zeros(6), np.zeros(6), np.zeros((3, 2)), np.zeros((3, 2))]
    est = ctl.estimates
    with pytest.raises(avservo.ConfigError) as ei:
        ctl.evaluate("abc", *args, est["theta_d"], est["theta_k"], est["theta_z"])
    assert ei.value.field == "t"
    with pytest.raises(avservo.ConfigError) as ei:
        ctl.evaluate(0.0, *args, est["theta_d"] + 0j, est["theta_k"], est["theta_z"])
    assert ei.value.field == "theta_d"
    sc = avservo.scenario("ur5")  # redundant: psi is called
    sc.duration = 0.002
    sc.redundancy = avservo.Redundancy.callback(lambda q: "abc")
    with pytest.raises(avservo.ConfigError) as ei:
        avservo.simulate(sc)
    assert ei.value.field == "redundancy.psi (its return value)"


def test_a_bad_value_in_a_batch_or_sweep_is_named_by_its_run():
    sc = _paper()
    sc.sampling = None
    sc.gains.image_prediction = "none"  # nothing to predict without the camera
    sc.gains.composite = 0.0  # nor frames to learn from
    bad = _paper()
    bad.sampling = None
    bad.gains.image_prediction = "none"
    bad.gains.composite = 0.0
    bad.q0 = (x for x in [0.3, -0.6, 0.6])
    with pytest.raises(avservo.ConfigError) as ei:
        avservo.simulate_many([sc, bad])
    assert ei.value.field == "scenarios[1].q0"
    sc.duration = "0.05"
    with pytest.raises(avservo.ConfigError) as ei:
        avservo.sweep(sc, {"camera.distance": avservo.Uniform(0, 0.1)}, samples=1, progress=False)
    assert ei.value.field == "duration"


@pytest.mark.parametrize(
    "make, path",
    [
        (_paper, "sampling"),
        (_paper, "trajectory"),
        (_chain, "trajectory"),
        (_chain, "estimate"),
    ],
)
def test_a_generator_in_any_field_is_a_config_error(make, path):
    sc = make()
    setattr(sc, path, (x for x in []))
    e = _config_error(sc)
    assert e.field == path and path in str(e)

"""The property campaign of every public setting (issue 31): each setting of the scenarios, the
sensors, the baselines and the entry points' arguments is set, one at a time, to type swaps,
NaN, +-inf, +-0, huge and tiny numbers, wrong shapes and scaled values, and each misspelt
name is tried; every outcome is asserted:

- a value that can never be right (a non-number where a number goes, NaN, a number outside
  its range of :mod:`avservo.ranges`, a wrong shape) is refused before anything runs, with an
  :class:`avservo.ConfigError` whose ``field`` is the setting's path (``scenarios[0].q0``,
  ``sampling.camera.latency``, ``controller.lam``), or a ``TypeError`` naming it;
- a value that may be right (0, -0, a scaled value, None where None is documented) is refused
  the same way, or runs to a result whose every array is finite and shaped (T rows, n joints,
  m points), or to a :class:`avservo.DivergenceError` with a cause and a finite ``partial``;
- a misspelt name raises ``AttributeError`` saying which field was meant;
- the public model helpers (``project``, ``image_velocity``, ``depth``) refuse non-finite
  points and points at or behind the optical centre, naming them.

Invalid values run with the stiffness check on, so that the validation is seen to come first.
The walk is deterministic and runs in well under a minute here; ``scripts/campaign.py`` runs it
with random extra values per setting (``--scale``) beside the hypothesis properties, each case
in a forked child with a memory cap and a time limit.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import random
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import outcomes as oc
import pytest

import avservo
from avservo import ConfigError, DivergenceError
from avservo._strict import field_names, is_strict

DURATION = 0.01


@dataclass
class Case:
    """One mutation: ``call()`` runs it; ``field`` is the path a refusal must name; ``invalid``:
    the value can never be right (then it must be refused); ``expect``: the result's shape
    check (or None)."""

    target: str
    field: str
    value: Any
    invalid: bool
    call: Callable[[], Any]
    check: Callable[[Any], str | None] | None = None
    kind: str = "config"  # "config", or "misspelt" (an AttributeError is the good outcome)
    #: The scenario whose settings another refused field may be (for a value that may be
    #: right but conflicts with another setting).
    scenario: Any = None

    def resolves(self, field: str | None) -> bool:
        """Whether ``field`` is a setting of the case's scenario, or an argument of the call."""
        if not isinstance(field, str) or not field:
            return False
        field = re.sub(r"^scenarios\[\d+\]\.", "", field)
        if (
            self.scenario is None
            or field in ("dt", "duration", "controller")
            or field.startswith("baseline.")
        ):
            return True
        try:
            oc.get_path(self.scenario, re.sub(r"\[\d+\]$", "", field))
        except (AttributeError, IndexError, TypeError, AssertionError):
            return False
        return True

    def __repr__(self) -> str:
        try:
            v = repr(self.value)
        except Exception:  # noqa: BLE001
            v = type(self.value).__name__
        return f"{self.target}: {self.field} = {v[:80]}"


# --- the values -------------------------------------------------------------------------------


class _Opaque:
    """An object of no type avservo knows."""

    def __repr__(self) -> str:
        return "<opaque>"


#: (value, can it be right): what every setting is set to, whatever its kind.
TYPE_SWAPS: list[tuple[Any, bool]] = [
    ("abc", False),
    (None, False),
    (True, False),
    (1 + 2j, False),
    (b"1", False),
    ({"a": 1}, False),
    ({1.0}, False),
    (_Opaque(), False),
    (lambda: 1.0, False),
]
#: Numbers outside every range of avservo.ranges, or not finite.
BAD_NUMBERS = [math.nan, 1e308, -1e308, 5e-324, -5e-324, 1e-300, 10**400]
INF = [math.inf, -math.inf]
#: Numbers that may be right for some settings.
MAYBE_NUMBERS = [0.0, -0.0]
FACTORS = [0.5, 2.0, -1.0]

#: The last name of the settings that take +inf (or -inf) as "no limit".
INF_OK = {"velocity_cutoff_hz", "max_torque", "max_rate", "feedforward_cutoff_hz", "lower", "upper"}
#: The last name of the settings whose range holds 0 and every number near it (a coordinate,
#: an angle, a speed, a delay, a fraction): a denormal number is as good as 0 there. Elsewhere
#: (a length, a mass, a rate, a gain) it is below the range and refused.
TINY_OK = {
    "latency",
    "latency_frames",
    "exposure",
    "image_noise",
    "area_gate",
    "inertia",
    "relative",
    "absolute",
    "q_rest",
    "q0",
    "qd0",
    "center",
    "omega",
    "phase",
    "origin_xyz",
    "com",
    "lower",
    "upper",
    "offset",
    "position",
    "u0",
    "v0",
    "height",
    "theta_d",
    "gravity_acceleration",
    "min",
    "max",
}
#: Settings a 0-d number can stand for a vector of (one for every joint) or a matrix (times I).
BROADCAST = {"max_torque", "max_rate", "kp", "kv", "l_d", "l_k", "l_z", "k_s", "kd", "lam", "fixed_depth"}


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _is_numeric(v: Any) -> bool:
    if _is_number(v):
        return True
    if isinstance(v, np.ndarray):
        return v.dtype.kind in "iuf" and v.size > 0
    if isinstance(v, (list, tuple)) and v:
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            return False
        return a.size > 0 and all(_is_number(x) for x in np.ravel(np.asarray(v, dtype=object)))
    return False


def values(
    nominal: Any, name: str, none_ok: bool, rng: random.Random | None, extra: int
) -> Iterator[tuple[Any, bool]]:
    """(value, invalid) for a setting whose current value is ``nominal`` and last name
    ``name``."""
    for v, ok in TYPE_SWAPS:
        if v is None and none_ok or isinstance(nominal, bool) and isinstance(v, bool):
            ok = True
        if isinstance(nominal, str) and isinstance(v, str):
            ok = True  # another string may be a valid choice (a name); it is refused otherwise
        yield v, not ok
    if not _is_numeric(nominal):
        if isinstance(nominal, bool):
            yield 1, True
            yield np.bool_(False), False
        elif isinstance(nominal, str):
            yield 5, True
        return
    a = np.asarray(nominal, dtype=float)
    full = (lambda x: np.full(a.shape, x).tolist()) if a.ndim else (lambda x: x)
    for x in BAD_NUMBERS:
        # a denormal coordinate, angle or delay is as good as 0; a denormal length is not
        tiny = x != 0 and abs(x) < 1e-200
        yield full(x), not (tiny and name in TINY_OK)
    for x in INF:
        yield full(x), name not in INF_OK
    for x in MAYBE_NUMBERS:
        yield full(x), False
    for f in FACTORS:
        yield (a * f).tolist() if a.ndim else float(a) * f, False
    # numpy kinds of the same value
    yield (np.float32(a) if a.ndim == 0 else a.astype(np.float32)), False
    yield np.array(a), False
    # shapes
    yield np.zeros((2, 2, 2)), True
    if a.ndim == 0:
        yield [float(a), float(a)], name not in BROADCAST
    else:
        yield [1.0] * (a.size + 1), True
        yield [], True
        if name not in BROADCAST:
            yield float(a.reshape(-1)[0]), True
        # one bad entry in an otherwise good vector
        for bad in (math.nan, "x", None, 1e308):
            flat: list[Any] = a.reshape(-1).tolist()
            flat[-1] = bad
            yield np.array(flat, dtype=object).reshape(a.shape).tolist(), True
    for _ in range(extra):  # the script's random extra values
        assert rng is not None
        e = rng.uniform(-330, 330)
        x = rng.choice([-1, 1]) * 10.0**e if abs(e) < 308 else rng.choice([math.inf, 0.0, 5e-324])
        # beyond every range (1e15), or below every positive one (1e-30): never right
        if math.isinf(x):
            never = name not in INF_OK
        else:
            never = abs(x) > 1e15 or 0 < abs(x) < 1e-30 and name not in TINY_OK
        yield full(x), never


# --- the settings -----------------------------------------------------------------------------


def _none_ok(parent: Any, name: str) -> bool:
    """The field's default is None, or its annotation admits None."""
    for f in dataclasses.fields(type(parent)):
        if f.name == name:
            return f.default is None or "None" in str(f.type)
    return False


def leaves(obj: Any, prefix: str = "", depth: int = 0) -> Iterator[tuple[str, Any, str]]:
    """(path, parent, name) of every field of a configuration object, through nested ones and
    the first and last items of their lists."""
    if depth > 6:
        return
    for name in field_names(type(obj)):
        v = getattr(obj, name)
        path = f"{prefix}{name}"
        yield path, obj, name
        if is_strict(v):
            yield from leaves(v, path + ".", depth + 1)
        elif isinstance(v, (list, tuple)) and v and all(is_strict(x) for x in v):
            for i in sorted({0, len(v) - 1}):
                yield from leaves(v[i], f"{path}[{i}].", depth + 1)


# --- the base scenarios -------------------------------------------------------------------------


def _sampled(sc: Any, latency_frames: Any = None) -> Any:
    sc.sampling = avservo.Sampling(
        control_rate_hz=1000.0,
        substeps=2,
        camera=avservo.CameraSensor(rate_hz=250.0, latency=0.004, latency_frames=latency_frames),
        encoders=avservo.Encoders(),
        actuators=avservo.Actuators(max_torque=500.0),
    )
    return sc


def _paper() -> Any:
    sc = avservo.paper_scenario()
    sc.duration = DURATION
    return sc


def _chain(name: str) -> Any:
    sc = avservo.scenario(name)
    sc.duration = DURATION
    return sc


_BASES: dict[str, Callable[[], Any]] = {
    "paper": _paper,
    # latency_frames given: latency is the setting the mode does not read
    "paper sampled": lambda: _sampled(_paper(), latency_frames=1),
    "paper-chain": lambda: _chain("paper-chain"),
    "ur5 sampled": lambda: _sampled(_chain("ur5")),
}
_CACHE: dict[str, Any] = {}


def base(name: str) -> Any:
    """A fresh copy of a base scenario."""
    return proto(name).copy()


def proto(name: str) -> Any:
    """The base scenario itself (never run: the entry points copy what they are given)."""
    if name not in _CACHE:
        _CACHE[name] = _BASES[name]()
    return _CACHE[name]


def with_value(obj: Any, path: str, value: Any, call: Callable[[Any], Any]) -> Any:
    """``call(obj)`` with the setting at ``path`` set to ``value``, restored afterwards."""
    parts = path.split(".")
    parent = oc.get_path(obj, ".".join(parts[:-1])) if len(parts) > 1 else obj
    old = getattr(parent, parts[-1])
    setattr(parent, parts[-1], value)
    try:
        return call(obj)
    finally:
        object.__setattr__(parent, parts[-1], old)


def shaped(sc: Any) -> Callable[[Any], str | None]:
    """The check of a run's result: finite arrays, T rows, n joints, m points."""
    n, m = sc.dof, sc.n_points

    def check(res: Any) -> str | None:
        if not isinstance(res, avservo.SimResult):
            return f"not a SimResult: {type(res).__name__}"
        t = len(res.t)
        if t < 1 or res.q.shape != (t, n) or res.x.shape != (t, m, 2) or res.u.shape != (t, n):
            return f"shapes t {t}, q {res.q.shape}, x {res.x.shape}, u {res.u.shape} (n {n}, m {m})"
        return oc.nonfinite(res)

    return check


# --- the cases ----------------------------------------------------------------------------------


def _scenario_cases(name: str, rng: random.Random | None, extra: int) -> Iterator[Case]:
    for path, parent, fname in leaves(proto(name)):
        nominal = getattr(parent, fname)
        for value, invalid in values(nominal, fname, _none_ok(parent, fname), rng, extra):

            def call(path: str = path, value: Any = value, invalid: bool = invalid) -> Any:
                run = lambda sc: avservo.simulate(sc, check_stiffness=invalid)  # noqa: E731
                return with_value(proto(name), path, value, run)

            yield Case(name, path, value, invalid, call, shaped(proto(name)), scenario=proto(name))
        # a misspelt name, on the object that holds it
        wrong = fname + fname[-1]

        def misspelt(path: str = path, wrong: str = wrong) -> Any:
            sc = base(name)
            parent_path = path.rsplit(".", 1)[0] if "." in path else ""
            obj = oc.get_path(sc, parent_path) if parent_path else sc
            setattr(obj, wrong, 1.0)

        yield Case(name, path, wrong, True, misspelt, kind="misspelt")


def _controller_cases(rng: random.Random | None, extra: int) -> Iterator[Case]:
    """Every setting of the baseline objects, on the paper's sampled scenario and on a chain's."""
    for scname in ("paper sampled", "ur5 sampled"):
        proto = base(scname)
        for make in (
            avservo.IBVS,
            lambda: avservo.IBVS(inner="pd_gravity", kd=300.0),
            avservo.ComputedTorque,
        ):
            ctl = make()
            for path, parent, fname in leaves(ctl):
                nominal = getattr(parent, fname)
                for value, invalid in values(nominal, fname, _none_ok(parent, fname), rng, extra):
                    if fname == "name" and isinstance(value, str):
                        invalid = False

                    def call(
                        make: Any = make, path: str = path, value: Any = value, scname: str = scname
                    ) -> Any:
                        c = make()
                        oc.set_path(c, path, value)
                        return avservo.simulate(base(scname), controller=c)

                    yield Case(
                        f"{type(ctl).__name__} on {scname}",
                        f"baseline.{path}",
                        value,
                        invalid,
                        call,
                        shaped(proto),
                    )


def _rendered_cases(rng: random.Random | None, extra: int) -> Iterator[Case]:
    """A rendered camera's settings: validated without rendering (``Scenario.validate``)."""
    proto = avservo.RenderedCamera()
    for path, parent, fname in leaves(proto):
        nominal = getattr(parent, fname)
        for value, invalid in values(nominal, fname, _none_ok(parent, fname), rng, extra):
            if fname == "colors" and value is not None:
                invalid = True  # the default palette is None; anything else here is no colour list

            def call(path: str = path, value: Any = value) -> Any:
                cam = avservo.RenderedCamera()
                oc.set_path(cam, path, value)
                sc = _paper()
                sc.sampling = avservo.Sampling(control_rate_hz=1000.0, substeps=2, camera=cam)
                sc.validate()

            yield Case("RenderedCamera", f"sampling.camera.{path}", value, invalid, call)


#: (argument, value, invalid) of the entry points' own arguments.
_ARGUMENTS = [
    ("workers", 0, True),
    ("workers", 1.0, True),
    ("workers", "2", True),
    ("workers", 2**64, True),
    ("record_every", 0, True),
    ("record_every", 2**53, False),
    ("record_every", 2**63, True),
    ("record_every", 2**64, True),
    ("record_every", 1.0, True),
    ("summary", "no", True),
    ("summary", 1, True),
    ("summary", None, True),
    ("tail_from", math.nan, True),
    ("tail_from", "1", True),
    ("chunk_size", 0, True),
    ("chunk_size", 2.5, True),
    ("progress", "yes", True),
    ("client", 5, True),
]


def _argument_cases() -> Iterator[Case]:
    for arg, value, invalid in _ARGUMENTS:

        def call(arg: str = arg, value: Any = value) -> Any:
            out = avservo.simulate_many([base("paper"), base("paper-chain")], **{arg: value})
            return out if isinstance(out, dict) else None

        yield Case("simulate_many", arg, value, invalid, call)
    for arg, value in [
        ("samples", 0),
        ("samples", 2**64),
        ("samples", 2.5),
        ("seed", -1),
        ("seed", "s"),
        ("converged_px", math.nan),
        ("tail_from", math.inf),
        ("workers", 0),
        ("as_frame", "no"),
        ("progress", 3),
        ("chunk_size", -1),
    ]:

        def sweep(arg: str = arg, value: Any = value) -> Any:
            kw = {"samples": 2, "seed": 0, "as_frame": False, arg: value}
            return avservo.sweep(base("paper"), {"camera.distance": avservo.Uniform(-0.1, 0.1)}, **kw)

        yield Case("sweep", arg, value, True, sweep)
    for arg, value in [
        ("settle_px", 0.0),
        ("settle_px", "1"),
        ("controllers", "paper"),
        ("controllers", []),
        ("controllers", ["paper", "nope"]),
        ("plant", "gazebo"),
    ]:

        def compare(arg: str = arg, value: Any = value) -> Any:
            return avservo.compare(base("paper sampled"), **{arg: value}).rows

        field = "controllers[1]" if value == ["paper", "nope"] else arg
        yield Case("compare", field, value, True, compare)
    for arg, value in [
        ("controller", "pid"),
        ("controller", 5),
        ("plant", "gazebo"),
        ("check_stiffness", "yes"),
        ("scenario", "paper"),
    ]:

        def sim(arg: str = arg, value: Any = value) -> Any:
            kw = {"scenario": base("paper sampled"), arg: value}
            return avservo.simulate(**kw)

        yield Case("simulate", arg, value, True, sim)


def _helper_cases() -> Iterator[Case]:
    """The camera models' helpers: non-finite points and points at or behind the optical centre."""
    pin = avservo.PinholeCamera()
    cam = avservo.Camera(distance=0.5)
    bad_points = [
        [math.nan, 0.1, 0.1],
        [0.0, 0.0, 0.0],
        [0.0, 0.1, -1.0],
        [math.inf, 0.0, 1.0],
        [0.1, 0.0, 1e-320],
    ]
    for p in bad_points:
        yield Case("PinholeCamera.project", "points", p, True, lambda p=p: pin.project(p))
        yield Case("PinholeCamera.project", "points[1]", p, True, lambda p=p: pin.project([[0, 0, 1], p]))
    for p in ([math.nan, 0.1, 0.5], [0.5, 0.0, 0.5], [1.0, 0.0, 0.5], [0.5 - 1e-320, 0.0, 0.5]):
        yield Case("Camera.project", "r", p, True, lambda p=p: cam.project(p))
        yield Case("Camera.image_velocity", "r", p, True, lambda p=p: cam.image_velocity(p, [0.0, 0.1, 0.0]))
    yield Case(
        "Camera.image_velocity",
        "rdot",
        [math.nan, 0, 0],
        True,
        lambda: cam.image_velocity([0, 0.1, 0.5], [math.nan, 0, 0]),
    )
    yield Case("Camera.depth", "r", [math.inf, 0, 0], True, lambda: cam.depth([math.inf, 0, 0]))
    # good points give finite numbers
    yield Case(
        "PinholeCamera.project", "points", [0.1, 0.1, 1.0], False, lambda: {"x": pin.project([0.1, 0.1, 1.0])}
    )
    yield Case("Camera.project", "r", [0.0, 0.1, 0.5], False, lambda: {"x": cam.project([0.0, 0.1, 0.5])})


def cases(rng: random.Random | None = None, extra: int = 0) -> list[Case]:
    """Every case of the walk; ``extra`` random values more per setting, drawn from ``rng``."""
    out: list[Case] = []
    for name in _BASES:
        out += _scenario_cases(name, rng, extra)
    out += _controller_cases(rng, extra)
    out += _rendered_cases(rng, extra)
    out += _argument_cases()
    out += _helper_cases()
    return out


# --- the outcome ------------------------------------------------------------------------------


#: Settings checked against each other: a wrong shape of one may be reported on the other.
RELATED = {"bounds.min": "bounds.max", "bounds.max": "bounds.min"}


def _names(e: BaseException, field: str) -> bool:
    """Whether an error names the setting ``field`` (its path, a path inside it, or after the
    index of a batch's scenario)."""
    got = getattr(e, "field", None)
    if not isinstance(got, str):
        return False
    got = re.sub(r"^scenarios\[\d+\]\.", "", got)
    fields = [field] + [field.replace(k, v) for k, v in RELATED.items() if field.endswith(k)]
    return any(got == f or got.startswith((f + ".", f + "[")) for f in fields)


def classify(case: Case) -> tuple[str, str]:
    """(class, detail) of running a case."""
    try:
        out = case.call()
    except AttributeError as e:
        if case.kind == "misspelt" and "did you mean" in str(e) and case.value in str(e):
            return oc.GOOD, "AttributeError"
        return oc.WRONG_TYPE, f"AttributeError: {e}"[:300]
    except ConfigError as e:
        if case.kind == "misspelt":
            return oc.WRONG_TYPE, f"ConfigError for a misspelt name: {e}"[:300]
        # a value that can never be right is named; one that may be right may instead conflict
        # with another setting, which is then named
        if not (_names(e, case.field) or not case.invalid and case.resolves(e.field)):
            return oc.UNCLEAR, f"field {e.field!r}: {e}"[:300]
        if not str(e) or (e.expected and e.expected not in str(e)):
            return oc.UNCLEAR, f"a message without the expected form: {e}"[:300]
        return oc.GOOD, f"ConfigError {e.field}"
    except TypeError as e:
        if case.field in str(e):
            return oc.GOOD, "TypeError naming the field"
        return oc.WRONG_TYPE, f"TypeError: {e}"[:300]
    except DivergenceError as e:
        if case.invalid:
            return oc.ACCEPTED, f"ran, diverged: {e.cause}"[:300]
        return oc.diverged(e)
    except (MemoryError, KeyboardInterrupt) as e:
        return oc.GOOD, type(e).__name__
    except BaseException as e:  # noqa: BLE001 - the point is to see every other kind
        return oc.unexpected(e)
    if case.kind == "misspelt":
        return oc.ACCEPTED, "a misspelt name was accepted"
    if case.invalid:
        return oc.ACCEPTED, "ran"
    if out is not None:
        bad = case.check(out) if case.check is not None else oc.nonfinite(out)
        if bad:
            return oc.LEAK, bad
    return oc.GOOD, "ran"


# --- the tests ----------------------------------------------------------------------------------

ALL = cases()


def test_the_walk_covers_every_setting_kind():
    """Every kind of setting is walked: numbers, vectors, matrices, strings, booleans, objects,
    lists of objects, the baselines, the rendered camera, the arguments and the helpers."""
    fields = {c.field for c in ALL}
    for f in (
        "robot.link_lengths",
        "robot.masses",
        "robot.armature",
        "qd0",
        "trajectory.omega",
        "sampling.camera.latency",
        "sampling.camera.latency_frames",
        "sampling.encoders",
        "sampling.control_rate_hz",
        "robot.joints[0].origin_rotation",
        "robot.links[5].inertia",
        "redundancy.q_rest",
        "points[0].link",
        "baseline.name",
        "baseline.lam",
        "sampling.camera.window",
        "sampling.camera.marker.radius",
        "summary",
        "record_every",
    ):
        assert f in fields, f
    assert 2000 < len(ALL) < 20000, len(ALL)


@pytest.mark.parametrize("target", sorted({c.target for c in ALL}))
def test_every_setting_is_validated_first_and_named(target):
    bad = []
    for case in (c for c in ALL if c.target == target):
        kind, detail = classify(case)
        if kind != oc.GOOD:
            bad.append(f"{case!r}: {kind}: {detail}")
    assert not bad, f"{len(bad)} cases:\n" + "\n".join(bad[:40])


def test_classify_sees_each_outcome():
    def raise_(e: BaseException) -> Callable[[], Any]:
        def f() -> Any:
            raise e

        return f

    good = ConfigError("invalid q0: expected x, got y", "q0", "x")
    assert classify(Case("t", "q0", 1, True, raise_(good)))[0] == oc.GOOD
    assert classify(Case("t", "qd0", 1, True, raise_(good)))[0] == oc.UNCLEAR
    assert classify(Case("t", "q0", 1, True, raise_(ZeroDivisionError())))[0] == oc.WRONG_TYPE
    assert classify(Case("t", "q0", 1, True, lambda: None))[0] == oc.ACCEPTED
    assert classify(Case("t", "q0", 1, False, lambda: {"a": np.array([np.nan])}))[0] == oc.LEAK
    assert classify(Case("t", "q0", "q0x", True, lambda: None, kind="misspelt"))[0] == oc.ACCEPTED
    div = DivergenceError("d", 0.0, "cause")
    assert classify(Case("t", "q0", 1, True, raise_(div)))[0] == oc.ACCEPTED
    assert classify(Case("t", "q0", 1, False, raise_(div)))[0] == oc.GOOD


def test_a_shaped_result_is_checked():
    sc = base("paper")
    res = avservo.simulate(sc, check_stiffness=False)
    assert shaped(sc)(res) is None
    bad = copy.copy(res)
    bad.q = bad.q[:, :2]
    assert "shapes" in (shaped(sc)(bad) or "")

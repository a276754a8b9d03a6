"""Property-based checks of the whole public API (issue 15): whatever a user passes,

- only ConfigError, DivergenceError, MemoryError or KeyboardInterrupt leaves the API;
- a successful result holds only finite numbers, and so does a DivergenceError's ``partial``;
- no Rust panic (``pyo3_runtime.PanicException``) reaches Python;
- every ConfigError's ``field`` names a field that exists on the scenario (or an argument of
  the call), resolved as a path like ``robot.links[2].mass``;
- a value that can never be a number (str, None, bool, complex, NaN, an int beyond a float)
  is refused, not run.

Strategies mutate one field of a scenario (the paper's, the ``paper-chain`` and ``ur5``
chains), URDF text, the standalone controllers' inputs and sweep specs. Runs are short
(0.05 s). Bounded (``derandomize=True``) so CI is deterministic and the file runs in under two
minutes; ``scripts/campaign.py`` runs the same properties at a larger scale, each case in a
forked child with a memory cap and a time limit.
"""

from __future__ import annotations

import copy
import decimal
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from outcomes import (  # noqa: E402
    ACCEPTED,
    GOOD,
    LEAK,
    UNCLEAR,
    WRONG_TYPE,
    diverged,
    get_path,
    nonfinite,
    set_path,
    unexpected,
)

import avservo  # noqa: E402
from avservo import ConfigError, DivergenceError  # noqa: E402
from avservo._strict import field_names, is_strict  # noqa: E402

DATA = Path(__file__).parent / "data"
DURATION = 0.05

#: The bound of this file; scripts/campaign.py raises it.
EXAMPLES = 100


def bounded(n: int = EXAMPLES):
    return settings(
        max_examples=n,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )


# --- what came out ---------------------------------------------------------------------------

#: Names a ConfigError may give besides a scenario's fields: the arguments of the calls.
ARGUMENTS = {
    "record_every",
    "workers",
    "samples",
    "seed",
    "vary",
    "scenarios",
    "tail_from",
    "converged_px",
    "chunk_size",
    "client",
    "controller",
    "check_stiffness",
    "memory_limit",
    "base",
    "scenario",
    "t",
    "q",
    "qd",
    "x",
    "xdot",
    "dt",
    "theta_d",
    "theta_k",
    "theta_z",
    "source",
    "tip_link",
    "root_link",
    "gravity",
    "locked",
    "armature",
    "Uniform",
    "Uniform.low",
    "Uniform.high",
    "Uniform.mode",
    "Normal",
    "Normal.std",
    "Normal.mean",
    "Normal.mode",
    "Grid",
    "Grid.values",
    "Grid.mode",
    "summary",
    "progress",
    "as_frame",
    "plant",
    "controllers",
    "settle_px",
    "r",
    "rdot",
    "points",
    "mjcf",
    "baseline",
}

_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[[^\]]+\])*)$")


def resolves(sc: Any, field: str | None) -> bool:
    """Whether ``field`` is a path to a field of ``sc`` (``robot.links[2].mass``,
    ``sampling.camera.rate_hz``, ``gains.kp``), possibly after ``scenarios[i].``, or an
    argument of the call."""
    if not isinstance(field, str) or not field:
        return False
    if sc == "urdf":  # a location in the document: "urdf link 'forearm_link' <inertia> ixx"
        return field == "urdf" or field.startswith("urdf ") or field in ARGUMENTS
    field = re.sub(r"^scenarios\[\d+\]\.", "", field)
    head = re.split(r"[.\[]", field, maxsplit=1)[0]
    if field in ARGUMENTS or (head in ARGUMENTS and sc is None):
        return True
    if head == "vary" and field.startswith("vary["):
        return True
    obj = sc
    for part in field.split("."):
        m = _PART.match(part)
        if m is None or obj is None:
            return False
        name, idx = m.group(1), m.group(2)
        if is_strict(obj):
            if name not in field_names(type(obj)):
                return False
            obj = getattr(obj, name)
        elif isinstance(obj, dict):
            if name not in obj:
                return False
            obj = obj[name]
        else:
            return False
        for i in re.findall(r"\[([^\]]+)\]", idx):
            if not i.isdigit():
                return False
            try:
                obj = obj[int(i)]
            except (IndexError, TypeError, KeyError):
                # an index into a vector or matrix the user set to the wrong shape
                return isinstance(obj, (list, tuple, np.ndarray)) or np.ndim(obj) == 0
    return True


def classify(call, sc: Any, invalid: bool) -> tuple[str, str]:
    """Runs ``call()`` and says what came out: (class, detail). ``sc`` resolves ConfigError
    fields; ``invalid`` says the input can never be right (then success is a bad value
    accepted)."""
    try:
        out = call()
    except ConfigError as e:
        if not resolves(sc, e.field):
            return UNCLEAR, f"field {e.field!r}: {e}"
        if not str(e):
            return UNCLEAR, "empty message"
        return GOOD, f"ConfigError {e.field}"
    except DivergenceError as e:
        return diverged(e)
    except (MemoryError, KeyboardInterrupt):
        return GOOD, "MemoryError"
    except BaseException as e:  # noqa: BLE001 - the point is to see every other kind
        return unexpected(e)
    if out is not None:
        bad = nonfinite(out)
        if bad:
            return LEAK, bad
    if invalid:
        return ACCEPTED, "ran"
    return GOOD, "ran"


# --- values ----------------------------------------------------------------------------------

FACTORS = [0.0, -1.0, 1e-300, 1e300, 1.7e308, 0.5, 2.0, 10.0, -1e-9]


def _bad_value():
    """Values that are never a number: (value, invalid=True)."""
    return st.sampled_from(
        ["abc", "1.0", None, True, False, 1 + 2j, decimal.Decimal("1.5"), math.nan, 10**400, [math.nan], b"1"]
    ).map(lambda v: (v, True))


def values_for(nominal: Any):
    """A strategy of (value, invalid) for a field whose nominal value is ``nominal``."""
    arr = np.asarray(nominal, dtype=float)
    scaled = st.sampled_from(FACTORS).map(
        lambda f: ((arr * f).tolist() if arr.ndim else float(arr) * f, False)
    )
    special = st.sampled_from([math.inf, -math.inf, 0.0, -0.0, 5e-324]).map(
        lambda v: ((np.full(arr.shape, v).tolist() if arr.ndim else v), False)
    )
    numpy_kinds = st.sampled_from(["f32", "i64", "arr"]).map(
        lambda k: (
            (
                np.float32(arr).astype(np.float32)
                if k == "f32"
                else (np.int64(1) if arr.ndim == 0 else np.ones(arr.shape, dtype=np.int64))
                if k == "i64"
                else np.array(arr)
            ),
            False,
        )
    )
    shapes = st.sampled_from([[], [1.0], [1.0] * 7, [[1.0, 2.0]], np.zeros((2, 2, 2))]).map(
        lambda v: (v, False)
    )
    in_array = (
        st.tuples(st.integers(0, max(0, arr.size - 1)), st.sampled_from([math.nan, "x", None, 1j])).map(
            lambda t: (_replace(arr, *t), True)
        )
        if arr.ndim and arr.size
        else st.nothing()
    )
    return st.one_of(scaled, special, numpy_kinds, _bad_value(), shapes, in_array)


def _replace(arr: np.ndarray, i: int, v: Any) -> list[Any]:
    flat: list[Any] = arr.reshape(-1).tolist()
    flat[i] = v
    return np.array(flat, dtype=object).reshape(arr.shape).tolist()


def numeric_leaves(obj: Any, prefix: str = "", depth: int = 0) -> list[str]:
    """The paths of a scenario's numeric fields (numbers, vectors, matrices), through nested
    configuration objects and the first elements of their lists."""
    out: list[str] = []
    if depth > 5:
        return out
    for name in field_names(type(obj)):
        v = getattr(obj, name)
        path = f"{prefix}{name}"
        if is_strict(v):
            out += numeric_leaves(v, path + ".", depth + 1)
        elif isinstance(v, (list, tuple)) and v and is_strict(v[0]):
            for i in sorted({0, len(v) - 1}):
                out += numeric_leaves(v[i], f"{path}[{i}].", depth + 1)
        elif isinstance(v, bool) or isinstance(v, str) or v is None or isinstance(v, dict):
            continue
        elif isinstance(v, (int, float, np.ndarray)) or (
            isinstance(v, (list, tuple)) and all(isinstance(x, (int, float)) for x in np.ravel(v))
        ):
            out.append(path)
    return out


# --- scenarios -------------------------------------------------------------------------------

KINDS = ["paper", "paper-chain", "ur5"]
_BASE: dict[str, Any] = {}


def base(kind: str, sampled: bool = False) -> Any:
    key = f"{kind}/{sampled}"
    if key not in _BASE:
        sc = avservo.paper_scenario() if kind == "paper" else avservo.scenario(kind)
        sc.duration = DURATION
        if sampled:
            sc.sampling = avservo.Sampling(
                control_rate_hz=1000.0,
                substeps=2,
                camera=avservo.CameraSensor(rate_hz=250.0, latency=0.004),
                encoders=avservo.Encoders(),
                actuators=avservo.Actuators(max_torque=200.0),
            )
        _BASE[key] = sc
    return _BASE[key].copy()


def _paths(kind: str, sampled: bool) -> list[str]:
    skip = {"duration", "dt"}  # their own strategy below (a valid tiny dt would run for minutes)
    return [p for p in numeric_leaves(base(kind, sampled)) if p not in skip]


PATHS = {(k, s): _paths(k, s) for k in KINDS for s in (False, True)}

#: (value, invalid) for duration and dt: short or refused, never a minutes-long valid run.
TIME_VALUES = st.one_of(
    st.sampled_from([0.0, -1.0, 1e-300, 1e300, math.inf, 0.01, 0.02, 1e12]).map(lambda v: (v, False)),
    _bad_value(),
)
#: Sampling fields whose valid values could make a run long: bounded too.
LONG = {"sampling.substeps", "sampling.control_rate_hz", "sampling.camera.rate_hz"}
RATE_VALUES = st.one_of(
    st.sampled_from([0.0, -1.0, 1e-300, 1e300, math.inf, 1e12, 100.0, 500.0, 5e-324, 3]).map(
        lambda v: (v, False)
    ),
    _bad_value(),
)


@st.composite
def mutation(draw, kind: str, sampled: bool = False):
    sc = base(kind, sampled)
    path = draw(st.sampled_from(["duration", "dt", *PATHS[(kind, sampled)]]))
    if path in ("duration", "dt"):
        value, invalid = draw(TIME_VALUES)
    elif path in LONG:
        value, invalid = draw(RATE_VALUES)
    else:
        value, invalid = draw(values_for(get_path(sc, path)))
    if value is None and _none_allowed(sc, path):
        invalid = False  # None is documented there (e.g. a chain's q0, qd0, bounds.relative)
    return sc, path, value, invalid


def _none_allowed(sc: Any, path: str) -> bool:
    """The field's default is None, or its annotation admits None (``float | None``)."""
    import dataclasses

    parts = path.split(".")
    parent = get_path(sc, ".".join(parts[:-1])) if len(parts) > 1 else sc
    name = re.sub(r"\[\d+\]$", "", parts[-1])
    for f in dataclasses.fields(type(parent)):
        if f.name == name:
            return f.default is None or "None" in str(f.type)
    return False


def mutate_and_run(sc: Any, path: str, value: Any, invalid: bool) -> tuple[str, str]:
    def call():
        set_path(sc, path, copy.deepcopy(value))
        return avservo.simulate(sc, check_stiffness=False)

    return classify(call, sc, invalid)


def expect_good(outcome: tuple[str, str], what: str) -> None:
    kind, detail = outcome
    assert kind == GOOD, f"{what}: {kind}: {detail}"


@pytest.mark.parametrize("kind", KINDS)
@bounded()
@given(data=st.data())
def test_scenario_fields(kind, data):
    sc, path, value, invalid = data.draw(mutation(kind))
    expect_good(mutate_and_run(sc, path, value, invalid), f"{kind}: {path} = {value!r}")


@pytest.mark.parametrize("kind", ["paper", "ur5"])
@bounded(150)
@given(data=st.data())
def test_sampled_scenario_fields(kind, data):
    sc, path, value, invalid = data.draw(mutation(kind, sampled=True))
    expect_good(mutate_and_run(sc, path, value, invalid), f"{kind} sampled: {path} = {value!r}")


@bounded(20)
@given(data=st.data())
def test_batch_of_mutated_scenarios(data):
    """The same mutations in a batch: the error names ``scenarios[i]`` and the field."""
    muts = [data.draw(mutation(k)) for k in ("paper", "paper-chain")]

    def call():
        scs = []
        for sc, path, value, _ in muts:
            set_path(sc, path, copy.deepcopy(value))
            scs.append(sc)
        out = avservo.simulate_many(scs, workers=1)
        for item in out:
            if isinstance(item, DivergenceError):
                bad = item.partial is not None and nonfinite(item.partial)
                assert not bad, bad
            else:
                assert nonfinite(item) is None, nonfinite(item)
        return None

    kind, detail = classify(call, None, any(m[3] for m in muts))
    if kind == UNCLEAR:  # resolve against the scenario the error names
        m = re.search(r"field '(scenarios\[(\d+)\]\.[^']*)'", detail)
        if m:
            kind = GOOD if resolves(muts[int(m.group(2))][0], m.group(1)) else UNCLEAR
    if kind == ACCEPTED:  # a batch of an invalid value may have failed that run only
        kind = GOOD if not all(m[3] for m in muts) else kind
    assert kind == GOOD, f"{kind}: {detail}"


# --- URDF ------------------------------------------------------------------------------------

URDFS = {p.name: p.read_text() for p in sorted(DATA.glob("*.urdf"))}
_NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


@st.composite
def urdf_mutation(draw):
    name = draw(st.sampled_from(sorted(URDFS)))
    text = URDFS[name]
    numbers = [m.span() for m in _NUMBER.finditer(text)]
    how = draw(st.sampled_from(["number", "number", "number", "truncate", "delete-tag", "bom"]))
    if how == "number":
        k = draw(st.integers(0, len(numbers) - 1))
        new = draw(st.sampled_from(["nan", "inf", "-1e308", "1e309", "0", "-5", "abc", "", "1e-320", "1 2"]))
        a, b = numbers[k]
        text = text[:a] + new + text[b:]
    elif how == "truncate":
        text = text[: draw(st.integers(0, len(text) - 1))]
    elif how == "delete-tag":
        tags = [m.span() for m in re.finditer(r"<(inertia|mass|origin|axis|limit|inertial)\b[^>]*/>", text)]
        a, b = tags[draw(st.integers(0, len(tags) - 1))]
        text = text[:a] + text[b:]
    else:
        text = "\ufeff" + text
    return name, how, text


@bounded(150)
@given(m=urdf_mutation())
def test_urdf_mutations(m):
    name, how, text = m

    def call():
        chain = avservo.SerialChain.from_urdf(text)
        # a chain that loads has finite dynamics at q = 0
        n = len(chain.joints)
        if n:
            try:  # a loaded chain whose M(q) is singular is refused when used, naming chain.*
                mq = np.asarray(avservo._core.chain_inertia(chain.to_core(), [0.0] * n))
            except ConfigError as e:
                assert resolves({"chain": chain}, e.field), f"field {e.field!r} of the loaded chain: {e}"
                return None
            assert np.all(np.isfinite(mq)), "M(0) not finite"
        return None

    kind, detail = classify(call, "urdf", False)
    assert kind == GOOD, f"{name} ({how}): {kind}: {detail}"


# --- controllers -----------------------------------------------------------------------------

_CTL: dict[str, Any] = {}


def controller(kind: str):
    if kind not in _CTL:
        sc = base(kind)
        res = avservo.simulate(sc, check_stiffness=False)
        meas = dict(
            q=np.asarray(res.q[0]),
            qd=np.asarray(res.qd[0]),
            x=np.asarray(res.x[0]).reshape(-1),
            xdot=np.asarray(res.xdot[0]).reshape(-1),
        )
        _CTL[kind] = (sc, meas)
    sc, meas = _CTL[kind]
    return avservo.AdaptiveController(sc), {k: v.copy() for k, v in meas.items()}


@st.composite
def controller_input(draw, kind: str):
    _, meas = controller(kind)
    which = draw(st.sampled_from(["t", "q", "qd", "x", "xdot", "dt"]))
    nominal = {"t": 0.0, "dt": 1e-3}.get(which, meas.get(which))
    value, invalid = draw(values_for(nominal))
    method = "step" if which == "dt" else draw(st.sampled_from(["step", "evaluate"]))
    return which, value, invalid, method


@pytest.mark.parametrize("kind", ["paper", "ur5"])
@bounded(150)
@given(data=st.data())
def test_controller_inputs(kind, data):
    which, value, invalid, method = data.draw(controller_input(kind))
    ctl, meas = controller(kind)
    before = {k: np.array(v, copy=True) for k, v in ctl.estimates.items()}
    args = {"t": 0.0, **meas, "dt": 1e-3}
    args[which] = copy.deepcopy(value)

    def call():
        if method == "step":
            out = ctl.step(args["t"], args["q"], args["qd"], args["x"], args["xdot"], args["dt"])
        else:
            e = ctl.estimates
            out = ctl.evaluate(
                args["t"],
                args["q"],
                args["qd"],
                args["x"],
                args["xdot"],
                e["theta_d"],
                e["theta_k"],
                e["theta_z"],
            )
        return vars(out)

    kind_, detail = classify(call, None, invalid)
    assert kind_ == GOOD, f"{kind} {method}({which}={value!r}): {kind_}: {detail}"
    after = ctl.estimates
    for k, v in after.items():
        assert np.all(np.isfinite(v)), f"estimate {k} not finite"
    if detail != "ran" or method == "evaluate":
        for k in before:
            np.testing.assert_array_equal(after[k], before[k], err_msg=f"{k} changed by a failed call")


# --- sweeps ----------------------------------------------------------------------------------

SWEEP_PATHS = [
    "camera.distance",
    "robot.link_lengths",
    "robot.link_lengths[1]",
    "gains.kp",
    "q0",
    "nope",
    "dt",
]


@st.composite
def sweep_spec(draw):
    path = draw(st.sampled_from(SWEEP_PATHS))
    lo = draw(st.sampled_from([-0.2, 0.0, -1e308, math.nan, "a", -2.0]))
    hi = draw(st.sampled_from([0.2, 0.0, 1e308, math.inf, 5.0]))
    kind = draw(st.sampled_from(["uniform", "normal", "grid", "raw"]))
    mode = draw(st.sampled_from(["relative", "offset", "value", "bad"]))
    samples = draw(st.sampled_from([1, 2, 0, -1, 10**20, 2.5, "3", None, True]))
    seed = draw(st.sampled_from([0, 1, -1, None, 2**80, "s"]))
    return path, lo, hi, kind, mode, samples, seed


def sweep_call(sc: Any, spec: tuple) -> Any:
    """The sweep of a spec, returning what must be finite: the drawn values, and the summary
    of every run that did not diverge (a diverged run's final and RMS errors and a run's
    t_diverged are NaN by definition: no step, or no divergence)."""
    path, lo, hi, kind, mode, samples, seed = spec
    if kind == "uniform":
        dist: Any = avservo.Uniform(lo, hi, mode)
    elif kind == "normal":
        dist = avservo.Normal(hi, lo, mode)
    elif kind == "grid":
        dist = avservo.Grid([lo, hi], mode)
    else:
        dist = (lo, hi)
    table = avservo.sweep(sc, {path: dist}, samples=samples, seed=seed, as_frame=False)
    ok = ~np.asarray(table["diverged"], dtype=bool)
    sentinel = ("t_diverged", "tail_peak_error_px", "rms_error_px", "final_error_px")
    out = {}
    for k, v in table.items():
        if isinstance(v, np.ndarray) and v.dtype.kind == "f":
            out[k] = v[ok] if k in sentinel else v
    out.pop("t_diverged")
    return out


@bounded(100)
@given(spec=sweep_spec())
def test_sweep_specs(spec):
    sc = base("paper")
    outcome = classify(lambda: sweep_call(sc, spec), sc, False)
    assert outcome[0] == GOOD, f"{spec}: {outcome}"


# --- the checker itself ---------------------------------------------------------------------


def test_resolves_knows_real_fields_from_made_up_ones():
    sc = avservo.scenario("ur5")
    assert resolves(sc, "robot.links[2].mass")
    assert resolves(sc, "scenarios[3].gains.kp")
    assert resolves(sc, "dt")
    assert not resolves(sc, "q0, estimate")
    assert not resolves(sc, "robot.links[2].weight")
    assert not resolves(sc, "sensors.camera.latency")
    p = avservo.paper_scenario()
    p.sampling = avservo.Sampling(camera=avservo.CameraSensor())
    assert resolves(p, "sampling.camera.latency")
    assert not resolves(avservo.paper_scenario(), "sampling.camera.latency")


def test_classify_sees_each_kind_of_failure():
    sc = avservo.paper_scenario()
    assert classify(lambda: 1 / 0, sc, False)[0] == WRONG_TYPE
    assert classify(lambda: {"a": np.array([np.nan])}, sc, False)[0] == LEAK
    assert classify(lambda: None, sc, True)[0] == ACCEPTED

    def bad_field():
        raise ConfigError("x", "q0, qd0 or estimate", "y")

    assert classify(bad_field, sc, False)[0] == UNCLEAR

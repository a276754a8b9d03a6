"""avservo.sweep: drawn or walked scenarios, one table row per run."""

from __future__ import annotations

import re

import numpy as np
import pytest

import avservo
from avservo.run.batch import SUMMARY_FIELDS

pd = pytest.importorskip("pandas")

DURATION = 0.4  # s; the convergence check uses the last quarter, from 0.3 s on


def _base(duration: float = DURATION) -> avservo.Scenario:
    sc = avservo.paper_scenario()
    sc.duration = duration
    return sc


VARY = {
    "robot.link_lengths": avservo.Uniform(-0.1, 0.1),
    "camera.distance": avservo.Normal(0.05),
    "q0": avservo.Uniform(-0.02, 0.02, mode="offset"),
}

_INDEXED = re.compile(r"^(.*)\[(\d+)\]$")


def _set(sc: avservo.Scenario, column: str, value: float) -> None:
    """Sets a table column ('camera.distance', 'robot.link_lengths[1]') on a scenario."""
    m = _INDEXED.match(column)
    path, index = (m.group(1), int(m.group(2))) if m else (column, None)
    *parents, attr = path.split(".")
    obj = sc
    for p in parents:
        obj = getattr(obj, p)
    if index is None:
        setattr(obj, attr, float(value))
    else:
        vec = list(getattr(obj, attr))
        vec[index] = float(value)
        setattr(obj, attr, vec)


def _value_columns(table) -> list[str]:
    return [c for c in table if c not in SUMMARY_FIELDS and c != "converged" and not c.startswith("grid:")]


def _equal_tables(a, b) -> None:
    if isinstance(a, dict):
        assert list(a) == list(b)
        for k in a:
            if k == "cause":
                assert list(a[k]) == list(b[k])
            else:
                assert np.array_equal(a[k], b[k], equal_nan=True), k
    else:
        pd.testing.assert_frame_equal(a, b, check_exact=True)


@pytest.fixture(scope="module")
def table():
    return avservo.sweep(_base(), VARY, samples=6, seed=11, workers=2, progress=False)


# ----------------------------------------------------------------------------- the table


def test_table_has_one_row_per_run_and_the_expected_columns(table):
    assert isinstance(table, pd.DataFrame)
    assert len(table) == 6
    expected = (
        [f"robot.link_lengths[{i}]" for i in range(3)]
        + ["camera.distance"]
        + [f"q0[{i}]" for i in range(3)]
        + list(SUMMARY_FIELDS)
        + ["converged"]
    )
    assert list(table.columns) == expected
    assert table["diverged"].dtype == bool and table["converged"].dtype == bool
    assert table["steps"].dtype == np.int64


def test_the_columns_hold_the_values_actually_run(table):
    """A scenario rebuilt from a row and run with simulate() gives that row's figures."""
    tail_from = 0.75 * DURATION
    for _, row in table.iterrows():
        sc = _base()
        for c in _value_columns(table):
            _set(sc, c, row[c])
        try:
            res = avservo.simulate(sc, check_stiffness=False)  # as the sweep ran it
            diverged = False
        except avservo.DivergenceError as e:
            res, diverged = e.partial, True
            assert row["t_diverged"] == e.t and row["cause"] == e.cause
        e_img = res.image_error
        assert row["diverged"] == diverged
        assert row["final_error_px"] == e_img[-1]
        assert row["peak_error_px"] == e_img.max()
        assert row["peak_torque_Nm"] == np.abs(res.u).max()
        assert row["steps"] == len(res)
        assert row["rms_error_px"] == pytest.approx(np.sqrt(np.mean(e_img**2)), rel=1e-12)
        if not diverged:
            tail = e_img[res.t >= tail_from - 1e-12].max()
            assert row["tail_peak_error_px"] == tail
            assert row["converged"] == (tail < 1.0)


def test_draws_follow_the_specs(table):
    nominal = _base()
    for i in range(3):  # relative: nominal * (1 + d), d in [-0.1, 0.1], a draw per element
        rel = table[f"robot.link_lengths[{i}]"] / nominal.robot.link_lengths[i] - 1
        assert rel.between(-0.1, 0.1).all()
        off = table[f"q0[{i}]"] - nominal.q0[i]  # offset: nominal + d
        assert off.between(-0.02, 0.02).all() and off.abs().max() > 0
    # Every element and every run gets its own draw.
    lengths = table[[f"robot.link_lengths[{i}]" for i in range(3)]].to_numpy()
    assert len(np.unique(lengths)) == lengths.size
    assert table["camera.distance"].nunique() == len(table)
    # The unchanged fields stay at their nominal values (checked through the rebuild above).


def test_converged_uses_converged_px_and_tail_from():
    base = _base()
    strict = avservo.sweep(base, VARY, samples=4, seed=2, converged_px=1e-3, progress=False)
    loose = avservo.sweep(base, VARY, samples=4, seed=2, converged_px=1e3, progress=False)
    assert not strict["converged"].any()
    assert (loose["converged"] == ~loose["diverged"]).all()
    early = avservo.sweep(base, VARY, samples=4, seed=2, tail_from=0.0, progress=False)
    assert (early["tail_peak_error_px"] == early["peak_error_px"]).all()
    assert not early["converged"].any()  # the error starts at ~41 px


# ------------------------------------------------------------------------- determinism


def test_deterministic_for_a_seed_whatever_the_workers(table):
    for workers in (1, 2, None):
        again = avservo.sweep(_base(), VARY, samples=6, seed=11, workers=workers, progress=False)
        _equal_tables(again, table)
    chunked = avservo.sweep(_base(), VARY, samples=6, seed=11, chunk_size=2, progress=True)
    _equal_tables(chunked, table)


def test_different_seeds_differ(table):
    other = avservo.sweep(_base(), VARY, samples=6, seed=12, progress=False)
    for c in _value_columns(table):
        assert not np.array_equal(other[c], table[c]), c
    assert not np.array_equal(other["final_error_px"], table["final_error_px"])


def test_draws_match_numpy_default_rng_in_run_order():
    vary = {"camera.distance": avservo.Uniform(-0.2, 0.2), "robot.masses": avservo.Normal(0.1, mean=0.05)}
    t = avservo.sweep(_base(0.01), vary, samples=3, seed=5, as_frame=False, progress=False)
    rng = np.random.default_rng(5)
    for i in range(3):
        d = rng.uniform(-0.2, 0.2, 1)[0]
        m = rng.normal(0.05, 0.1, 2)
        assert t["camera.distance"][i] == 2.0 * (1 + d)
        assert t["robot.masses[0]"][i] == 10.0 * (1 + m[0])
        assert t["robot.masses[1]"][i] == 10.0 * (1 + m[1])


# ------------------------------------------------------------------------------- modes


@pytest.mark.parametrize(
    "spec, expect",
    [
        (avservo.Uniform(0.1, 0.1), lambda nom: nom * 1.1),
        (avservo.Uniform(0.1, 0.1, mode="offset"), lambda nom: nom + 0.1),
        (avservo.Uniform(2.5, 2.5, mode="value"), lambda nom: 2.5),
        (avservo.Normal(0.0, mean=-0.1), lambda nom: nom * 0.9),
        (avservo.Normal(0.0, mean=0.3, mode="offset"), lambda nom: nom + 0.3),
        (avservo.Normal(0.0, mean=1.7, mode="value"), lambda nom: 1.7),
        (avservo.Grid([0.05]), lambda nom: 0.05),  # Grid's default mode is "value"
        (avservo.Grid([-0.25], mode="relative"), lambda nom: nom * 0.75),
        (avservo.Grid([0.25], mode="offset"), lambda nom: nom + 0.25),
    ],
)
def test_modes_set_the_value(spec, expect):
    base = _base(0.01)
    path = "camera.distance" if not isinstance(spec, avservo.Grid) else "gains.kv"
    nominal = 2.0 if path == "camera.distance" else 0.03
    t = avservo.sweep(base, {path: spec}, samples=2, as_frame=False, progress=False)
    assert np.all(t[path] == expect(nominal))


def test_vector_fields_draw_per_element_and_grids_broadcast():
    base = _base(0.01)
    t = avservo.sweep(
        base,
        {"gains.kp": avservo.Uniform(0.2, 0.4, mode="value"), "robot.com": avservo.Grid([0.2, 0.3])},
        samples=5,
        seed=1,
        as_frame=False,
        progress=False,
    )
    assert len(t["gains.kp"]) == 10  # a scalar gain stays one column
    assert np.all((t["gains.kp"] >= 0.2) & (t["gains.kp"] <= 0.4))
    assert np.all(t["robot.com[0]"] == t["robot.com[1]"])  # the same grid value in every element
    assert np.array_equal(t["grid:robot.com"], [0.2] * 5 + [0.3] * 5)
    v = avservo.sweep(base, {"gains.kv": avservo.Uniform(-0.5, 0.5)}, samples=1, seed=1, as_frame=False)
    assert "gains.kv" in v  # a scalar
    w = avservo.sweep(base, {"estimate.theta_d": avservo.Uniform(0.0, 1.0, mode="offset")}, samples=2, seed=1)
    cols = [f"estimate.theta_d[{i}]" for i in range(10)]
    assert set(cols) <= set(w.columns)
    assert len(np.unique(w[cols].to_numpy())) == 20


def test_index_paths_change_one_element():
    base = _base(0.01)
    t = avservo.sweep(
        base,
        {
            "robot.link_lengths[2]": avservo.Uniform(-0.2, 0.2),
            "estimate.link_lengths[1]": avservo.Grid([0.45]),
        },
        samples=4,
        seed=3,
        as_frame=False,
        progress=False,
    )
    assert {"robot.link_lengths[2]", "estimate.link_lengths[1]", "grid:estimate.link_lengths[1]"} <= set(t)
    assert "robot.link_lengths[0]" not in t
    assert np.all(np.abs(t["robot.link_lengths[2]"] / 0.5 - 1) <= 0.2)
    assert np.all(t["estimate.link_lengths[1]"] == 0.45)


# -------------------------------------------------------------------------------- grids


def test_grid_times_random_combinations():
    base = _base(0.05)
    vary = {
        "camera.distance": avservo.Grid([-0.1, 0.0, 0.1], mode="relative"),
        "robot.link_lengths": avservo.Grid([0.45, 0.55]),
        "robot.masses": avservo.Uniform(-0.2, 0.2),
    }
    t = avservo.sweep(base, vary, samples=4, seed=0, progress=False)
    assert len(t) == 3 * 2 * 4
    counts = t.groupby(["grid:camera.distance", "grid:robot.link_lengths"]).size()
    assert len(counts) == 6 and (counts == 4).all()
    # The grid coordinate is the grid value; the value column is what it set.
    assert np.allclose(t["camera.distance"], 2.0 * (1 + t["grid:camera.distance"]), rtol=0, atol=1e-15)
    assert (t["robot.link_lengths[2]"] == t["grid:robot.link_lengths"]).all()
    # The first grid varies slowest; the random draws are fresh in every cell.
    assert t["grid:camera.distance"].tolist()[:8] == [-0.1] * 8
    assert t["robot.masses[0]"].nunique() == len(t)


def test_grid_only_ignores_samples():
    base = _base(0.05)
    vary = {"camera.distance": avservo.Grid([1.9, 2.1]), "gains.kp": avservo.Grid([0.2, 0.3, 0.4])}
    t = avservo.sweep(base, vary, samples=50, progress=False)
    assert len(t) == 6
    assert list(zip(t["camera.distance"], t["gains.kp"], strict=True)) == [
        (d, k) for d in (1.9, 2.1) for k in (0.2, 0.3, 0.4)
    ]
    assert avservo.sweep(base, vary, samples=None, progress=False).shape == t.shape


def test_a_divergent_grid_cell_is_a_row_not_an_error():
    base = _base(0.1)
    t = avservo.sweep(base, {"gains.l_z": avservo.Grid([1e-3, 10.0])}, progress=False)
    assert t["diverged"].tolist() == [False, True]
    assert not t["converged"][1] and t["steps"][1] < t["steps"][0]
    assert np.isnan(t["t_diverged"][0]) and t["t_diverged"][1] < 0.1
    assert pd.isna(t["cause"][0]) and "z_hat" in t["cause"][1]  # pandas: a missing str is NaN


# ------------------------------------------------------------------------------- output


def test_dict_output_with_as_frame_false(table):
    d = avservo.sweep(_base(), VARY, samples=6, seed=11, as_frame=False, progress=False)
    assert isinstance(d, dict)
    assert list(d) == list(table.columns)
    for k, v in d.items():
        assert isinstance(v, np.ndarray) and len(v) == 6, k
        if k == "cause":  # None in the dict, missing (NaN) in the DataFrame
            assert [None if pd.isna(c) else c for c in table[k]] == list(v)
            assert sum(c is not None for c in v) == table["diverged"].sum()
        else:
            assert np.array_equal(v, table[k].to_numpy(), equal_nan=True), k
    assert d["converged"].dtype == bool


def test_without_pandas_a_dict(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_pandas(name, *args, **kwargs):
        if name == "pandas" or name.startswith("pandas."):
            raise ImportError("no pandas here")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    vary = {"camera.distance": avservo.Grid([2.0])}
    assert isinstance(avservo.sweep(_base(0.01), vary, progress=False), dict)
    with pytest.raises(ImportError, match="pip install pandas"):
        avservo.sweep(_base(0.01), vary, as_frame=True, progress=False)


# --------------------------------------------------------------------------- bad input


def _field_of(call) -> str:
    with pytest.raises(avservo.ConfigError) as ei:
        call()
    assert ei.value.field is not None and ei.value.field in str(ei.value)
    return ei.value.field


@pytest.mark.parametrize(
    "vary, field",
    [
        ({"camera.focal": avservo.Uniform(0, 1)}, "vary['camera.focal']"),
        ({"nothing": avservo.Uniform(0, 1)}, "vary['nothing']"),
        ({"robot.link_lengths[3]": avservo.Uniform(0, 1)}, "vary['robot.link_lengths[3]']"),
        ({"camera.distance[0]": avservo.Uniform(0, 1)}, "vary['camera.distance[0]']"),
        ({"robot.forward_kinematics": avservo.Uniform(0, 1)}, "vary['robot.forward_kinematics']"),
        ({"gains": avservo.Uniform(0, 1)}, "vary['gains']"),
        ({"theta_z_bounds": avservo.Uniform(0, 1)}, "vary['theta_z_bounds']"),
        ({"camera..distance": avservo.Uniform(0, 1)}, "vary"),
        ({"camera.distance[-1]": avservo.Uniform(0, 1)}, "vary"),
        ({3: avservo.Uniform(0, 1)}, "vary"),
        ({"camera.distance": (0.9, 1.1)}, "vary['camera.distance']"),
        ({"camera.distance": 0.1}, "vary['camera.distance']"),
        ({}, "vary"),
        (
            {"robot.link_lengths": avservo.Uniform(0, 1), "robot.link_lengths[1]": avservo.Grid([0.5])},
            "vary['robot.link_lengths[1]']",
        ),
    ],
)
def test_bad_paths_and_specs(vary, field):
    assert _field_of(lambda: avservo.sweep(_base(0.01), vary, samples=2, progress=False)) == field


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: avservo.Uniform(0.2, -0.2), "Uniform"),
        (lambda: avservo.Uniform("a", 1), "Uniform.low"),
        (lambda: avservo.Uniform(0, float("inf")), "Uniform.high"),
        (lambda: avservo.Uniform(0, 1, mode="percent"), "Uniform.mode"),
        (lambda: avservo.Normal(-0.1), "Normal.std"),
        (lambda: avservo.Normal(0.1, mean=float("nan")), "Normal.mean"),
        (lambda: avservo.Normal(0.1, mode="abs"), "Normal.mode"),
        (lambda: avservo.Grid([]), "Grid.values"),
        (lambda: avservo.Grid([[0.1, 0.2]]), "Grid.values"),
        (lambda: avservo.Grid([0.1, float("nan")]), "Grid.values"),
        (lambda: avservo.Grid([0.1], mode="x"), "Grid.mode"),
    ],
)
def test_bad_specs(make, field):
    assert _field_of(make) == field


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"samples": 0}, "samples"),
        ({"samples": None}, "samples"),
        ({"samples": 2.5}, "samples"),
        ({"seed": -1}, "seed"),
        ({"seed": "abc"}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"converged_px": 0.0}, "converged_px"),
        ({"tail_from": float("nan")}, "tail_from"),
        ({"workers": 0}, "workers"),
        ({"chunk_size": -1}, "chunk_size"),
    ],
)
def test_bad_arguments(kwargs, field):
    call = lambda: avservo.sweep(  # noqa: E731
        _base(0.01), {"camera.distance": avservo.Uniform(-0.1, 0.1)}, **{"samples": 2, **kwargs}
    )
    assert _field_of(call) == field


def test_bad_base():
    assert _field_of(lambda: avservo.sweep("paper", {"dt": avservo.Grid([1e-3])})) == "base"


def test_a_draw_out_of_range_names_the_run_and_the_field():
    """camera.distance = 2 (1 + d) with d ~ N(0, 2^2) goes negative in some run."""
    with pytest.raises(avservo.ConfigError) as ei:
        avservo.sweep(_base(0.01), {"camera.distance": avservo.Normal(2.0)}, samples=20, seed=0)
    assert ei.value.field == "camera.distance"
    msg = str(ei.value)
    assert re.search(r"sweep run \d+", msg) and "camera.distance" in msg and "vary" in msg
    run = int(re.search(r"sweep run (\d+)", msg).group(1))
    d = np.random.default_rng(0).normal(0.0, 2.0, 20)
    assert run == int(np.nonzero(2.0 * (1 + d) <= 0)[0][0])


def test_a_relative_draw_of_a_zero_is_refused_not_ignored():
    """nominal * (1 + d) of a field that is 0 leaves it at 0 in every run: refused by name,
    naming the modes that vary it."""
    sc = avservo.scenario("ur5-triangle")
    sc.duration = 0.05
    sc.qd0 = [0.0] * 6
    with pytest.raises(avservo.ConfigError, match="mode='offset'") as ei:
        avservo.sweep(sc, {"qd0": avservo.Uniform(-0.1, 0.1)}, samples=2)
    assert ei.value.field == "vary['qd0']"
    t = avservo.sweep(sc, {"qd0": avservo.Uniform(-0.01, 0.01, mode="offset")}, samples=2, as_frame=False)
    assert np.all(np.asarray(t["qd0[0]"]) != 0.0)


def test_a_grid_of_whole_numbers_sets_an_integer_field():
    """sampling.seed and sampling.substeps are integers: a grid's 1 and 2 (floats once
    walked) set them as 1 and 2, bit for bit the runs a scenario with those ints gives."""
    sc = avservo.scenario("paper_realistic")
    sc.duration = 0.05
    vary = {"sampling.seed": avservo.Grid([1, 2]), "sampling.substeps": avservo.Grid([2])}
    t = avservo.sweep(sc, vary, as_frame=False)
    for seed, final in zip(t["sampling.seed"], t["final_error_px"], strict=True):
        one = sc.copy()
        one.sampling.seed, one.sampling.substeps = int(seed), 2
        assert avservo.simulate(one, check_stiffness=False).image_error[-1] == final
    with pytest.raises(avservo.ConfigError, match="not an integer") as ei:
        avservo.sweep(sc, {"sampling.seed": avservo.Grid([1.5])}, as_frame=False)
    assert ei.value.field == "sampling.seed"


# ----------------------------------------------------------------------------- progress


def test_progress_false_is_silent(capsys):
    avservo.sweep(_base(0.05), {"camera.distance": avservo.Uniform(-0.1, 0.1)}, samples=40, progress=False)
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""


def test_progress_default_is_silent_when_not_on_a_terminal(capsys, monkeypatch):
    from avservo.run import batch

    monkeypatch.setattr(batch, "_expected_seconds", lambda *a: 100.0)  # a "long" batch
    avservo.sweep(_base(0.05), {"camera.distance": avservo.Uniform(-0.1, 0.1)}, samples=40)
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""


def test_progress_default_on_a_terminal_only_for_long_batches(capsys, monkeypatch):
    pytest.importorskip("tqdm")
    import sys

    from avservo.run import batch

    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    vary = {"camera.distance": avservo.Uniform(-0.1, 0.1)}
    avservo.sweep(_base(0.05), vary, samples=40)  # expected to take well under a second
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(batch, "_expected_seconds", lambda *a: 100.0)
    avservo.sweep(_base(0.05), vary, samples=40)
    assert "40/40" in capsys.readouterr().err


def test_progress_true_shows_a_bar_on_stderr(capsys):
    pytest.importorskip("tqdm")
    t = avservo.sweep(_base(0.05), {"camera.distance": avservo.Uniform(-0.1, 0.1)}, samples=40, progress=True)
    out = capsys.readouterr()
    assert out.out == ""
    assert "avservo" in out.err and "40/40" in out.err and "run" in out.err
    assert len(t) == 40

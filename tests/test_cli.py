"""The command line `python -m avservo`."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import avservo
from avservo import cli

ARRAYS = {
    "t": (), "q": (3,), "qd": (3,), "x": (1, 2), "xdot": (1, 2), "x_d": (1, 2), "xd_d": (1, 2),
    "u": (3,), "theta_d": (10,), "theta_k": (6,), "theta_z": (3,), "z": (1,), "z_hat": (1,),
    "s": (3,), "lyapunov": (),
}  # fmt: skip
FIGURES = ("fig2_image_path", "fig3_errors", "depth", "torques", "parameters", "lyapunov", "prediction")


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run(
        [sys.executable, "-m", "avservo", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=300,
    )


def test_paper_writes_arrays_figures_and_summary(tmp_path):
    p = run("paper", "--out", "tmp", "--duration", "1", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    out = tmp_path / "tmp"
    for name in FIGURES:
        f = out / f"{name}.png"
        assert f.is_file() and f.stat().st_size > 1000, f
    with np.load(out / "paper.npz") as z:
        assert set(ARRAYS) <= set(z.files)
        n = z["t"].shape[0]
        assert n == 1001
        for key, tail in ARRAYS.items():
            assert z[key].shape == (n, *tail), key
            assert z[key].dtype == np.float64
        assert z["t"][-1] == pytest.approx(1.0)
        err = np.linalg.norm(z["x"] - z["x_d"], axis=2).max(axis=1)
    for text in (
        "final image error",
        "peak image error",
        "after 0.5 s",
        "peak torque",
        "wall time",
        "px",
        "N m",
        "paper.npz",
        "fig3_errors.png",
    ):
        assert text in p.stdout, text
    assert f"{err[-1]:.4g} px" in p.stdout
    assert p.stderr == ""


def test_paper_no_figures_quiet_and_format(tmp_path):
    p = run("paper", "--out", str(tmp_path / "a"), "--duration", "0.2", "--no-figures", "--quiet")
    assert p.returncode == 0, p.stderr
    assert p.stdout == ""
    assert sorted(f.name for f in (tmp_path / "a").iterdir()) == ["paper.npz"]

    p = run(
        "paper",
        "--out",
        str(tmp_path / "b"),
        "--duration",
        "0.1",
        "--dt",
        "0.0005",
        "--format",
        "svg",
        "--quiet",
    )
    assert p.returncode == 0, p.stderr
    assert {f.name for f in (tmp_path / "b").iterdir()} == {"paper.npz"} | {f"{n}.svg" for n in FIGURES}
    with np.load(tmp_path / "b" / "paper.npz") as z:
        assert z["t"].shape == (201,)
        assert np.diff(z["t"]) == pytest.approx(0.0005)


def test_help():
    p = run("--help")
    assert p.returncode == 0
    assert "paper" in p.stdout
    p = run("paper", "--help")
    assert p.returncode == 0
    for opt in ("--out", "--duration", "--dt", "--format", "--dpi", "--no-figures", "--quiet"):
        assert opt in p.stdout, opt


def test_bad_dt_exits_2(tmp_path):
    p = run("paper", "--out", str(tmp_path), "--dt", "-1")
    assert p.returncode == 2
    assert "dt" in p.stderr
    assert p.stderr.startswith("error: ")
    assert "Traceback" not in p.stderr


@pytest.mark.parametrize(
    "args, word",
    [
        (["paper", "--out", "x", "--duration", "-3"], "duration"),
        (["paper", "--out", "x", "--dt", "abc"], "dt"),
        (["paper", "--out", "x", "--dpi", "0"], "dpi"),
        (["paper", "--out", "x", "--format", "bmp"], "format"),
        (["paper"], "--out"),
        ([], "paper"),
    ],
)
def test_usage_errors_exit_2(tmp_path, capsys, args, word):
    assert cli.main(args) == 2
    assert word in capsys.readouterr().err


def test_divergence_exits_1_and_writes_partial(tmp_path, monkeypatch, capsys):
    # The paper's literal adaptation gains L_k = L_z = 10 I diverge within seconds (spec): their
    # adaptation loop is too stiff for RK4 at 1 ms.
    paper = avservo.paper_scenario

    def literal():
        sc = paper()
        sc.gains.l_k = 10.0
        sc.gains.l_z = 10.0
        return sc

    monkeypatch.setattr(avservo, "paper_scenario", literal)
    # the stiffness check refuses these gains before the run (exit 2); skip it to see the run fail
    assert cli.main(["paper", "--out", str(tmp_path), "--duration", "20"]) == 2
    assert "too stiff" in capsys.readouterr().err
    assert cli.main(["paper", "--out", str(tmp_path), "--duration", "20", "--no-stiffness-check"]) == 1
    err = capsys.readouterr().err
    assert "diverged at t = " in err
    partial = tmp_path / "paper_partial.npz"
    assert partial.is_file() and str(partial) in err
    assert not (tmp_path / "paper.npz").exists()
    with np.load(partial) as z:
        assert 0 < z["t"].shape[0] < 20001
        assert np.all(np.isfinite(z["q"]))


def test_main_in_process(tmp_path, capsys):
    assert cli.main(["paper", "--out", str(tmp_path), "--duration", "0.1", "--no-figures"]) == 0
    out = capsys.readouterr().out
    assert "final image error" in out and str(tmp_path / "paper.npz") in out


# ------------------------------------------------------------- every scenario, both commands


@pytest.mark.parametrize("name", avservo.scenarios())
def test_run_every_scenario_writes_the_figures_of_save_all(tmp_path, name):
    from avservo import plot

    p = run("run", name, "--out", "o", "--duration", "0.05", "--dpi", "30", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    written = {f.name for f in (tmp_path / "o").iterdir()}
    assert {f"{n}.png" for n in plot.FIGURES} <= written, written
    assert any(f.endswith(".npz") for f in written)


@pytest.mark.parametrize("name", avservo.scenarios())
def test_compare_every_scenario(tmp_path, name):
    p = run("compare", name, "--out", "o", "--duration", "0.05", "--dpi", "30", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    out = tmp_path / "o"
    names = {f.name for f in out.iterdir()}
    assert {"comparison.csv", "comparison.md", "compare_paths.png", "compare_errors.png"} <= names
    md = (out / "comparison.md").read_text()
    for ctl in ("paper", "no_adaptation", "fixed_depth", "ibvs", "computed_torque"):
        assert f"| {ctl} |" in md, ctl
    from avservo.presets import comparison_presets

    if name not in comparison_presets():  # a preset prints its own description
        assert "sampled-data loop" in p.stdout


def test_compare_chain_keeps_its_own_sampling(monkeypatch, tmp_path, capsys):
    scenario = avservo.scenario

    def with_sampling(name):
        sc = scenario(name)
        sc.sampling = avservo.Sampling(control_rate_hz=1000)
        return sc

    monkeypatch.setattr(avservo, "scenario", with_sampling)
    args = ["compare", "ur5-triangle", "--out", str(tmp_path), "--duration", "0.02", "--no-figures"]
    assert cli.main(args) == 0
    assert "1000 Hz" in capsys.readouterr().out


def test_rendered_camera_refuses_the_options_it_does_not_honour(tmp_path):
    p = run("run", "paper", "--camera", "rendered", "--out", "o", "--record-every", "2", cwd=tmp_path)
    assert p.returncode == 2
    assert "--out, --record-every: not supported with --camera rendered" in p.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("name", ["paper", "ur5-triangle-realistic"])
def test_run_and_compare_on_the_mujoco_plant(tmp_path, capsys, name):
    """``--plant mujoco``: the same commands drive MuJoCo's model of the arm (the one sampled
    loop, the preset's sensors included): the arrays written equal the API's."""
    pytest.importorskip("mujoco")
    out = tmp_path / "run"
    args = ["--plant", "mujoco", "--duration", "0.05"]
    assert cli.main(["run", name, *args, "--out", str(out), "--no-figures"]) == 0
    got = dict(np.load(next(out.glob("*.npz"))))
    sc = avservo.scenario(name)
    sc.duration = 0.05
    want = avservo.simulate(sc, plant="mujoco")
    np.testing.assert_array_equal(got["x"].reshape(want.x.shape), want.x)
    assert cli.main(["compare", name, *args, "--out", str(tmp_path / "c"), "--no-figures", "--quiet"]) == 0
    assert "MuJoCo plant" in (tmp_path / "c" / "comparison.md").read_text()
    assert cli.main(["run", name, "--plant", "bullet"]) == 2

"""The command line `python -m avservo`."""

from __future__ import annotations

import contextlib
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


# ------------------------------------------------------- progress, Ctrl-C, exit codes, names


def test_the_core_reports_the_runs_and_the_time_reached():
    """The progress bar's source: every run counts once and reports its simulated time every 16
    steps (the last report of a 0.2 s run at 1 ms is within 16 steps of its end)."""
    from avservo import _core

    sc = avservo.paper_scenario()
    sc.duration = 0.2
    runs, _ = _core.progress()
    avservo.simulate(sc, check_stiffness=False)
    after, t = _core.progress()
    assert after == runs + 1
    assert 0.2 - 16 * sc.dt <= t <= 0.2


@contextlib.contextmanager
def _interrupt_when(started: int, reached: float = 0.5):
    """Requests a stop (as Ctrl-C does) once the ``started``-th run from now has reached
    ``reached`` s of simulated time (past a few recorded rows, whatever the machine's speed);
    the watcher ends with the block."""
    import threading

    from avservo import _core

    first, _ = _core.progress()
    done = threading.Event()

    def watch() -> None:
        while not done.wait(0.002):
            runs, t = _core.progress()
            if runs - first >= started and t >= reached:
                _core.request_interrupt()
                return

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join()


@pytest.mark.parametrize("cmd", ["paper", "run"])
def test_ctrl_c_writes_the_partial_rows_and_exits_130(tmp_path, capsys, cmd):
    name = [] if cmd == "paper" else ["ur5"]
    args = [cmd, *name, "--out", str(tmp_path), "--duration", "5000", "--record-every", "100"]
    with _interrupt_when(1):
        assert cli.main([*args, "--no-stiffness-check"]) == 130
    err = capsys.readouterr().err
    assert "interrupted at t = " in err
    stem = "paper" if cmd == "paper" else "ur5"
    partial = tmp_path / f"{stem}_partial.npz"
    assert str(partial) in err and not (tmp_path / f"{stem}.npz").exists()
    with np.load(partial) as z:
        n = z["t"].shape[0]
        assert 1 < n < 5000 / 1e-3 / 100
        assert np.all(np.diff(z["t"]) == pytest.approx(0.1))  # every 100th step of 1 ms
        assert np.all(np.isfinite(z["q"]))


def test_ctrl_c_in_compare_keeps_the_finished_rows(tmp_path, capsys):
    args = ["compare", "paper_ideal", "--out", str(tmp_path), "--duration", "20", "--no-figures"]
    with _interrupt_when(2):  # during the second controller
        assert cli.main(args) == 130
    err = capsys.readouterr().err
    assert "Interrupted (Ctrl-C) while running 'no_adaptation'" in err
    md = (tmp_path / "comparison_partial.md").read_text()
    assert "| paper |" in md and "| no_adaptation |" not in md
    assert not (tmp_path / "comparison.md").exists()


def test_every_exit_code_is_in_the_help():
    for args in ([], ["paper"], ["run"], ["compare"]):
        p = run(*args, "--help")
        assert p.returncode == 0
        text = " ".join(p.stdout.split())  # argparse wraps the epilog
        for code in cli.EXIT_CODES:
            assert f"{code} " in text.split("exit codes:", 1)[1], (args, code)


def test_paper_record_every(tmp_path):
    assert cli.main(["paper", "--out", str(tmp_path), "--duration", "1", "--record-every", "10", "--quiet",
                     "--no-figures"]) == 0  # fmt: skip
    with np.load(tmp_path / "paper.npz") as z:
        assert z["t"].shape == (101,)
        full = avservo.simulate(_short_paper(1.0))
        np.testing.assert_array_equal(z["q"], full.q[::10])


def _short_paper(duration):
    sc = avservo.paper_scenario()
    sc.duration = duration
    return sc


def test_record_every_is_refused_where_it_cannot_apply(capsys):
    assert cli.main(["run", "paper_realistic", "--record-every", "5", "--duration", "0.1"]) == 2
    assert "record_every" in capsys.readouterr().err


@pytest.mark.parametrize(
    "given, canonical", [("paper-realistic", "paper_realistic"), ("UR5_triangle", "ur5-triangle")]
)
def test_names_take_either_separator(capsys, given, canonical):
    assert cli.main(["run", given, "--duration", "0.05", "--no-stiffness-check"]) == 0
    assert f"'{canonical}'" in capsys.readouterr().out


def test_unknown_names_get_the_nearest(capsys):
    assert cli.main(["run", "ur5-trangle"]) == 2
    assert "did you mean 'ur5-triangle'" in capsys.readouterr().err
    assert cli.main(["compare", "paper-realstic"]) == 2
    assert "did you mean 'paper_realistic'" in capsys.readouterr().err
    assert cli.main(["run", "zzz"]) == 2
    assert "did you mean" not in capsys.readouterr().err


def test_compare_prints_its_table_without_out(tmp_path):
    p = run("compare", "paper-ideal", "--duration", "0.05", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    for ctl in ("paper", "no_adaptation", "fixed_depth", "ibvs", "computed_torque"):
        assert f"| {ctl} |" in p.stdout
    assert list(tmp_path.iterdir()) == []


def test_the_summary_says_n_a_singular_and_judges_v_with_its_tolerance(capsys):
    sc = _short_paper(0.3)  # ends before 0.5 s: no "peak after 0.5 s"
    res = avservo.simulate(sc)
    cli.output._print_summary("t", res, [], 0.1, 0.2)
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if "after 0.5 s" in x)
    assert line.split()[-1] == "n/a" and "None" not in out
    assert "yes (no recorded step increases it)" in out
    v0 = float(res.lyapunov[0])
    for rise, verdict in ((2e-9, "yes up to the discretisation"), (2 * cli.output.V_RTOL, "NO")):
        res.lyapunov = res.lyapunov.copy()
        res.lyapunov[100] = res.lyapunov[99] + rise * v0
        assert cli.output._v_verdict(res).startswith(verdict), rise


def test_the_title_counts_points_in_the_singular(tmp_path):
    p = run("run", "paper", "--duration", "0.05", cwd=tmp_path)
    assert "1 feature point," in p.stdout
    p = run("run", "ur5-triangle", "--duration", "0.05", cwd=tmp_path)
    assert "3 feature points," in p.stdout


def test_v_tolerance_covers_the_hold_of_the_ideal_sampled_loop():
    """V_RTOL's premise: the ideal 2 kHz loop (zero-order hold) raises V by far less (measured
    2.8e-9 V(0)); the realistic presets' noise and latency by far more."""
    ideal = avservo.simulate(avservo.scenario("paper_ideal"))
    assert 0 < ideal.lyapunov_increase() < cli.output.V_RTOL / 100
    sc = avservo.scenario("paper_realistic")
    sc.duration = 5.0
    assert avservo.simulate(sc).lyapunov_increase() > 100 * cli.output.V_RTOL


# ------------------------------------------------------------------------------ your own arm


def test_run_a_users_urdf_with_a_progress_free_summary(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_bytes(Path(avservo.data_path("ur5.urdf")).read_bytes())
    p = run("run", "--urdf", str(urdf), "--tip", "tool0", "--point", "tool0", "--out", "o", "--duration",
            "0.3", "--dpi", "30", cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert p.stderr == ""  # no bar: not a terminal
    from avservo import plot

    written = {f.name for f in (tmp_path / "o").iterdir()}
    assert {f"{n}.png" for n in plot.FIGURES} | {"ur5-scenario.npz"} <= written
    # the same scenario as scenario_for's, run by the API
    chain = avservo.SerialChain.from_urdf(urdf, tip_link="tool0")
    want = avservo.simulate(avservo.scenario_for(chain, ["tool0"], duration=0.3))
    with np.load(tmp_path / "o" / "ur5-scenario.npz") as z:
        np.testing.assert_array_equal(z["x"], want.x)


def test_compare_a_users_urdf_designs_for_the_sampled_loop(monkeypatch, capsys):
    seen = {}
    real = avservo.scenario_for

    def spy(robot, points, **kw):
        seen.update(kw)
        return real(robot, points, **kw)

    monkeypatch.setattr(avservo, "scenario_for", spy)
    urdf = str(avservo.data_path("ur5.urdf"))
    args = ["compare", "--urdf", urdf, "--tip", "tool0", "--point", "tool0", "--duration", "0.05"]
    assert cli.main([*args, "--controllers", "paper,ibvs"]) == 0
    assert (
        seen["sampling"].control_rate_hz == cli.compare.COMPARE_CONTROL_RATE_HZ and seen["duration"] == 0.05
    )
    out = capsys.readouterr().out
    assert "| paper |" in out and "| ibvs |" in out


def test_a_users_arm_behind_a_camera_sensor(tmp_path, capsys):
    """--camera-rate HZ [--latency-frames K]: the scenario scenario_for gives behind that camera
    (1 kHz control, 16-bit encoders), bit for bit; compare keeps its own control rate."""
    urdf = str(avservo.data_path("ur5.urdf"))
    own = ["--urdf", urdf, "--tip", "tool0", "--point", "tool0", "--duration", "0.2"]
    assert (
        cli.main(
            [
                "run",
                *own,
                "--camera-rate",
                "30",
                "--latency-frames",
                "2",
                "--no-figures",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    cam = avservo.CameraSensor(rate_hz=30.0, latency_frames=2.0)
    smp = avservo.Sampling(control_rate_hz=1000.0, encoders=avservo.Encoders(), camera=cam)
    chain = avservo.SerialChain.from_urdf(urdf, tip_link="tool0")
    want = avservo.simulate(avservo.scenario_for(chain, ["tool0"], duration=0.2, sampling=smp))
    with np.load(tmp_path / "ur5-scenario.npz") as z:
        np.testing.assert_array_equal(z["x"], want.x)
    capsys.readouterr()
    # the options belong to the user's own arm, and the latency to the camera
    assert cli.main(["run", *own, "--latency-frames", "2", "--no-figures"]) == 2
    assert "--latency-frames: only with --camera-rate" in capsys.readouterr().err
    assert cli.main(["run", "ur5", "--camera-rate", "60", "--no-figures"]) == 2
    assert "--camera-rate: only with --urdf or --mjcf" in capsys.readouterr().err


def test_run_a_users_mjcf(tmp_path, capsys):
    pytest.importorskip("mujoco")
    from avservo.plants.mujoco import mjcf_chain

    chain = avservo.SerialChain.from_urdf(avservo.data_path("ur5.urdf"), tip_link="tool0")
    xml = tmp_path / "arm.xml"
    xml.write_text(mjcf_chain(chain))
    args = [
        "run",
        "--mjcf",
        str(xml),
        "--tip",
        "wrist_3_link",
        "--point",
        "wrist_3_link",
        "--duration",
        "0.05",
    ]
    assert cli.main(args) == 0
    assert "1 feature point, continuous time" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, word",
    [
        (["run"], "expected NAME or --urdf"),
        (["run", "ur5", "--urdf", "a.urdf"], "not both"),
        (["run", "--urdf", "a.urdf", "--point", "tool0"], "--tip"),
        (["run", "--urdf", "a.urdf", "--tip", "tool0"], "--point"),
        (["run", "--urdf", "missing.urdf", "--tip", "tool0", "--point", "tool0"], "no such file"),
        (["run", "ur5", "--tip", "tool0"], "--tip: only with --urdf"),
        (["run", "--urdf", "a.urdf", "--mjcf", "a.xml"], "not allowed with"),
        (["compare", "--urdf", "x.urdf", "--tip", "t"], "--point"),
    ],
)
def test_own_arm_usage_errors_exit_2(tmp_path, monkeypatch, capsys, args, word):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.urdf").write_bytes(Path(avservo.data_path("ur5.urdf")).read_bytes())
    assert cli.main(args) == 2
    assert word in capsys.readouterr().err


def test_a_wrong_frame_names_the_field(tmp_path, capsys):
    urdf = str(avservo.data_path("ur5.urdf"))
    assert cli.main(["run", "--urdf", urdf, "--tip", "tool0", "--point", "nope"]) == 2
    assert "nope" in capsys.readouterr().err

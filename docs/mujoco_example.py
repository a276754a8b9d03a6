"""The paper's controller on two plants: avservo's own sampled-data plant and MuJoCo.

Runs the paper scenario for 20 s at 2 kHz with ideal sensors (``avservo.Sampling()``: zero-order
hold, our RK4 at T/2) on avservo's plant and on the MuJoCo model of ``avservo.plants.mujoco``
(MuJoCo's RK4 at T/2 and T), and writes ``docs/mujoco_agreement.png``: the image error of both
runs and the joint-space disagreement max_i |q_mujoco,i - q_ours,i| against time, log scales;
and ``docs/camera_view.png`` beside it: what MuJoCo's camera sees at t = 2.5 s of the MuJoCo run
(``avservo.plot.camera_view``; needs an OpenGL backend, ``MUJOCO_GL=egl``).

    MUJOCO_GL=egl python docs/mujoco_example.py [OUT.png]
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import avservo  # noqa: E402
from avservo.plot import PALETTE, camera_view  # noqa: E402

OUT = Path(__file__).with_name("mujoco_agreement.png")


def main(out: str | Path = OUT) -> None:
    sc = avservo.paper_scenario()
    sc.duration = 20.0
    sc.sampling = avservo.Sampling()
    ours = avservo.simulate(sc)
    mj = {}
    for k in (2, 1):  # MuJoCo's timestep T / k
        sk = sc.copy()
        sk.sampling.substeps = k
        mj[k] = avservo.simulate(sk, plant="mujoco")

    fig, (a0, a1) = plt.subplots(2, 1, figsize=(8, 7), sharex=True, layout="constrained")
    a0.semilogy(ours.t, ours.image_error, lw=2.5, color=PALETTE[0], label="avservo plant (RK4, $T/2$)")
    a0.semilogy(mj[2].t, mj[2].image_error, "--", lw=1.2, color=PALETTE[1], label="MuJoCo plant (RK4, $T/2$)")
    a0.axhline(1.0, color="0.5", lw=0.8, ls=":", label="1 px")
    a0.set_ylabel("image error $|x - x_d|$ (px)")
    a0.legend(loc="upper right")
    a0.grid(True, which="both", alpha=0.3)
    tiny = np.finfo(float).tiny
    for k, label, c in ((1, "MuJoCo at $T$ vs ours at $T/2$", 3), (2, "MuJoCo at $T/2$ vs ours at $T/2$", 2)):
        dq = np.abs(mj[k].q - ours.q).max(axis=1)
        a1.semilogy(mj[k].t, np.maximum(dq, tiny), lw=0.8, color=PALETTE[c],
                    label=f"{label} (max {dq.max():.1e} rad)")  # fmt: skip
    a1.set_ylim(1e-18, 1e-10)
    a1.set_xlabel("time $t$ (s)")
    a1.set_ylabel(r"$\max_i\,|q_{\mathrm{MuJoCo},i} - q_{\mathrm{ours},i}|$ (rad)")
    a1.legend(loc="upper left")
    a1.grid(True, which="both", alpha=0.3)
    fig.suptitle("Paper scenario, 2 kHz sampled-data control: avservo plant vs MuJoCo plant")
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")
    view = Path(out).with_name("camera_view.png")
    camera_view(mj[2], 2.5).savefig(view, dpi=120)
    print(f"wrote {view}")
    for k in (2, 1):
        print(f"MuJoCo timestep T/{k}: max |dq| = {np.abs(mj[k].q - ours.q).max():.2e} rad")
    print(f"image error after 0.5 s: ours {ours.image_error[ours.t >= 0.5].max():.3f} px, "
          f"MuJoCo {mj[2].image_error[mj[2].t >= 0.5].max():.3f} px")  # fmt: skip


if __name__ == "__main__":
    main(*sys.argv[1:])

"""What the gain design reads of the loop a scenario will run: :class:`LoopTiming`
(:func:`loop_timing`), the control period, the camera's rate, latency, filter and noise, the
encoders' filter and the actuators' limits."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _convert as cv
from .._strict import strict

__all__ = ["DESIGN_RATE_HZ", "LoopTiming", "loop_timing"]

#: The control rate (Hz) a continuous-time scenario's gains are designed for: the rate of the
#: controller that will run them (a real arm's loop, or the sampled-data loop), not dt.
DESIGN_RATE_HZ = 1000.0


# ------------------------------------------------------------------------------- the design


@strict
@dataclasses.dataclass(frozen=True)
class LoopTiming:
    """What the design reads of the loop a scenario will run (all from ``scenario.sampling``,
    or, for the continuous-time loop, the reference controller of :data:`DESIGN_RATE_HZ` with
    ideal sensors): the control ``period`` T (s), the plant's integration step ``plant_step``
    (s), the camera's frame ``rate`` (Hz, None for exact measurements at every update), its
    ``latency`` (s) and velocity filter ``camera_cutoff`` (Hz), the encoders' velocity filter
    ``encoder_cutoff`` (Hz, None without encoders), the actuators' ``max_torque`` (N m, n, or
    None) and the image feedback's delay ``image_delay`` (s): latency, half a frame (the hold)
    and half a control period (the torque's hold)."""

    period: float
    plant_step: float
    sampled: bool
    rate: float | None
    latency: float
    camera_cutoff: float
    encoder_cutoff: float | None
    max_torque: NDArray[np.float64] | None
    noise_px: float | None = None

    @property
    def image_delay(self) -> float:
        d = 0.5 * self.period
        if self.rate is not None:
            d += self.latency + 0.5 / self.rate
        return d

    def describe(self) -> str:
        out = f"a {1.0 / self.period:g} Hz controller"
        if not self.sampled:
            out += f" (the reference rate for the continuous-time loop, RK4 at dt = {self.plant_step:g} s)"
        if self.rate is not None:
            out += (
                f" behind a {self.rate:g} frames/s camera with {self.latency * 1e3:.3g} ms of latency"
                f" and its velocity filtered at {self.camera_cutoff:g} Hz"
            )
        if self.encoder_cutoff is not None:
            out += f", encoders filtered at {self.encoder_cutoff:g} Hz"
        return out


def loop_timing(sc: Any, n: int) -> LoopTiming:
    """The :class:`LoopTiming` of scenario ``sc`` (a robot of ``n`` joints)."""
    smp = sc.sampling
    if smp is None:
        dt = cv.scalar(sc.dt, "dt", positive=True)
        return LoopTiming(1.0 / DESIGN_RATE_HZ, dt, False, None, 0.0, math.inf, None, None)
    core = smp._to_core()
    period = 1.0 / float(core["control_rate_hz"])
    cam = core["camera"]
    enc = core["encoders"]
    lim = np.asarray(core["max_torque"], dtype=float).reshape(-1)
    if lim.size not in (1, n):  # the run's own refusal, before the design reads the limits
        raise cv._fail(
            "sampling.actuators.max_torque",
            f"one number or {n} (one per joint), each > 0 (inf for no limit)",
            lim.tolist(),
            f"{lim.size} numbers",
        )
    lim = np.broadcast_to(lim, (n,)).copy()
    return LoopTiming(
        period=period,
        plant_step=period / int(core["substeps"]),
        sampled=True,
        rate=None if cam is None else float(cam["rate_hz"]),
        latency=0.0 if cam is None else float(cam["latency"]),
        camera_cutoff=math.inf if cam is None else float(cam["velocity_cutoff_hz"]),
        encoder_cutoff=None if enc is None else float(enc["velocity_cutoff_hz"]),
        max_torque=None if np.all(np.isinf(lim)) else lim,
        noise_px=None if cam is None else float(cam["noise_px"]),
    )

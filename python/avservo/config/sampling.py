"""Sampled-data mode: a controller running at its own rate behind real sensors and actuators.

Set ``scenario.sampling = avservo.Sampling(...)`` to run a scenario this way (``None``, the
default, is the continuous-time loop the paper analyses). Then:

- the controller runs every 1 / ``control_rate_hz`` seconds and its torque is held between
  updates (zero-order hold); the paper's controller advances its estimates over each period
  by one explicit Euler step of (21)-(23), with the measurement held, then clips theta_z_hat;
- the plant is integrated with RK4 at ``substeps`` steps per control period;
- ``camera``: ``None`` measures x and the true xdot exactly at each update; a
  :class:`CameraSensor` exposes frames at its own rate (on the plant's integration grid),
  delivers them ``latency`` seconds later with Gaussian pixel noise and quantisation, holds the
  last frame, and estimates xdot by a first-order low-pass of the frame differences
  (cut-off ``velocity_cutoff_hz``; ``inf`` for the raw difference). The camera is taken to have
  been running before t = 0 with the robot at rest, so a frame is held from the start; an
  :class:`avservo.RenderedCamera` has the same timing, its frames detected in rendered images
  (:mod:`avservo.vision`);
- ``encoders``: ``None`` measures q, qd exactly; :class:`Encoders` quantise q to
  ``resolution`` and estimate qd the same way at the control rate (starting from 0);
- ``actuators``: torque saturation and rate limits; results report the fraction of control
  periods in which each joint's command was clipped (``SimResult.saturation``);
- all noise comes from a generator seeded with ``seed``: the same seed gives the same run.

Where the camera cannot see a point: a point whose true depth is no longer positive (it went
behind the camera) stops the run, in either loop, with an :class:`avservo.DivergenceError`
naming the point, at the start of the step it happened in. The image plane of these camera
models has no edge: a point outside a real sensor's pixel area is still measured (the camera
models the projection (2), not a detector).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import _convert as cv
from .. import ranges as rg
from .._strict import strict
from .timing import DEFAULT_LATENCY, _cutoff, _timing

__all__ = ["Actuators", "CameraSensor", "Encoders", "Sampling"]


@strict
@dataclass
class CameraSensor:
    """A camera at ``rate_hz`` frames per second, delivering each frame ``latency`` seconds
    after exposure (or ``latency_frames`` frames; a latency given both ways must agree), with
    Gaussian noise of ``noise_px`` px per coordinate and quantisation to ``quantization_px``
    (0: none)."""

    rate_hz: float = 60.0
    latency: float = DEFAULT_LATENCY
    noise_px: float = 0.3
    quantization_px: float = 0.0
    velocity_cutoff_hz: float = 15.0
    latency_frames: float | None = None

    def _to_core(self, prefix: str = "sampling.camera") -> dict[str, Any]:
        return {
            **_timing(self, prefix),
            "noise_px": cv.scalar(self.noise_px, f"{prefix}.noise_px", nonneg=True, within=rg.PIXEL_SIZE),
            "quantization_px": cv.scalar(
                self.quantization_px, f"{prefix}.quantization_px", nonneg=True, within=rg.PIXEL_SIZE
            ),
        }


@strict
@dataclass
class Encoders:
    """Joint encoders: angles quantised to ``resolution`` rad (0: none); joint velocities from
    filtered differences at the control rate."""

    resolution: float = 2 * math.pi / 2**16
    velocity_cutoff_hz: float = 200.0

    def _to_core(self, prefix: str = "sampling.encoders") -> dict[str, Any]:
        return {
            "resolution": cv.scalar(
                self.resolution, f"{prefix}.resolution", nonneg=True, within=rg.RESOLUTION
            ),
            "velocity_cutoff_hz": _cutoff(self.velocity_cutoff_hz, f"{prefix}.velocity_cutoff_hz"),
        }


@strict
@dataclass
class Actuators:
    """Per-joint torque limits |u_i| <= max_torque_i (N m) and rate limits |du_i/dt| <=
    max_rate_i (N m/s): one number for every joint, or one per joint of the scenario's robot;
    ``inf`` means no limit."""

    max_torque: Any = math.inf
    max_rate: Any = math.inf

    def _to_core(self, prefix: str = "sampling.actuators") -> dict[str, Any]:
        def vec(v: Any, name: str) -> list[float]:
            # one number for every joint, or one per joint (the core checks the count against
            # the scenario's robot)
            expected = "a number, or one number per joint, each > 0 (inf for no limit)"
            one = np.ndim(cv.real(v, f"{prefix}.{name}", expected)) == 0
            return cv.vector(
                v,
                1 if one else None,
                f"{prefix}.{name}",
                positive=True,
                inf_ok=True,
                broadcast=True,
                expected=expected,
                within=rg.TORQUE,
            )

        return {"max_torque": vec(self.max_torque, "max_torque"), "max_rate": vec(self.max_rate, "max_rate")}

    @classmethod
    def from_robot(cls, robot: Any, default: float | None = None, max_rate: Any = math.inf) -> Actuators:
        """Actuators with the per-joint torque limits the model gives (:attr:`Joint.effort`, N m)
        of ``robot`` (an :class:`avservo.SerialChain`, or a chain scenario: its plant's robot).
        A joint without one raises :class:`avservo.ConfigError` naming
        ``robot.joints[i].effort``, unless ``default`` (N m, ``inf`` for no limit) is given.
        ``max_rate`` as in the constructor (models carry no torque rate limit). The joints'
        velocity limits are no torque limits and are not applied: check a run against them with
        :func:`avservo.limits.check` (see docs/limits.md)."""
        from ..models.limits import torque_limits

        return cls(max_torque=torque_limits(robot, default), max_rate=max_rate)


@strict
@dataclass
class Sampling:
    """The sampled-data loop: control rate, plant substeps, sensors, actuators, noise seed."""

    control_rate_hz: float = 2000.0
    substeps: int = 2
    camera: Any = None  # None, a CameraSensor or an avservo.RenderedCamera
    encoders: Encoders | None = None
    actuators: Actuators | None = None
    seed: int = 0

    def _to_core(self, prefix: str = "sampling") -> dict[str, Any]:
        sub = cv.integer(self.substeps, f"{prefix}.substeps", lo=1, hi=10_000)
        seed = cv.integer(
            self.seed, f"{prefix}.seed", lo=0, hi=2**64 - 1, expected="an integer in [0, 2**64)"
        )
        from .rendered import RenderedCamera

        for name, cls in (("camera", CameraSensor), ("encoders", Encoders), ("actuators", Actuators)):
            v = getattr(self, name)
            if name == "camera" and isinstance(v, RenderedCamera):
                continue
            if v is not None and not isinstance(v, cls):
                what = "an avservo.CameraSensor or avservo.RenderedCamera" if name == "camera" else ""
                raise cv._fail(f"{prefix}.{name}", f"None or {what or 'an avservo.' + cls.__name__}", v)
        act = (self.actuators or Actuators())._to_core(f"{prefix}.actuators")
        control = cv.scalar(self.control_rate_hz, f"{prefix}.control_rate_hz", positive=True, within=rg.RATE)
        if self.camera is not None:  # frames on the plant's grid: at most one per step
            fld = f"{prefix}.camera.rate_hz"
            rate = cv.scalar(self.camera.rate_hz, fld, positive=True, within=rg.RATE)
            if rate > control * sub * (1 + 1e-9):
                expected = (
                    f"at most one frame per integration step: rate_hz <= {control * sub:.6f} Hz (control "
                    "rate x substeps); raise sampling.substeps or lower the frame rate"
                )
                raise cv._fail(fld, expected, self.camera.rate_hz)
        return {
            "control_rate_hz": control,
            "substeps": sub,
            "camera": None if self.camera is None else self.camera._to_core(f"{prefix}.camera"),
            "encoders": None if self.encoders is None else self.encoders._to_core(f"{prefix}.encoders"),
            "max_torque": act["max_torque"],
            "max_torque_rate": act["max_rate"],
            "seed": seed,
        }

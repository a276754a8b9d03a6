"""The recorded arrays of a run."""

from __future__ import annotations

from dataclasses import dataclass, field
from os import PathLike
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .camera import THETA_K_NAMES, THETA_Z_NAMES
from .robot import THETA_D_NAMES

__all__ = ["SimResult", "ARRAY_FIELDS", "SAMPLED_FIELDS"]

#: Array fields of sampled-data runs (None in the continuous-time mode).
SAMPLED_FIELDS = ("x_meas", "xdot_meas", "q_meas", "qd_meas", "u_cmd", "saturation")

#: The array fields of SimResult, in order (time along axis 0).
ARRAY_FIELDS = (
    "t", "q", "qd", "x", "xdot", "x_d", "xd_d", "u",
    "theta_d", "theta_k", "theta_z", "z", "z_hat", "lyapunov",
)  # fmt: skip


@dataclass(eq=False)
class SimResult:
    """One row per recorded step t_k = k dt, from the state at t_k.

    Shapes (N rows): ``t`` (N,) s; ``q``, ``qd`` (N, 3) rad, rad/s; ``x``, ``x_d`` (N, 2) px
    (actual and desired image point); ``xdot``, ``xd_d`` (N, 2) px/s; ``u`` (N, 3) N m;
    estimates ``theta_d`` (N, 10), ``theta_k`` (N, 6), ``theta_z`` (N, 3); ``z``, ``z_hat`` (N,)
    true and estimated depth, m; ``lyapunov`` (N,) the function V of (26).
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    x: NDArray[np.float64]
    xdot: NDArray[np.float64]
    x_d: NDArray[np.float64]
    xd_d: NDArray[np.float64]
    u: NDArray[np.float64]
    theta_d: NDArray[np.float64]
    theta_k: NDArray[np.float64]
    theta_z: NDArray[np.float64]
    z: NDArray[np.float64]
    z_hat: NDArray[np.float64]
    lyapunov: NDArray[np.float64]
    # --- sampled-data runs only (None in the continuous-time mode) ---
    #: What the controller measured: image point (px), its velocity estimate (px/s), q, qd.
    x_meas: NDArray[np.float64] | None = None
    xdot_meas: NDArray[np.float64] | None = None
    q_meas: NDArray[np.float64] | None = None
    qd_meas: NDArray[np.float64] | None = None
    #: Commanded torque before the actuator limits (``u`` is the applied one).
    u_cmd: NDArray[np.float64] | None = None
    #: Fraction of control periods in which each joint's command was clipped, shape (3,).
    saturation: NDArray[np.float64] | None = None
    #: Which controller produced the run ("paper" unless a baseline was run).
    controller: str = "paper"
    #: The scenario that was run (a copy).
    scenario: Any = None
    #: Wall-clock time of the run (s), including conversion to numpy arrays.
    wall_time: float = float("nan")
    #: True parameter vectors theta_d, theta_k, theta_z (for plots of the estimates).
    truth: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    #: Labels of the parameters, by the same keys as ``truth``.
    parameter_names: dict[str, list[str]] = field(
        default_factory=lambda: {
            "theta_d": list(THETA_D_NAMES),
            "theta_k": list(THETA_K_NAMES),
            "theta_z": list(THETA_Z_NAMES),
        }
    )

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def image_error(self) -> NDArray[np.float64]:
        """|x - x_d| (px) at every recorded step."""
        return np.linalg.norm(self.x - self.x_d, axis=1)

    def arrays(self) -> dict[str, NDArray[np.float64]]:
        """The array fields by name (with the sampled-data ones when present). For a controller
        without estimates (a baseline), theta_* have zero columns and lyapunov is empty."""
        out = {name: getattr(self, name) for name in ARRAY_FIELDS}
        out.update({n: getattr(self, n) for n in SAMPLED_FIELDS if getattr(self, n) is not None})
        return out

    def summary(self) -> dict[str, float]:
        """Final and peak image error (px), peak error from t = 0.5 s on, peak |u| (N m),
        wall time (s)."""
        e = self.image_error
        late = e[self.t >= 0.5]
        return {
            "final_error_px": float(e[-1]) if len(e) else float("nan"),
            "peak_error_px": float(e.max()) if len(e) else float("nan"),
            "peak_error_after_0.5s_px": float(late.max()) if len(late) else float("nan"),
            "peak_torque_Nm": float(np.abs(self.u).max()) if len(e) else float("nan"),
            "wall_time_s": float(self.wall_time),
            **(
                {f"saturation_joint{i + 1}": float(v) for i, v in enumerate(self.saturation)}
                if self.saturation is not None
                else {}
            ),
        }

    def save_npz(self, path: str | PathLike[str]) -> None:
        """Writes every array field (and the true parameters as ``true_theta_*``) to an .npz."""
        extra = {f"true_{k}": v for k, v in self.truth.items()}
        np.savez(path, **self.arrays(), **extra)

    def __eq__(self, other: object) -> bool:
        """Bitwise equality of every array field."""
        if not isinstance(other, SimResult):
            return NotImplemented
        a, b = self.arrays(), other.arrays()
        return a.keys() == b.keys() and all(
            a[k].shape == b[k].shape and np.array_equal(a[k], b[k], equal_nan=True) for k in a
        )

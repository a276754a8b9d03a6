"""The recorded arrays of a run: one :class:`SimResult` layout for every scenario."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from os import PathLike
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:  # pragma: no cover
    from .learning import Excitation, Prediction

__all__ = ["SimResult", "ARRAY_FIELDS", "SAMPLED_FIELDS", "IMAGE_FIELDS"]

#: Array fields of sampled-data runs (None in the continuous-time mode).
SAMPLED_FIELDS = ("x_meas", "xdot_meas", "q_meas", "qd_meas", "u_cmd", "saturation", "x_pred", "xdot_pred")

#: The array fields of SimResult, in order (time along axis 0).
ARRAY_FIELDS = (
    "t", "q", "qd", "x", "xdot", "x_d", "xd_d", "u", "z", "z_hat", "s",
    "theta_d", "theta_k", "theta_z", "lyapunov",
)  # fmt: skip

#: The image arrays, (T, m, 2) for m feature points.
IMAGE_FIELDS = ("x", "xdot", "x_d", "xd_d", "x_meas", "xdot_meas", "x_pred", "xdot_pred")

_PARAMS = ("theta_d", "theta_k", "theta_z")


def _finite_or_none(v: Any) -> float | None:
    """A summary entry: a finite float, or None (undefined, or not finite)."""
    if v is None:
        return None
    f = float(v)
    return f if np.isfinite(f) else None


@dataclass(eq=False, repr=False)
class SimResult:
    """One row per recorded step (T rows; n joints, m feature points; m = 1 on the paper's arm).

    Shapes: ``t`` (T,) s; ``q``, ``qd`` (T, n) rad, rad/s; ``x``, ``x_d`` (T, m, 2) px (actual
    and desired image points); ``xdot``, ``xd_d`` (T, m, 2) px/s; ``u`` (T, n) N m (the applied
    torque); ``z``, ``z_hat`` (T, m) true and estimated depths, m; ``s`` (T, n) the sliding
    vector (15)/(37); the estimates ``theta_d``, ``theta_k``, ``theta_z`` (T, p) (zero columns
    for a controller without estimates); ``lyapunov`` (T,) the function V of (26)/(46) (empty
    for a controller without estimates).

    The image arrays are (T, m, 2) for every scenario, also for the paper's one point:
    ``res.x[:, 0]`` is its (T, 2) path. ``image_error`` (T,) is the worst point's pixel error
    at every row, ``point_errors`` (T, m) every point's.
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    x: NDArray[np.float64]
    xdot: NDArray[np.float64]
    x_d: NDArray[np.float64]
    xd_d: NDArray[np.float64]
    u: NDArray[np.float64]
    z: NDArray[np.float64]
    z_hat: NDArray[np.float64]
    s: NDArray[np.float64]
    theta_d: NDArray[np.float64]
    theta_k: NDArray[np.float64]
    theta_z: NDArray[np.float64]
    lyapunov: NDArray[np.float64]
    # --- sampled-data runs only (None in the continuous-time mode), one row per control update ---
    #: What the controller measured: image points (T, m, 2) px, their velocity estimate (px/s),
    #: q, qd (T, n).
    x_meas: NDArray[np.float64] | None = None
    xdot_meas: NDArray[np.float64] | None = None
    q_meas: NDArray[np.float64] | None = None
    qd_meas: NDArray[np.float64] | None = None
    #: Commanded torque before the actuator limits (``u`` is the applied one).
    u_cmd: NDArray[np.float64] | None = None
    #: Fraction of control periods in which each joint's command was clipped, shape (n,).
    saturation: NDArray[np.float64] | None = None
    #: With ``gains.image_prediction = "encoders"`` behind a camera: the image (T, m, 2) px and
    #: velocity (px/s) the control law used, the held frame carried to each control instant
    #: by the encoders (None otherwise; ``x_meas`` stays the camera's frame).
    x_pred: NDArray[np.float64] | None = None
    xdot_pred: NDArray[np.float64] | None = None
    #: Which controller produced the run ("paper" unless a variant or a baseline was run).
    controller: str = "paper"
    #: Which plant ran: "avservo" (its own), "mujoco (rebuilt)" (the MuJoCo model rebuilt from
    #: the scenario), "mujoco (FILE.xml)" or "mujoco (MJCF)" (the MJCF a chain was read from, or
    #: the file given as ``plant``), "mujoco (MjModel)" (a model given as ``plant``).
    plant: str = "avservo"
    #: The scenario that was run (a copy).
    scenario: Any = None
    #: Wall-clock time of the run (s), including conversion to numpy arrays.
    wall_time: float = float("nan")
    #: True parameter vectors theta_d, theta_k, theta_z (for plots of the estimates).
    truth: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    #: Labels of the parameters by the keys of ``truth``; ``"quantities"``: the uncertain
    #: quantities of a chain scenario (empty for the paper's arm).
    parameter_names: dict[str, list[str]] = field(default_factory=dict)
    #: The initial estimates, by the keys of ``truth``.
    initial: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    #: The projection bounds (24)/(43) of theta_z.
    theta_z_min: NDArray[np.float64] | None = None
    theta_z_max: NDArray[np.float64] | None = None
    #: Behind an :class:`avservo.RenderedCamera`: the :class:`avservo.vision.DetectionLog` of
    #: every frame (true and detected pixels, found or not); None otherwise.
    detections: Any = None

    @classmethod
    def _from_arrays(
        cls,
        d: Mapping[str, Any],
        sc: Any,
        wall: float,
        controller: str = "paper",
        info: Any = None,
        plant: str = "avservo",
    ) -> SimResult:
        """From the core's record dict (continuous or sampled, any m) and the scenario run.
        ``info``: the parameterisation (names, initial and true values, bounds) when ``d`` does
        not carry it (the paper's arm: ``sc.info()``)."""
        t = np.asarray(d["t"], dtype=float)
        rows, m = len(t), sc.n_points
        arrays: dict[str, Any] = {}
        for k in ARRAY_FIELDS:
            if k not in d:
                continue
            a = np.asarray(d[k], dtype=float)
            if k in IMAGE_FIELDS:
                a = a.reshape(rows, m, 2)
            elif k in ("z", "z_hat"):
                a = a.reshape(rows, m)
            arrays[k] = a
        sampled = {}
        for k in SAMPLED_FIELDS:
            if k in d:
                a = np.asarray(d[k], dtype=float)
                sampled[k] = a.reshape(rows, m, 2) if k in IMAGE_FIELDS else a
        src = d if "theta_d_true" in d else (info if info is not None else sc.info())

        def vec(key: str) -> NDArray[np.float64]:
            return np.asarray(src.get(key, []), dtype=float)

        names = {k: [str(v) for v in src.get(f"{k}_names", [])] for k in _PARAMS}
        names["quantities"] = [str(v) for v in src.get("quantity_names", [])]
        return cls(
            **arrays,
            **sampled,
            controller=controller,
            plant=plant,
            scenario=sc,
            wall_time=wall,
            truth={k: vec(f"{k}_true") for k in _PARAMS},
            parameter_names=names,
            initial={k: vec(f"{k}0") for k in _PARAMS},
            theta_z_min=vec("theta_z_min") if "theta_z_min" in src else None,
            theta_z_max=vec("theta_z_max") if "theta_z_max" in src else None,
        )

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def n_points(self) -> int:
        """The number of feature points m."""
        return int(self.x.shape[1])

    @property
    def name(self) -> str:
        """The scenario's name."""
        return str(getattr(self.scenario, "name", "") or "")

    @property
    def point_errors(self) -> NDArray[np.float64]:
        """|x_i - x_d,i| (T, m) (px): every point's pixel distance from its desired one."""
        return np.linalg.norm(self.x - self.x_d, axis=2)

    @property
    def image_error(self) -> NDArray[np.float64]:
        """The worst point's pixel error (T,) (px): max over the points of :attr:`point_errors`."""
        e = self.point_errors
        return e.max(axis=1) if e.shape[1] else np.zeros(len(self))

    def max_error_after(self, t: float) -> NDArray[np.float64]:
        """Largest image error (m,) (px) of every point over the rows with time >= t (NaN if
        there are none)."""
        e = self.point_errors[self.t >= t]
        if not len(e):
            return np.full(self.n_points, np.nan)
        return e.max(axis=0)

    def lyapunov_increase(self) -> float:
        """The largest increase V(t_k+1) - V(t_k) relative to max(V(0), tiny) (<= 0 when V never
        increases; 0 for a controller without V)."""
        v = self.lyapunov
        if len(v) < 2:
            return 0.0
        return float(np.diff(v).max() / max(abs(float(v[0])), 1e-300))

    def arrays(self) -> dict[str, NDArray[np.float64]]:
        """The array fields by name (with the sampled-data ones when present)."""
        out = {name: getattr(self, name) for name in ARRAY_FIELDS}
        out.update({n: getattr(self, n) for n in SAMPLED_FIELDS if getattr(self, n) is not None})
        return out

    def prediction(self) -> Prediction | None:
        """What the estimates predict wrongly along the run: the dynamics error ``Y_d
        theta_d_hat - Y_d theta_d`` (T, n) N m, the depth error ``z_hat - z`` (T, m) m and the
        relative image-Jacobian error (T, m) of every point, with their start and end values,
        as an :class:`avservo.learning.Prediction` (definitions: :mod:`avservo.learning`).

        Computed on each call from the recorded rows and ``scenario`` (the controller's tracker
        re-evaluated at every row, the truth from the scenario's plant model). None for a
        controller without estimates (a baseline: IBVS, computed torque) and for a result
        without its scenario. A run without adaptation (``"no_adaptation"``, and the depth of
        ``"fixed_depth"``) has constant estimates whose errors are reported all the same.
        """
        from .learning import prediction

        return prediction(self)

    def excitation(
        self, weight: Mapping[str, Any] | None = None, rtol: float | None = None
    ) -> dict[str, Excitation] | None:
        """How well the run's path excites each set of parameters: a dict of
        :class:`avservo.learning.Excitation` by ``"theta_d"``, ``"theta_k"``, ``"theta_z"`` and
        ``"image"`` (theta_k and theta_z together, the regressor ``[Y_k, -Y_z(q, xdot)]`` of
        (28)/(48)), each with the Gram matrix per unit time ``(1 / duration) integral Y' W Y
        dt`` of its regressor over the recorded rows, its singular values, its numerical rank
        at relative tolerance ``rtol`` (default :data:`avservo.learning.DEFAULT_RTOL`, 1e-6 of
        the largest), the condition number of the excited part, and the parameters (by name)
        that lie mostly in the unexcited directions. Definitions: :mod:`avservo.learning`.

        ``weight``: None (W = I) or a dict with ``"theta_d"``, an n x n weight for Y_d, and/or
        ``"image"``, a 2m x 2m weight for the image regressors (each symmetric positive
        semidefinite, constant or one per row: T x n x n, T x 2m x 2m). None for a controller
        without estimates and for a result without its scenario.
        """
        from .learning import DEFAULT_RTOL, excitation

        return excitation(self, weight, DEFAULT_RTOL if rtol is None else rtol)

    def summary(self) -> dict[str, float | None]:
        """The numbers a run is judged by, every one finite or None where it is undefined:

        - ``final_error_px``, ``peak_error_px``: the worst point's image error at the last row
          and its peak (None without rows);
        - ``peak_error_after_0.5s_px``: its peak from t = 0.5 s on (None for a run that ends
          before 0.5 s);
        - ``peak_torque_Nm``: the peak |u| (None without rows);
        - ``V_max_relative_increase``: see :meth:`lyapunov_increase`;
        - ``wall_time_s`` (None when unknown);
        - in the sampled-data mode, ``saturation_joint{i}``: the fraction of control periods in
          which joint i's command was clipped;
        - what the estimates learnt (:meth:`prediction`): ``dynamics_error_start_Nm`` /
          ``_end_Nm``, ``depth_error_start_m`` / ``_end_m``, ``jacobian_error_start`` /
          ``_end``: the RMS over the run of the prediction errors of the first and of the last
          row's estimates, judged on the same rows (None for a controller without estimates).

        The batch summaries (:data:`avservo.SUMMARY_FIELDS`, :func:`avservo.summarize_many`)
        keep no arrays and do not carry the prediction errors: they are here, in the summary of
        a full run.
        """
        from .learning import PREDICTION_SUMMARY_KEYS

        e = self.image_error
        late = e[self.t >= 0.5]
        pred = self.prediction()
        out: dict[str, Any] = {
            "final_error_px": e[-1] if len(e) else None,
            "peak_error_px": e.max() if len(e) else None,
            "peak_error_after_0.5s_px": late.max() if len(late) else None,
            "peak_torque_Nm": np.abs(self.u).max() if len(e) and self.u.size else None,
            "V_max_relative_increase": self.lyapunov_increase(),
            "wall_time_s": self.wall_time,
            **(
                {f"saturation_joint{i + 1}": v for i, v in enumerate(self.saturation)}
                if self.saturation is not None
                else {}
            ),
            **(pred.summary() if pred is not None else dict.fromkeys(PREDICTION_SUMMARY_KEYS)),
        }
        return {k: _finite_or_none(v) for k, v in out.items()}

    def save_npz(self, path: str | PathLike[str]) -> None:
        """Writes every array field, the true parameters (``true_theta_*``) and the initial
        estimates (``theta_*0``) to an .npz."""
        extra = {f"true_{k}": v for k, v in self.truth.items()}
        extra.update({f"{k}0": v for k, v in self.initial.items()})
        np.savez(path, **self.arrays(), **extra)

    def __eq__(self, other: object) -> bool:
        """Bitwise equality of every array field."""
        if not isinstance(other, SimResult):
            return NotImplemented
        a, b = self.arrays(), other.arrays()
        return a.keys() == b.keys() and all(
            a[k].shape == b[k].shape and np.array_equal(a[k], b[k], equal_nan=True) for k in a
        )

    def __repr__(self) -> str:
        n = len(self)
        span = f"t = {self.t[0]:g}..{self.t[-1]:g} s" if n else "empty"
        fin = ", ".join(f"{v:.3g}" for v in self.point_errors[-1]) if n else ""
        dims = f"n={self.q.shape[1] if self.q.ndim == 2 else 0}, m={self.n_points}"
        sizes = ", ".join(f"{k} {getattr(self, k).shape[-1]}" for k in _PARAMS)
        on = "" if self.plant == "avservo" else f" on {self.plant}"
        return (
            f"SimResult({self.name!r}, {self.controller}{on}: {n} rows, {span}, {dims}, {sizes}; "
            f"final image error [{fin}] px; wall {self.wall_time:.3g} s)"
        )

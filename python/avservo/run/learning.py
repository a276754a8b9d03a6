"""What a run's estimates learn: the prediction errors that the paper's analysis bounds, and the
excitation of the run's path. Reached through :meth:`avservo.SimResult.prediction` and
:meth:`avservo.SimResult.excitation`; :meth:`avservo.SimResult.summary` carries the start and
end values.

Both are computed after the run from its recorded rows and the scenario it ran (the result's
``scenario``): at every row the controller's own tracker is evaluated again at what the
controller measured and the estimates it used there, which reproduces its reference velocity
qd_r (13)/(36) and its derivative qdd_r (14) (the recorded ``s = qd - qd_r`` is reproduced to
rounding). The controller itself never reads the plant's parameters; only this report, after
the run, compares its predictions with the plant's model:

- **dynamics error** ``Y_d theta_d_hat - Y_d theta_d`` (N m per joint, (19)/(39)): what the
  control law (20)/(40) compensates, ``Y_d(q, qd, qd_r, qdd_r) theta_d_hat`` at the
  controller's measurement, minus what the same reference needed, ``M(q) qdd_r + C(q, qd)
  qd_r + g(q)`` of the scenario's plant at its true state (a chain adds its viscous friction
  ``F qd_r``, as its regressor does). It is ``Y_d (theta_d_hat - theta_d)`` when the
  measurement is exact (the continuous-time mode, ideal sensors);
- **depth error** ``z_hat - z`` of every point (m), (6)/(44);
- **image-Jacobian error** of every point: ``|Jhat_i / z_hat_i - J_i / z_i|_F / |J_i / z_i|_F``,
  the relative error of the image Jacobian that maps qd to the point's image velocity (5)/(32)
  and that (13)/(36) inverts. It is judged as a whole because the image alone fixes only the
  ratio: scaling theta_k and theta_z together (the focal lengths and the depth) changes no
  image velocity, so neither Jhat nor z_hat alone need converge (the ``"image"`` entry of
  :meth:`~avservo.SimResult.excitation` shows that direction when it exists).

In the sampled-data mode the estimate side is evaluated at what the controller measured
(``q_meas``, ``qd_meas``, ``x_meas``, ``xdot_meas``) and the true side at the plant's true state
(``q``, ``qd``): the dynamics error then includes what the sensors got wrong. Behind MuJoCo
(``plant="mujoco"``) the true side is still avservo's model of the scenario's plant.

**Start and end values** (in :meth:`Prediction.summary` and :meth:`avservo.SimResult.summary`)
compare the estimates of the first row with those of the last, *each judged over every row of
the run*: the RMS over the run (per unit time) of the prediction error that the first row's
estimates make, and the same for the last row's. Both are taken on the same states, so a fall
from start to end is what the estimates learnt, not where the arm happened to be at the two
instants (a run without adaptation has start = end exactly).

**Excitation.** The Gram matrix per unit time of a regressor over the run, ``G = (1 /
duration) integral Y' W Y dt`` (trapezoid rule over the rows), says which parameter directions
the path excites: ``theta_d' G theta_d`` is the mean square of ``W^(1/2) Y_d theta_d``. The
regressors are those the adaptation laws (21)-(23)/(41)-(43) see, at the controller's
measurement: ``Y_d(q, qd, qd_r, qdd_r)`` (n x p) for theta_d; ``Y_k(q, qd)`` (2m x n_k) of (7)
for theta_k; ``Y_z(q, xdot)`` (2m x n_z) of (44) for theta_z (row 2i + r is ``xdot_i,r``
times the depth row of point i, ``z_i = y_z0,i + Y_z,i theta_z``); and, for the two image laws
together, ``[Y_k, -Y_z(q, xdot)]`` of (28)/(48), the only combination the image error feeds
back. Values are in the parameters' own units (scale a parameter by D: ``D G D``).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _convert as cv
from .._blas import single_threaded_blas

__all__ = ["Prediction", "Excitation", "PREDICTION_SUMMARY_KEYS", "DEFAULT_RTOL"]

#: Keys that :meth:`Prediction.summary` adds to :meth:`avservo.SimResult.summary` (None for a
#: controller without estimates).
PREDICTION_SUMMARY_KEYS = (
    "dynamics_error_start_Nm",
    "dynamics_error_end_Nm",
    "depth_error_start_m",
    "depth_error_end_m",
    "jacobian_error_start",
    "jacobian_error_end",
)

#: Default relative tolerance of the numerical rank: a direction is excited when its Gram
#: eigenvalue exceeds this fraction of the largest (1e-3 of the largest singular value of the
#: stacked regressor).
DEFAULT_RTOL = 1e-6

#: Rows re-evaluated per call of the core (bounds the memory of the regressors).
_CHUNK = 8192

_F64 = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Prediction:
    """The prediction errors of a run, one row per recorded row (T rows, n joints, m points);
    see :mod:`avservo.learning` for the definitions.

    ``dynamics_error`` (T, n) N m: ``compensated - required``; ``compensated`` (T, n) the
    ``Y_d theta_d_hat`` of (20)/(40), ``required`` (T, n) the plant's ``M qdd_r + C qd_r + g``.
    ``depth_error`` (T, m) m: ``z_hat - z`` (z_hat re-evaluated from the estimates, z the
    recorded true depth). ``jacobian_error`` (T, m): the relative error of
    each point's image Jacobian (1 = 100 %). ``jhat`` and ``jacobian`` (T, 2m, n): Jhat
    (8)/(34) and the plant's J (``z_i xdot_i = J_i qd``). ``qd_r``, ``qdd_r`` (T, n): the
    controller's reference (13)/(36), (14). ``start`` and ``end``: the RMS over the run of the
    errors of the first and of the last row's estimates (keys ``dynamics_Nm``, ``depth_m``,
    ``jacobian``; None for a run without rows).
    """

    t: _F64
    dynamics_error: _F64
    depth_error: _F64
    jacobian_error: _F64
    compensated: _F64
    required: _F64
    jhat: _F64
    jacobian: _F64
    qd_r: _F64
    qdd_r: _F64
    start: dict[str, float | None]
    end: dict[str, float | None]

    def summary(self) -> dict[str, float | None]:
        """The start and end values by the keys of :data:`PREDICTION_SUMMARY_KEYS`:
        ``dynamics_error_*_Nm`` (RMS over the run of the norm over the joints), ``depth_error_*_m``
        and ``jacobian_error_*`` (RMS over the run and the points)."""
        out: dict[str, float | None] = {}
        for what, key, unit in (
            ("dynamics", "dynamics_Nm", "_Nm"),
            ("depth", "depth_m", "_m"),
            ("jacobian", "jacobian", ""),
        ):
            out[f"{what}_error_start{unit}"] = self.start[key]
            out[f"{what}_error_end{unit}"] = self.end[key]
        return out


@dataclass(frozen=True, eq=False)
class Excitation:
    """How well a run's path excites one set of parameters: the Gram matrix of its regressor.

    ``names`` (p,): the parameters. ``gram`` (p, p): ``(1 / duration) integral Y' W Y dt``.
    ``singular_values`` (p,): its singular values (= eigenvalues), largest first;
    ``directions`` (p, p): the matching unit vectors in parameter space (columns). ``rank``: how
    many singular values exceed ``rtol`` times the largest; ``condition``: the largest over the
    smallest of those (the condition number of the excited part; of the Gram matrix, the square
    of the regressor's; None when nothing is excited). ``unexcited_fraction`` (p,): the part of
    each parameter's unit vector in the unexcited directions (0: fully excited, 1: the path
    cannot teach it at all); ``unexcited``: the names of the parameters with more than half in
    them.
    """

    names: list[str]
    gram: _F64
    singular_values: _F64
    directions: _F64
    rtol: float
    rank: int
    condition: float | None
    unexcited_fraction: _F64
    unexcited: list[str]


# ------------------------------------------------------------------------------- evaluation


def _has_estimates(res: Any) -> bool:
    """Whether the run's controller is the paper's (or a variant) with its estimates recorded,
    and the scenario it ran is known."""
    from ..config.baselines import ADAPTIVE_VARIANTS

    th = np.asarray(res.theta_d)
    return (
        res.scenario is not None and res.controller in ADAPTIVE_VARIANTS and th.ndim == 2 and th.shape[1] > 0
    )


def _learner(sc: Any) -> tuple[Any, list[BaseException]]:
    """The core's re-evaluator of a scenario (its controller and plant), and the list that
    collects a null-space callback's exceptions."""
    from .. import _core

    errors: list[BaseException] = []
    d = (sc.copy() if sc.is_chain else sc)._run_core(errors)
    return (_core.Learning.chain(d) if sc.is_chain else _core.Learning.paper(d)), errors


def _rows(res: Any, sl: slice) -> dict[str, _F64]:
    """The rows ``sl`` of a result in the core's layout: the controller's measurement (the
    sampled-data mode records it; otherwise it is the true state) and the plant's true state."""
    sampled = res.q_meas is not None

    def c(a: Any) -> _F64:
        a = np.asarray(a, dtype=float)[sl]
        return np.ascontiguousarray(a.reshape(a.shape[0], int(np.prod(a.shape[1:]))))

    return {
        "t": np.ascontiguousarray(np.asarray(res.t, dtype=float)[sl]),
        "q": c(res.q_meas if sampled else res.q),
        "qd": c(res.qd_meas if sampled else res.qd),
        # the image the control law used: the prediction behind a camera with one
        "x": c(res.x_pred if res.x_pred is not None else res.x_meas if sampled else res.x),
        "xdot": c(res.xdot_pred if res.xdot_pred is not None else res.xdot_meas if sampled else res.xdot),
        "q_true": c(res.q),
        "qd_true": c(res.qd),
        "theta_d": c(res.theta_d),
        "theta_k": c(res.theta_k),
        "theta_z": c(res.theta_z),
    }


def _evaluate(res: Any, sets: list[tuple[Any, Any, Any]], regressors: bool) -> Iterator[tuple[slice, dict]]:
    """(rows, the core's re-evaluation of them) for chunks of the run's rows."""
    learner, errors = _learner(res.scenario)
    rows = len(res)
    for a in range(0, max(rows, 1), _CHUNK):
        sl = slice(a, min(a + _CHUNK, rows))
        try:
            out = learner.evaluate(_rows(res, sl), sets, regressors)
        except BaseException as e:
            if errors and e is not errors[0]:
                raise errors[0] from None  # the callback's own exception, not the core's
            raise
        yield sl, out


def _time_weights(t: _F64) -> _F64:
    """Trapezoid weights of the rows, summing to 1 (one row: weight 1)."""
    if len(t) < 2 or not t[-1] > t[0]:
        return np.full(len(t), 1.0 / max(len(t), 1))
    w = np.zeros(len(t))
    dt = np.diff(t)
    w[:-1] += 0.5 * dt
    w[1:] += 0.5 * dt
    return w / float(t[-1] - t[0])


def _relative_jacobian_error(jhat: _F64, z_hat: _F64, jac: _F64, z: _F64) -> _F64:
    """``|Jhat_i / z_hat_i - J_i / z_i|_F / |J_i / z_i|_F`` (T, m) (a J_i of zero norm, where the
    point does not move with any joint, is judged against 1e-12 of the largest norm)."""
    rows, m2, n = jac.shape
    m = m2 // 2
    a = jhat.reshape(rows, m, 2 * n) / z_hat[:, :, None]
    b = jac.reshape(rows, m, 2 * n) / z[:, :, None]
    num = np.linalg.norm(a - b, axis=2)
    den = np.linalg.norm(b, axis=2)
    floor = max(1e-12 * float(den.max()) if den.size else 0.0, 1e-300)
    return num / np.maximum(den, floor)


def _mean_squares(
    w: _F64, comp: _F64, required: _F64, z_hat: _F64, z: _F64, jhat: _F64, jac: _F64, z_plant: _F64
) -> _F64:
    """Per unit time, over the rows with time weights w: the mean square of the dynamics error's
    norm, of the depth errors and of the relative image-Jacobian errors (averaged over the
    points)."""
    rel = _relative_jacobian_error(jhat, z_hat, jac, z_plant)
    return np.array(
        [
            np.sum(w * np.sum((comp - required) ** 2, axis=1)),
            np.sum(w * np.mean((z_hat - z) ** 2, axis=1)),
            np.sum(w * np.mean(rel**2, axis=1)),
        ]
    )


@single_threaded_blas
def prediction(res: Any) -> Prediction | None:
    """The :class:`Prediction` of a result (None for a controller without estimates, or a
    result without its scenario); see :meth:`avservo.SimResult.prediction`."""
    if not _has_estimates(res):
        return None
    rows = len(res)
    th = [np.asarray(getattr(res, k), dtype=float) for k in ("theta_d", "theta_k", "theta_z")]
    sets = [tuple(a[i].tolist() for a in th) for i in (0, -1)] if rows else []
    t = np.asarray(res.t, dtype=float)
    z_rec = np.asarray(res.z, dtype=float)
    w = _time_weights(t)
    kept: dict[str, list[_F64]] = {}
    squares = np.zeros((len(sets), 3))  # the fixed sets' mean squares, summed over the chunks
    for sl, out in _evaluate(res, sets, regressors=False):
        for key in ("required", "z", "jacobian", "qd_r", "qdd_r"):
            kept.setdefault(key, []).append(out[key])
        for key in ("compensated", "z_hat", "jhat"):  # the recorded estimates' (set 0)
            kept.setdefault(key, []).append(out[key][0])
        for s in range(len(sets)):
            squares[s] += _mean_squares(
                w[sl], out["compensated"][1 + s], out["required"], out["z_hat"][1 + s], z_rec[sl],
                out["jhat"][1 + s], out["jacobian"], out["z"],
            )  # fmt: skip
    a = {key: np.concatenate(v) for key, v in kept.items()}

    def judged(s: int) -> dict[str, float | None]:
        if s >= len(sets):
            return {"dynamics_Nm": None, "depth_m": None, "jacobian": None}
        d, z, j = (float(v) for v in np.sqrt(squares[s]))
        return {"dynamics_Nm": d, "depth_m": z, "jacobian": j}

    return Prediction(
        t=t,
        dynamics_error=a["compensated"] - a["required"],
        depth_error=a["z_hat"] - z_rec,
        jacobian_error=_relative_jacobian_error(a["jhat"], a["z_hat"], a["jacobian"], a["z"]),
        compensated=a["compensated"],
        required=a["required"],
        jhat=a["jhat"],
        jacobian=a["jacobian"],
        qd_r=a["qd_r"],
        qdd_r=a["qdd_r"],
        start=judged(0),
        end=judged(1),
    )


# ------------------------------------------------------------------------------- excitation

_WEIGHT_KEYS = {"theta_d": "n x n (joints)", "image": "2m x 2m (image coordinates)"}


def _weight(weight: Any, key: str, size: int, rows: int) -> _F64 | None:
    """A checked weight: symmetric positive semidefinite, (size, size) or one per row."""
    if weight is None or key not in weight:
        return None
    field = f"weight[{key!r}]"
    expected = (
        f"a symmetric positive semidefinite {size} x {size} matrix of finite numbers "
        f"({_WEIGHT_KEYS[key]}), or one per row ({rows} x {size} x {size})"
    )
    a = cv.real(weight[key], field, expected)
    if a.shape not in ((size, size), (rows, size, size)):
        raise cv._fail(field, expected, f"shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise cv._fail(field, expected, weight[key], "not finite")
    scale = max(float(np.abs(a).max()) if a.size else 0.0, 1e-300)
    if np.abs(a - np.swapaxes(a, -1, -2)).max(initial=0.0) > 1e-12 * scale:
        raise cv._fail(field, expected, weight[key], "not symmetric")
    if a.size and float(np.linalg.eigvalsh(a).min()) < -1e-12 * scale:
        raise cv._fail(field, expected, weight[key], "a negative eigenvalue")
    return a


def _rows_of(weight: _F64 | None, sl: slice) -> _F64 | None:
    """A weight for the rows ``sl``: a constant one as it is, one per row sliced."""
    return weight if weight is None or weight.ndim == 2 else weight[sl]


def _gram(y: _F64, w: _F64, weight: _F64 | None) -> _F64:
    """sum_k w_k Y_k' W Y_k of regressor rows y (T, r, p); W (r, r) or (T, r, r) or None (I)."""
    wy = y if weight is None else np.matmul(weight, y)
    return np.tensordot(y * w[:, None, None], wy, axes=([0, 1], [0, 1]))


def _excitation(gram: _F64, names: list[str], rtol: float) -> Excitation:
    g = 0.5 * (gram + gram.T)
    p = g.shape[0]
    if p:
        vals, vecs = np.linalg.eigh(g)
        order = np.argsort(vals)[::-1]
        sv, dirs = np.clip(vals[order], 0.0, None), vecs[:, order]
    else:
        sv, dirs = np.zeros(0), np.zeros((0, 0))
    top = float(sv[0]) if p else 0.0
    rank = int(np.count_nonzero(sv > rtol * top)) if top > 0 else 0
    condition = float(sv[0] / sv[rank - 1]) if rank else None
    frac = np.sum(dirs[:, rank:] ** 2, axis=1) if p else np.zeros(0)
    return Excitation(
        names=list(names),
        gram=g,
        singular_values=sv,
        directions=dirs,
        rtol=rtol,
        rank=rank,
        condition=condition,
        unexcited_fraction=frac,
        unexcited=[nm for nm, f in zip(names, frac, strict=True) if f > 0.5],
    )


def _names(res: Any, key: str, p: int) -> list[str]:
    names = [str(s) for s in (res.parameter_names or {}).get(key, [])]
    return names if len(names) == p else [f"{key}[{i}]" for i in range(p)]


@single_threaded_blas
def excitation(
    res: Any, weight: Mapping[str, Any] | None = None, rtol: float = DEFAULT_RTOL
) -> dict[str, Excitation] | None:
    """The excitation of a run's path; see :meth:`avservo.SimResult.excitation`."""
    if weight is not None and not isinstance(weight, Mapping):
        raise cv._fail("weight", "None or a dict with keys 'theta_d' and/or 'image'", weight)
    for k in weight or {}:
        if k not in _WEIGHT_KEYS:
            raise cv._fail("weight", "a dict with keys 'theta_d' and/or 'image'", f"key {k!r}")
    rtol = cv.scalar(rtol, "rtol", positive=True)
    if rtol >= 1:
        raise cv._fail("rtol", "a number in (0, 1)", rtol)
    if not _has_estimates(res):
        return None
    rows = len(res)
    n, m = np.asarray(res.q).shape[1], res.n_points
    p, nk, nz = (np.asarray(getattr(res, k)).shape[1] for k in ("theta_d", "theta_k", "theta_z"))
    w_d = _weight(weight, "theta_d", n, rows)
    w_i = _weight(weight, "image", 2 * m, rows)
    w = _time_weights(np.asarray(res.t, dtype=float))
    sampled = res.q_meas is not None
    xdot = np.asarray(res.xdot_meas if sampled else res.xdot, dtype=float)
    g = {"theta_d": np.zeros((p, p)), "theta_k": np.zeros((nk, nk)), "theta_z": np.zeros((nz, nz))}
    g["image"] = np.zeros((nk + nz, nk + nz))
    for sl, out in _evaluate(res, [], regressors=True):
        wk = w[sl]
        y_z = out["y_z"]
        c = y_z.shape[0]
        # (44): row 2i + r of Y_z(q, xdot) is xdot_i,r times point i's depth row
        y_z44 = (xdot[sl][:, :, :, None] * y_z[:, :, None, :]).reshape(c, 2 * m, nz)
        wd, wi = _rows_of(w_d, sl), _rows_of(w_i, sl)
        g["theta_d"] += _gram(out["y_d"], wk, wd)
        g["theta_k"] += _gram(out["y_k"], wk, wi)
        g["theta_z"] += _gram(y_z44, wk, wi)
        g["image"] += _gram(np.concatenate([out["y_k"], -y_z44], axis=2), wk, wi)
    names = {k: _names(res, k, s) for k, s in (("theta_d", p), ("theta_k", nk), ("theta_z", nz))}
    names["image"] = [f"theta_k: {s}" for s in names["theta_k"]] + [f"theta_z: {s}" for s in names["theta_z"]]
    return {k: _excitation(g[k], names[k], rtol) for k in ("theta_d", "theta_k", "theta_z", "image")}

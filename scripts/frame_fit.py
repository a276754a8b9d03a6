"""What a run's camera frames can teach the image Jacobian and the depth: a least-squares fit of
the kinematic and depth estimates to the frames the controller received (docs/loop-design.md,
"What the adaptation earns"). It bounds what any estimator of those parameters could learn on
the run's path behind its camera, and the adaptation corpus sets the paper's laws against it.

The identity it fits is the one the laws (22)-(23)/(42)-(43) rest on, ``Z xdot = J qd`` (7),
(44), integrated between two successive frames and so aligned in time with the encoders: for
frames ``x_a``, ``x_b`` exposed at ``t_a``, ``t_b`` (the camera's grid point nearest ``k /
rate``, a frame delivered ``latency`` after it) and the encoders' ``q`` interpolated there,

    x_b - x_a = Jhat(q_m, x_m) (q_b - q_a) / zhat(q_m) + e,    q_m = (q_a + q_b) / 2,

``x_m = (x_a + x_b) / 2``, to second order in the motion between the frames. The fit is of
the output error ``e`` (the frames' noise enters it additively; fitting
``Zhat (x_b - x_a) = Jhat (q_b - q_a)`` instead multiplies the noise with the depth estimate
and biases it towards zero): Gauss-Newton on

    sum_frames |e|^2 / (2 sigma^2) + sum_i (theta_i - theta_i(0))^2 / (prior unit_i)^2,

``sigma`` the camera's noise (at least 0.01 px), ``unit_i = max(|theta_i(0)|, 1e-3)`` and
``prior`` the relative error the estimates are believed to start with (the gain design's 20 %,
:data:`avservo.design.adaptation.ENERGY_ERROR`). That is the estimate a recursive least-squares
(composite) adaptation would reach over the run.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from avservo.design.adaptation import ENERGY_ERROR
from avservo.run import learning as _learning

#: The noise floor of the fit (px): the weight of a frame behind a noiseless camera.
NOISE_FLOOR_PX = 0.01


def exposures(res: Any) -> tuple[np.ndarray, np.ndarray]:
    """(rows at which a new frame arrived, the frames' exposure times) of a sampled run behind a
    camera, from the recorded frames ``x_meas``: a frame is exposed at the integration grid
    point nearest ``k / rate_hz`` and arrives at the first control instant ``latency`` later."""
    sc = res.scenario
    cam = sc.sampling.camera if sc is not None and sc.sampling is not None else None
    if cam is None or res.x_meas is None:
        raise ValueError("res: a run behind a camera sensor (sampling.camera) with its frames recorded")
    t = np.asarray(res.t, dtype=float)
    xm = np.asarray(res.x_meas, dtype=float).reshape(len(t), -1)
    rows = np.nonzero(np.any(np.diff(xm, axis=0) != 0.0, axis=1))[0] + 1
    h = 1.0 / (sc.sampling.control_rate_hz * sc.sampling.substeps)
    k = np.round((t[rows] - cam.latency) * cam.rate_hz)
    te = np.round(k / cam.rate_hz / h) * h
    keep = te >= 0.0
    return rows[keep], te[keep]


def _rows_at(q: np.ndarray, dq: np.ndarray, x: np.ndarray, dx: np.ndarray, th: list[np.ndarray]) -> dict:
    c = len(q)

    def a(v: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(v, dtype=float)

    return {
        "t": np.zeros(c),
        "q": a(q),
        "qd": a(dq),
        "x": a(x),
        "xdot": a(dx),
        "q_true": a(q),
        "qd_true": a(dq),
        **{k: a(np.tile(v, (c, 1))) for k, v in zip(("theta_d", "theta_k", "theta_z"), th, strict=True)},
    }


def _errors(res: Any, sets: list[tuple]) -> np.ndarray:
    """The RMS over the run of the (dynamics, depth, relative image Jacobian) prediction errors
    of fixed estimate sets, as in :meth:`avservo.SimResult.summary`."""
    w = _learning._time_weights(np.asarray(res.t, dtype=float))
    z_rec = np.asarray(res.z, dtype=float)
    sq = np.zeros((len(sets), 3))
    for sl, out in _learning._evaluate(res, sets, regressors=False):
        for s in range(len(sets)):
            sq[s] += _learning._mean_squares(
                w[sl], out["compensated"][1 + s], out["required"], out["z_hat"][1 + s], z_rec[sl],
                out["jhat"][1 + s], out["jacobian"], out["z"],
            )  # fmt: skip
    return np.sqrt(sq)


def fit(res: Any, prior: float = ENERGY_ERROR, iterations: int = 12) -> dict[str, Any]:
    """The frames' fit of a run of the paper's controller behind a camera (module docstring):
    the fitted ``theta_k``, ``theta_z``, the frame pairs used, the residual RMS (px), and the
    image-Jacobian and depth prediction errors of the initial estimates and of the fit
    (``jacobian_error_start`` / ``_fit``, ``depth_error_start_m`` / ``_fit_m``)."""
    rows, te = exposures(res)
    if len(rows) < 2:
        raise ValueError("res: a run with at least two frames after t = 0")
    t = np.asarray(res.t, dtype=float)
    m = res.n_points
    qm = np.asarray(res.q_meas, dtype=float)
    xf = np.asarray(res.x_meas, dtype=float).reshape(len(t), -1)[rows]
    qe = np.stack([np.interp(te, t, qm[:, j]) for j in range(qm.shape[1])], axis=1)
    q_mid, dq, dx = 0.5 * (qe[1:] + qe[:-1]), np.diff(qe, axis=0), np.diff(xf, axis=0)
    th0 = [np.asarray(getattr(res, k), dtype=float)[0] for k in ("theta_d", "theta_k", "theta_z")]
    nk = len(th0[1])
    v0 = np.concatenate(th0[1:])
    learner, _ = _learning._learner(res.scenario)
    x_mid = 0.5 * (xf[1:] + xf[:-1])
    out = learner.evaluate(_rows_at(q_mid, dq, x_mid, dx, th0), [tuple(a.tolist() for a in th0)], True)
    yk, yz = out["y_k"], out["y_z"]  # (c, 2m, nk), (c, m, nz): theta-independent
    # the parts of Jhat dq and zhat the estimates do not carry (the model's known parameters)
    ck = np.einsum("tij,tj->ti", out["jhat"][1], dq) - yk @ th0[1]
    cz = out["z_hat"][1] - yz @ th0[2]
    c = len(dq)
    noise = max(float(res.scenario.sampling.camera.noise_px), NOISE_FLOOR_PX)
    w_frames = 1.0 / (2.0 * noise**2)
    unit = np.maximum(np.abs(v0), 1e-3)
    w_prior = 1.0 / (prior * unit) ** 2
    v = v0.copy()
    for _ in range(iterations):
        zh = yz @ v[nk:] + cz  # (c, m)
        dxh = (yk @ v[:nk] + ck).reshape(c, m, 2) / zh[:, :, None]
        e = dx - dxh.reshape(c, 2 * m)
        # d dxh / d theta: [Y_k, -dxh Y_z] / zhat, point by point
        wz = (dxh[:, :, :, None] * yz[:, :, None, :]).reshape(c, 2 * m, -1)
        jac = np.concatenate([yk, -wz], axis=2) / np.repeat(zh, 2, axis=1)[:, :, None]
        g = w_frames * np.tensordot(jac, jac, axes=([0, 1], [0, 1])) + np.diag(w_prior)
        r = w_frames * np.einsum("tij,ti->j", jac, e) - w_prior * (v - v0)
        step = np.linalg.solve(g, r)
        v = v + step
        if np.max(np.abs(step) / unit) < 1e-10:
            break
    zh = yz @ v[nk:] + cz
    if not (np.all(np.isfinite(v)) and np.all(zh > 0.0)):
        raise ValueError("the frames' fit left the model's domain (a depth estimate at or below zero)")
    e = dx - ((yk @ v[:nk] + ck).reshape(c, m, 2) / zh[:, :, None]).reshape(c, 2 * m)
    fitted = (th0[0].tolist(), v[:nk].tolist(), v[nk:].tolist())
    err = _errors(res, [tuple(a.tolist() for a in th0), fitted])
    return {
        "pairs": c,
        "theta_k": v[:nk],
        "theta_z": v[nk:],
        "residual_px": float(np.sqrt(np.mean(e**2))),
        "jacobian_error_start": float(err[0, 2]),
        "jacobian_error_fit": float(err[1, 2]),
        "depth_error_start_m": float(err[0, 1]),
        "depth_error_fit_m": float(err[1, 1]),
    }

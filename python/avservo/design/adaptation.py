"""The adaptation gains of the gain design (rule 5 of :func:`avservo.design_gains`): ``l_k`` and
``l_z`` from the rates half way through the initial transient and the energy of the initial
error, their ramp from the kinematic loop's excitation along the nominal path
(:func:`_kinematic_grams`), ``L_d`` from the dynamic adaptation loop's frequency and the gravity
directions' own rate (:func:`_gravity_rates`): :class:`_Adaptation`."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .loop import _Loop
from .path import nominal_path
from .picture import _Picture

__all__ = [
    "ADAPTATION",
    "COMPOSITE_FLOOR_PX",
    "DYNAMICS",
    "ENERGY_ERROR",
    "GRAVITY",
    "GRAVITY_FALLBACK",
    "KINEMATIC_FAST",
    "NOISE_QD",
    "SETTLE",
    "composite_weight",
]

#: The adaptation's relative rate per alpha (a default of :func:`avservo.design_gains`).
ADAPTATION = 0.5
#: The dynamic adaptation's squared frequency per alpha kappa_s along the transient (its
#: integral zero at DYNAMICS alpha); gravity has its own, faster rule (GRAVITY).
DYNAMICS = 0.5
#: The gravity directions' adaptation: the squared frequency of that loop per kappa_s^2 (1/4:
#: critically damped with the joint damping), cut by NOISE_QD / nu where the camera's noise
#: mapped to the joints, nu = alpha noise_px / sigma_min(P) (rad/s), exceeds NOISE_QD: the
#: estimates integrate that noise (on ur5-triangle-realistic, whose image Jacobian's smallest
#: singular value is 3 px/rad, the uncut rate saturated the shoulder in a third of the periods).
NOISE_QD = 0.005
GRAVITY = 0.25
#: Rule 6's first fallback: the damping gravity's adaptation is sized for, lowered by this
#: factor a round (from kappa_s down to the damping the camera's frames allow the other laws).
GRAVITY_FALLBACK = 0.5
#: The relative error of the estimates the adaptation gains are scaled for (see design_gains),
#: and the initial transient's length in 1 / alpha, after which the kinematic and depth gains
#: ramp up, their loop's fastest mode along the path at most KINEMATIC_FAST alpha.
ENERGY_ERROR = 0.2
SETTLE = 3.0
KINEMATIC_FAST = 0.25
#: The smallest noise (px) the composite adaptation weighs a frame by (a noiseless camera's frames
#: still carry the encoders' resolution and the second-order error of the frame pair's midpoint).
COMPOSITE_FLOOR_PX = 0.01


def composite_weight(l_k: float, noise_px: float | None) -> float:
    """Rule 7 of :func:`avservo.design_gains`, the composite adaptation's frame weight
    (:attr:`avservo.Gains.composite`, 1/px^2): ``Gamma = ENERGY_ERROR^2 / (2 sigma^2 l_k)``,
    ``sigma`` the camera's noise (at least :data:`COMPOSITE_FLOOR_PX`) and ``l_k`` the relative
    kinematic gain (``L_k = l_k theta_k(0)^2``). With it the composite adaptation is the
    recursive least squares of the frames' prediction errors (their difference's noise ``2
    sigma^2``) whose prior is ``ENERGY_ERROR`` relative error on every estimate: its gain
    matrix ``P`` starts at ``rho(0) diag(L_k, L_z)`` and is that prior's covariance times
    ``l_k / ENERGY_ERROR^2``; a frame pair exposed at ``t_b`` counts with ``rho(t_b) Gamma``
    (docs/loop-design.md, "Composite adaptation")."""
    sigma = max(0.0 if noise_px is None else float(noise_px), COMPOSITE_FLOOR_PX)
    return ENERGY_ERROR**2 / (2.0 * sigma**2 * float(l_k))


#: The nominal path's samples for the kinematic excitation, and the relative adaptation gain of
#: the probe that reads the laws' regressors (small, so that qdd_r carries no adaptation).
EXCITATION_SAMPLES = 40
PROBE_L = 1e-12


def _squared_frequency(mass: Any, y: Any, per: Any) -> float:
    """``lambda_max(M^-1 Y diag(1 / per) Y')``: the squared frequency of the dynamic adaptation's
    loop whose regressor columns ``Y`` are weighted by ``1 / per`` (rule 5)."""
    return float(np.linalg.eigvals(np.linalg.solve(mass, (y / per) @ y.T)).real.max())


def _gravity_rates(pic: _Picture, omega2: float, nd: int, postures: Any = ()) -> NDArray[np.float64]:
    """L_d for the gravity directions (rule 5 of :func:`design_gains`): each parameter whose
    gravity column ``y_j`` of ``Y_d(q0, 0, 0, 0)`` is not zero (the directions that hold the arm
    up at q0; the others are left to the transient's rule) is weighted by
    ``1 / max_q (y_j' M^-1 y_j)`` over q0 and ``postures`` (the nominal path's), and all are
    scaled so that the gravity loop's squared frequency ``lambda_max(M^-1 Y_g L Y_g')`` is at
    most ``omega2`` at each of those postures. Read at q0 alone, a column that is small there
    (a link near the vertical) took a weight that made that loop 8 to 14 times faster than
    ``omega2`` at the postures the path passes through, and underdamped: three of the corpus's
    late divergences (docs/loop-design.md). Zeros where the picture has no gravity regressor
    (then only the transient rule applies)."""
    out = np.zeros(nd)
    if pic.gravity_columns is None or pic.gravity_columns.shape[1] != nd:
        return out
    loops = [(pic.gravity_columns, pic.mass)]
    if pic.gravity_loop is not None:
        loops += [pic.gravity_loop(np.asarray(q, dtype=float)) for q in postures]
    each = np.array([np.einsum("ij,ij->j", yg, np.linalg.solve(mass, yg)) for yg, mass in loops])
    keep = each[0] > 1e-9 * max(float(each[0].max()), 1e-300)  # the columns that hold the arm at q0
    gg = each.max(axis=0)
    if not keep.any():
        return out
    w2 = max(_squared_frequency(mass, yg[:, keep], gg[keep]) for yg, mass in loops)
    out[keep] = omega2 / w2 / gg[keep]
    return out


def _rates_kz(out: Any) -> NDArray[np.float64]:
    return np.concatenate([out.theta_k_rate, out.theta_z_rate])


def _kinematic_grams(
    sc: Any, pic: Any, gains: Any, path: Any = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The kinematic and depth laws' excitation along the nominal path (:func:`nominal_path`,
    the believed model following the desired path from q0, the controller at its initial
    estimates and ``gains``; ``path`` its samples when already computed): ``(grams, unit)``,
    ``grams[k] = B_k B_k'`` at the path's samples and ``unit = max(|theta(0)|, 1e-3)^2``
    (theta_k and theta_z stacked; the relative gains' unit, :meth:`_Picture.gains`).

    With s = 0, (28) gives ``Zhat (dxdot + alpha dx) = W theta~`` (``W = [-Y_k, xdot Y_z]``), so
    with ``K_p = alpha K_v`` the laws (22), (23) (and (42), (43)) are the gradient estimator
    ``theta~' = -k_v L B B' theta~`` with ``B = W' Zhat^-1``, read here from the laws' rates per
    unit of ``e = K_v dxdot + K_p dx``. ``gains`` carry the relative adaptation gain
    :data:`PROBE_L` (so that qdd_r carries no adaptation). The direction that scales every length
    and the depth together is never excited (a camera sees a larger arm farther away the same)."""
    probe = pic.believed.copy()
    # the depth regressor on the desired velocity: on the path the two agree, and the measured
    # one would add the probe's own image error times its perturbation
    probe.gains = dataclasses.replace(gains, depth_velocity="desired")
    lp = _Loop(probe)
    t, qs, qds, _ = nominal_path(sc, EXCITATION_SAMPLES, pic) if path is None else path
    shift = np.asarray(lp.measure(pic.q0, np.zeros(pic.n))[0], dtype=float) - np.ravel(sc.initial_image())
    th = [np.asarray(lp.ctl.estimates[k], dtype=float) for k in ("theta_d", "theta_k", "theta_z")]
    unit = np.concatenate([np.maximum(np.abs(v), 1e-3) ** 2 for v in th[1:]])
    kv = float(np.asarray(gains.kv, dtype=float).ravel()[0])
    ev = lp.ctl.evaluate
    grams = np.zeros((len(t), len(unit), len(unit)))
    for k in range(len(t)):
        q, qd = np.array(qs[k], dtype=float), np.array(qds[k], dtype=float)
        x, xd = (np.array(v, dtype=float) for v in lp.measure(qs[k], qds[k]))
        x -= shift  # the path's own tracking error, not the shift
        r0 = _rates_kz(ev(float(t[k]), q, qd, x, xd, *th))
        b = np.empty((len(unit), len(xd)))
        for j in range(len(xd)):
            eps = 1e-6 * max(1.0, abs(float(xd[j])))
            v = xd.copy()
            v[j] += eps
            b[:, j] = (_rates_kz(ev(float(t[k]), q, qd, x, v, *th)) - r0) / (eps * kv * PROBE_L * unit)
        grams[k] = b @ b.T
    return grams, unit


class _Adaptation:
    """Rule 5 of :func:`avservo.design_gains`: the adaptation gains at the rates half way through
    the initial transient, for the gains ``make(lf, alpha, l_k, l_z, l_d)`` of the design at the
    damping rate ``lam_f`` and alpha ``al``. :meth:`rates` gives them at the rates rule 6
    shrinks to, times its factors :attr:`shrink` (on ``l_k`` and ``l_z``, ``l_d``, the ramp).
    Leaves ``pic.believed`` with the gains ``make(lam_f, al, 1, 1, 1)`` and the duration of
    one step."""

    def __init__(
        self,
        scenario: Any,
        pic: _Picture,
        make: Callable[..., Any],
        lam_f: float,
        al: float,
        split: float,
        img_rate: float,
        adaptation: float,
        dynamics: float,
        noise_px: float | None,
        learn_alpha: float = math.inf,
        separation: float = 20.0,
    ) -> None:
        n, mass = pic.n, pic.mass
        believed = pic.believed
        believed.duration = max(float(scenario.dt), 1e-6)
        believed.gains = make(lam_f, al, 1.0, 1.0, 1.0)
        loop = _Loop(believed)
        q, qd, th = loop.split(loop.x0)
        x, xd = (np.array(v, dtype=float) for v in loop.measure(q, qd))
        out0 = loop.ctl.evaluate(0.0, q, qd, x, xd, *th)
        qd_r0 = out0.qd_r
        qd_half = 0.5 * qd_r0
        xh, xdh = (np.array(v, dtype=float) for v in loop.measure(q, qd_half))
        out = loop.ctl.evaluate(0.0, q, qd_half, xh, xdh, *th)

        def rel(rate: Any, theta: Any) -> float:
            rate, theta = np.asarray(rate, dtype=float), np.asarray(theta, dtype=float)
            if not len(rate):
                return 0.0
            return float(np.max(np.abs(rate) / np.maximum(np.abs(theta), 1e-3)))

        # (a) the largest relative rate at that state is `adaptation` alpha; (b) the parameter part
        # of V (46) for estimates 20 % off is at most the rest of V(0), the energy of the initial
        # error 1/2 s' M s + 1/2 dx' (Kp + alpha Kv) dx, which bounds how far the estimates can go
        target = adaptation * al
        kv1 = split * lam_f / img_rate
        dx0 = np.ravel(out0.dx)
        energy = 0.5 * qd_r0 @ mass @ qd_r0 + 0.5 * (2.0 * al * kv1) * dx0 @ dx0
        rk, rz = rel(out.theta_k_rate, th[1]), rel(out.theta_z_rate, th[2])
        lk = target / rk if rk > 0 else 1e-2
        lz = target / rz if rz > 0 else 1e-2
        if energy > 0:  # (an empty block has no estimate to bound: its gain is never used)
            lk = min(lk, len(th[1]) * ENERGY_ERROR**2 / (2.0 * energy)) if len(th[1]) else lk
            lz = min(lz, len(th[2]) * ENERGY_ERROR**2 / (2.0 * energy)) if len(th[2]) else lz
        # Y_d (n x n_d) as d u / d theta_d (u is linear in theta_d), at rest and half way
        nd = len(th[0])
        # the nominal path at the alpha designed (never the scenario's previous gains'): the
        # gravity rule's postures and the kinematic excitation's samples
        probe = make(lam_f, al, PROBE_L, PROBE_L, PROBE_L)
        follows = scenario.copy()
        follows.gains = probe
        path = nominal_path(follows, EXCITATION_SAMPLES, pic)
        g = np.zeros(nd)
        yd_half = np.empty((n, nd))
        for qq, xx, xxd, oo, keep in ((qd, x, xd, out0, False), (qd_half, xh, xdh, out, True)):
            u0 = oo.u
            for j in range(nd):
                tdj = th[0].copy()
                tdj[j] += 1.0
                o = loop.ctl.evaluate(0.0, q, qq, xx, xxd, tdj, th[1], th[2])
                col = o.u - u0
                g[j] = max(g[j], float(col @ np.linalg.solve(mass, col)))
                if keep:
                    yd_half[:, j] = col
        # L_d diagonal: each parameter weighted by 1 / (y_j' M^-1 y_j) (the larger of the two
        # states, floored at 1 % of the largest), then scaled so that the dynamic adaptation loop's
        # squared frequency lambda_max(M^-1 Y_d L_d Y_d') is dynamics alpha kappa_s
        if nd:
            g = np.maximum(g, 1e-2 * max(float(g.max()), 1e-300))
            w2 = _squared_frequency(mass, yd_half, g)
            # per unit alpha kappa_s (the transient) and per unit kappa_s^2 (gravity), so that both
            # follow the rates when rule 6 shrinks them
            ld_t = (dynamics / w2) / g if w2 > 0 else np.ones(nd)
            ld_g = _gravity_rates(pic, GRAVITY, nd, path[1])
        else:
            ld_t = ld_g = np.zeros(0)
        al_k = al  # lk, lz were sized for this alpha
        kin_grams, kin_unit = _kinematic_grams(scenario, pic, probe, path)
        nk = len(th[1])
        self.lk, self.lz, self.ld_t, self.ld_g, self.nd = lk, lz, ld_t, ld_g, nd
        self.al_k, self.kin_grams, self.kin_unit, self.nk = al_k, kin_grams, kin_unit, nk
        self.split = split
        self.shrink = {"kin": 1.0, "dyn": 1.0, "rise": 1.0}  # rule 6's factors on l_k, l_z, l_d, the ramp
        self.sigma_min = float(np.linalg.svd(pic.p, compute_uv=False).min())
        self.noise = 0.0 if noise_px is None else noise_px
        #: the bandwidth the estimates learn at (the camera's frames: with the image predicted
        #: from the encoders, the camera's own delay still bounds the laws that read them)
        self.learn_alpha = learn_alpha
        #: rule 2's damping per alpha, which sizes L_d at that bandwidth
        self.separation = separation
        #: the share of kappa_s gravity's adaptation is sized for (rule 6's first fallback
        #: lowers it), and whether that is above the camera's bandwidth (set by :meth:`rates`)
        self.gravity_share = 1.0
        self.gravity_fast = False

    def rates(self, lf: float, a: float, kv: float) -> tuple[Any, Any, Any, Any]:
        """(l_k, l_z, l_d, ramp) at the damping rate lf, alpha a and image gain kv."""
        lk, lz, ld_t, ld_g, nd, nk = self.lk, self.lz, self.ld_t, self.ld_g, self.nd, self.nk
        kin_grams, kin_unit, shrink = self.kin_grams, self.kin_unit, self.shrink
        ks = (1 - self.split) * lf
        nu = a * self.noise / max(self.sigma_min, 1e-300)
        cut = min(1.0, NOISE_QD / nu) if nu > 0 else 1.0
        # the estimates learn at the bandwidth the camera's frames allow them
        a_learn = min(a, self.learn_alpha)
        # (without the prediction the laws' bandwidth is the loop's: a_learn = a, ks_learn = ks)
        ks_learn = (
            ks if math.isinf(self.learn_alpha) else min(ks, (1 - self.split) * self.separation * a_learn)
        )
        # gravity acts on the joints' posture, which the encoders read at the loop's own rate:
        # its loop is sized for the joint damping kappa_s, and while rule 6 finds a growing mode
        # with it, for a damping GRAVITY_FALLBACK times its last each round, down to the damping
        # the camera's frames allow (that of the other laws)
        ks_g = max(ks_learn, self.gravity_share * ks)
        self.gravity_fast = bool(ks_g > ks_learn and np.any(ld_g))
        ld_both = np.maximum(ld_t * a_learn * ks_learn, cut * ld_g * ks_g * ks_g)
        ld = shrink["dyn"] * ld_both if nd else 1.0
        k = shrink["kin"] * a_learn / self.al_k
        # the ramp: once the image error has decayed by exp(-SETTLE) (at SETTLE / alpha), the
        # energy that bounded l_k and l_z is exp(-2 SETTLE) of V(0): the gains rise over the next
        # SETTLE / alpha by up to exp(2 SETTLE), the kinematic loop's fastest mode along the
        # path (k_v L B B') at most KINEMATIC_FAST alpha (alpha within the camera's own delay)
        h = np.sqrt(
            kv * np.concatenate([np.full(nk, lk * k), np.full(len(kin_unit) - nk, lz * k)]) * kin_unit
        )
        peak = max(
            (float(np.linalg.eigvalsh(h[:, None] * g * h[None, :])[-1]) for g in kin_grams if g.size),
            default=0.0,
        )
        fast = KINEMATIC_FAST * a_learn
        rise = shrink["rise"] * (min(math.exp(2.0 * SETTLE), fast / peak) if peak > 0 else 1.0)
        if rise <= 1.0:
            return lk * k, lz * k, ld, None
        return lk * k * rise, lz * k * rise, ld, (SETTLE / a, 2.0 * SETTLE / a, 1.0 / rise)

"""The stability regions the verdict measures a closed loop's modes against: classical RK4's
at step h (:func:`rk4_ratio`) and the zero-order hold's at control period T (the spectral
radius of the linearised period map, :class:`_Linear`), and the loop linearised at one state
against them (:func:`_verdict`)."""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .loop import _Loop
from .loop_model import _eigvals

__all__ = ["RK4_REAL_LIMIT", "ZOH_REAL_LIMIT", "rk4_boundary", "rk4_ratio"]

#: RK4 is stable for real negative h lambda down to -2.7853.
RK4_REAL_LIMIT = 2.785293563405282
#: A zero-order hold with explicit Euler keeps a real mode up to T lambda = 2.
ZOH_REAL_LIMIT = 2.0


# ------------------------------------------------------------------------- stability regions


def _rk4(z: Any) -> Any:
    return 1 + z + z * z / 2 + z**3 / 6 + z**4 / 24


@functools.lru_cache(maxsize=4096)
def rk4_boundary(angle: float) -> float:
    """Distance from 0 to the boundary of RK4's stability region along ``exp(i angle)`` (for a
    direction in the closed left half plane; on the imaginary axis 2 sqrt 2). Remembered per
    angle: every real mode has the angle pi."""
    d = complex(math.cos(angle), math.sin(angle))
    if d.real > 0:
        d = complex(0.0, math.copysign(1.0, d.imag) if d.imag else 1.0)
    rs = np.linspace(1e-3, 3.2, 801)
    out = np.abs(_rk4(rs * d)) > 1.0 + 1e-12
    if not out.any():  # pragma: no cover - the region is bounded
        return float("inf")
    k = int(np.argmax(out))
    lo, hi = (rs[k - 1] if k else 0.0), rs[k]
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if abs(_rk4(mid * d)) > 1.0 + 1e-12:
            hi = mid
        else:
            lo = mid
    return float(lo)


def rk4_ratio(h_lambda: complex) -> float:
    """``|h lambda|`` relative to the RK4 boundary along its direction (>= 1: outside). A mode
    with a positive real part counts by its imaginary part only (the integrator's own
    instability, not the loop's)."""
    z = complex(h_lambda)
    if z.real >= 0:
        return abs(z.imag) / (2.0 * math.sqrt(2.0))
    return abs(z) / rk4_boundary(math.atan2(z.imag, z.real))


def _expm(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Matrix exponential by scaling and squaring of a degree-16 Taylor series."""
    nrm = float(np.abs(a).sum(axis=1).max()) if a.size else 0.0
    s = max(0, int(math.ceil(math.log2(nrm))) + 1) if nrm > 0.5 else 0
    b = a / 2.0**s
    out = np.eye(a.shape[0])
    term = np.eye(a.shape[0])
    for k in range(1, 17):
        term = term @ b / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


def _blocks(lp: _Loop, v: NDArray[np.complex128]) -> tuple[str, int]:
    n = lp.n
    nd, nk, _ = lp.sizes
    a = np.abs(v) / max(float(np.abs(v).max()), 1e-300)
    parts = {
        "joints": a[: 2 * n],
        "theta_d": a[2 * n : 2 * n + nd],
        "theta_k": a[2 * n + nd : 2 * n + nd + nk],
        "theta_z": a[2 * n + nd + nk :],
    }
    block = max(parts, key=lambda k: float(parts[k].max()) if len(parts[k]) else -1.0)
    j = int(np.argmax(np.maximum(a[:n], a[n : 2 * n])))
    return block, j


class _Linear:
    """The linearised loop at one state: continuous A, and the pieces of the sampled one."""

    def __init__(self, lp: _Loop, s: NDArray[np.float64], t: float, sampled: bool, encoders: Any) -> None:
        self.lp, self.s, self.t = lp, s, t
        self.side = lp.bound_side(s)
        d = lp.linear(s, t, sampled)
        self.a = np.array(d["a"])
        self.frozen = np.flatnonzero((self.side != 0) & (d["f0"] == 0.0))
        self.a[self.frozen] = 0.0  # a depth parameter held on its bound by the projection
        # theta_d moves the loop only through the joint accelerations (M^-1 Y_d theta_d) when its
        # rates read none of it (the gradient law (21)): its directions those rows do not see
        # are modes at zero (_eigvals)
        n, nd = lp.n, lp.sizes[0]
        d_th = slice(2 * n, 2 * n + nd)
        cols = self.a[:, d_th]
        seen = nd > 0 and not (np.any(cols[:n]) or np.any(cols[2 * n :]))
        self.ev = _eigvals(self.a, d_th, cols[n : 2 * n] if seen else None, value=0.0)
        self.sampled = sampled
        if sampled:
            n = lp.n
            self.ap, self.bp = d["jp"][:, : 2 * n], d["jp"][:, 2 * n :]
            jc = np.array(d["jc"])
            jc[n + self.frozen - 2 * n] = 0.0
            self.ku, self.kr = jc[:n], jc[n:]
            self.filter = None
            if encoders is not None:
                self.filter = float(encoders.velocity_cutoff_hz)

    def vector(self, k: int) -> NDArray[np.complex128]:
        """The right eigenvector of the mode ``ev[k]`` (unit length), by two steps of inverse
        iteration at that eigenvalue: one mode's vector, where a full eigendecomposition
        computes every mode's."""
        lam = complex(self.ev[k])
        dim = self.a.shape[0]
        shift = lam + 1e-10 * max(1.0, abs(lam))  # exactly singular at the eigenvalue itself
        m = self.a - shift * np.eye(dim)
        x = np.ones(dim, dtype=complex) + 0.5j * np.cos(np.arange(dim))  # any start off the others
        try:
            for _ in range(2):
                x = np.linalg.solve(m, x)
                x = x / np.linalg.norm(x)
            if np.all(np.isfinite(x)):
                return x
        except np.linalg.LinAlgError:
            pass
        mu, vec = np.linalg.eig(self.a)  # singular to the last bit after all: every vector
        return vec[:, int(np.argmin(np.abs(mu - lam)))]

    def zoh_radius(self, period: float) -> float:
        """Spectral radius of the linearised period map over its fast eigenvalues (> 1: the
        sampling destabilises the loop)."""
        n = self.lp.n
        nx = 2 * n
        ntheta = len(self.s) - nx
        m = np.zeros((nx + n, nx + n))
        m[:nx, :nx] = self.ap * period
        m[:nx, nx:] = self.bp * period
        e = _expm(m)
        phi, gam = e[:nx, :nx], e[:nx, nx:]
        kx, kt = self.ku[:, :nx], self.ku[:, nx:]
        rx, rt = self.kr[:, :nx], self.kr[:, nx:]
        if self.filter is None:
            big = np.zeros((nx + ntheta, nx + ntheta))
            big[:nx, :nx] = phi + gam @ kx
            big[:nx, nx:] = gam @ kt
            big[nx:, :nx] = period * rx
            big[nx:, nx:] = np.eye(ntheta) + period * rt
        else:
            # state [q, qd, theta, q_prev, v_prev]; measured qd = (1 - a) v_prev + a (q - q_prev) / T
            a = 1.0 if math.isinf(self.filter) else 1.0 - math.exp(-2 * math.pi * self.filter * period)
            dim = nx + ntheta + 2 * n
            meas = np.zeros((nx + ntheta, dim))  # [q, qd_meas, theta] as a function of the state
            meas[:n, :n] = np.eye(n)
            meas[n:nx, :n] = a / period * np.eye(n)
            meas[n:nx, nx + ntheta : nx + ntheta + n] = -a / period * np.eye(n)
            meas[n:nx, nx + ntheta + n :] = (1 - a) * np.eye(n)
            meas[nx:, nx : nx + ntheta] = np.eye(ntheta)
            ku = self.ku @ meas
            kr = self.kr @ meas
            big = np.zeros((dim, dim))
            big[:nx, :nx] = phi
            big[:nx] += gam @ ku
            big[nx : nx + ntheta, nx : nx + ntheta] = np.eye(ntheta)
            big[nx : nx + ntheta] += period * kr
            big[nx + ntheta : nx + ntheta + n, :n] = np.eye(n)
            big[nx + ntheta + n :] = meas[n:nx]
        # a slow mode (|mu - 1| < 1/2: |lambda T| small) that grows is the loop's own transient
        # (e.g. the arm sagging before the dynamics are learnt), not the sampling's doing
        # theta_d is read by the torque alone when the rates read none of it (the gradient law
        # (21)): its directions the torque does not see keep their eigenvalue 1 (_eigvals)
        nd = self.lp.sizes[0]
        reader = self.ku[:, nx : nx + nd] if nd and not np.any(self.kr[:, nx : nx + nd]) else None
        mu = _eigvals(big, slice(nx, nx + nd), reader)
        fast = np.abs(mu - 1.0) >= 0.5
        return float(np.abs(mu[fast]).max()) if fast.any() else 0.0

    def zoh_critical(self, period: float) -> float:
        """The largest control period (s) that keeps the linearised period map stable: a
        bracket a factor 2 wide (doubling or halving from ``period``), then narrowed in
        ``log T`` by :func:`_brent` to the precision 14 halvings give (4e-5 relative)."""
        tol = 1.0 + 1e-3

        def excess(x: float) -> float:  # > 0: unstable at T = exp(x)
            return self.zoh_radius(math.exp(x)) - tol

        lo = hi = math.log(period)
        f = excess(lo)
        if f <= 0.0:
            f_lo = f_hi = f
            while f_hi <= 0.0 and hi < math.log(1e3 * period):
                lo, f_lo = hi, f_hi
                hi += math.log(2.0)
                f_hi = excess(hi)
            if f_hi <= 0.0:
                return math.exp(hi)
        else:
            f_lo = f_hi = f
            while f_lo > 0.0 and lo > math.log(1e-6 * period):
                hi, f_hi = lo, f_lo
                lo -= math.log(2.0)
                f_lo = excess(lo)
            if f_lo > 0.0:
                return math.exp(lo)
        return math.exp(_brent(excess, lo, hi, f_lo, f_hi, math.log(2.0) / 2**14))


def _brent(f: Any, lo: float, hi: float, f_lo: float, f_hi: float, width: float) -> float:
    """Brent's method (inverse quadratic interpolation, the secant, bisection as the safeguard)
    on a bracket ``f(lo) <= 0 < f(hi)``, until the bracket is at most ``width`` wide; returns
    its end where ``f <= 0``. A jump of ``f`` (a mode entering the fast set) only slows it to
    bisection's pace."""
    a, fa, b, fb = lo, f_lo, hi, f_hi
    c, fc = a, fa
    d = e = b - a
    for _ in range(100):
        if (fb > 0.0) == (fc > 0.0):  # keep c on the other side of the root from b
            c, fc = a, fa
            d = e = b - a
        if abs(fc) < abs(fb):
            a, b, c = b, c, b
            fa, fb, fc = fb, fc, fb
        tol1 = 0.5 * width
        xm = 0.5 * (c - b)
        if abs(xm) <= tol1 or fb == 0.0:
            break
        if abs(e) >= tol1 and abs(fa) > abs(fb):
            s = fb / fa
            if a == c:
                p, q = 2.0 * xm * s, 1.0 - s
            else:
                q, r = fa / fc, fb / fc
                p = s * (2.0 * xm * q * (q - r) - (b - a) * (r - 1.0))
                q = (q - 1.0) * (r - 1.0) * (s - 1.0)
            if p > 0.0:
                q = -q
            p = abs(p)
            if 2.0 * p < min(3.0 * xm * q - abs(tol1 * q), abs(e * q)):
                e, d = d, p / q
            else:
                d = e = xm
        else:
            d = e = xm
        a, fa = b, fb
        b += d if abs(d) > tol1 else math.copysign(tol1, xm)
        fb = f(b)
    return b if fb <= 0.0 else c


def _rk4_worst(ev: NDArray[np.complex128], h: float) -> tuple[float, int]:
    # only the largest eigenvalues can be outside; test those
    order = np.argsort(-np.abs(ev))[:12]
    best, k = -1.0, 0
    for i in order:
        r = rk4_ratio(h * ev[i])
        if r > best:
            best, k = r, int(i)
    return best, k


def _verdict(lin: _Linear, kind: str, step: float) -> tuple[float, int, float]:
    """(ratio, index of the limiting eigenvalue, critical step) at one linearisation."""
    if kind == "rk4":
        r, k = _rk4_worst(lin.ev, step)
        return r, k, step / r if r > 0 else float("inf")
    crit = lin.zoh_critical(step)
    k = int(np.argmax(np.abs(lin.ev)))
    return step / crit, k, crit

"""The sampled-data loop as a linear discrete-time system: what the stability verdict and the
gain design of a scenario behind a real camera read.

The loop is the one :func:`avservo.simulate` runs with ``scenario.sampling`` set (see
:mod:`avservo.config.sampling` and ``rust/loops/sampled.rs``), event for event:

- at each control instant ``t_j = j T`` the camera delivers every frame whose delivery time
  ``t_e + latency`` has come; a delivered frame replaces the held one, and the image velocity
  estimate ``v`` moves by ``a (Delta x / Delta t_e - v)``, ``a = 1 - exp(-2 pi f_c Delta t_e)``;
  the encoders read q and filter its differences at the control rate the same way; the
  controller then computes ``u`` and advances its estimates by one explicit Euler step;
- ``u`` is held over the period (zero-order hold) and the plant is integrated by classical RK4
  at ``substeps`` steps of ``h = T / substeps``; a frame is exposed at the grid point nearest
  ``k / rate_hz`` and enters the queue of frames in flight.

Linearised at one state of the closed loop, every piece is linear: the plant's RK4 step at h
with the torque held (its exact transition ``sum_k (h A)^k / k!``, k <= 4, so a plant mode that
RK4 cannot integrate, such as a URDF joint's damping over a light link, shows as it will in the
run), the controller's Jacobians with respect to its measurements (q, qd, x, xdot) and its
estimates, the camera's queue, hold and filter, the encoders' filter. A torque that saturates
at that state contributes no feedback (its row is zero). Quantisation, noise and torque-rate
limits are not modelled (they bound accuracy, not stability).

The map over a window of ``L`` control periods, chosen so that the camera's schedule repeats
(``L T rate_hz`` an integer: 50 periods for 60 frames/s at 1 kHz), is the monodromy matrix
``Phi`` of this periodic system. Its eigenvalues ``mu`` give the loop's modes as continuous
rates ``lambda = log(mu) / (L T)`` (1/s); the loop is stable when every ``Re lambda < 0``.
State: ``[q, qd, theta_d, theta_k, theta_z, encoder reading and velocity, held frame, image
velocity estimate, frames in flight]``; with the image predicted from the encoders
(``gains.image_prediction``, ``rust/control/predict.rs``) also the joint angles at the held
frame's exposure and at every frame's in flight: the control law reads ``x_p = x_f + P (q -
q_e)`` and ``P qd``, the kinematic and depth laws ``x_p`` and the camera's velocity estimate,
``P = Zhat^-1 Jhat`` at the linearised state (the change of ``P`` itself times the motion over
the delay is left out: second order).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._strict import strict

__all__ = ["LoopMode", "LoopModel", "Modes", "linearise"]

#: The longest window (control periods) searched for a repeating camera schedule; a camera whose
#: schedule does not repeat within it is analysed over this window (an approximation).
MAX_WINDOW = 2000


@strict
@dataclass
class LoopMode:
    """A growing mode of the sampled-data loop behind its sensors
    (:func:`avservo.stiffness.loop_verdict`): its continuous-equivalent eigenvalue ``mode``
    (1/s), its growth ``rate`` (``Re mode``), where it lives (``block``, ``joint``) and the
    time ``t`` of the state it was found at."""

    mode: complex
    rate: float
    block: str
    joint: int
    t: float


@strict
@dataclass
class Modes:
    """The modes of a linearised sampled-data loop: ``rates`` (1/s, continuous equivalents of
    the monodromy's eigenvalues, largest real part first), the ``growth`` ``max Re lambda``
    (1/s; < 0 is stable) and where the growing mode lives (``block``: "joints", "theta_d",
    "theta_k", "theta_z", "camera" or "encoders", by participation; ``joint`` its dominant
    joint; ``owners`` the block of every mode)."""

    rates: NDArray[np.complex128]
    growth: float
    block: str
    joint: int
    window: float
    #: the block of every mode, in the order of ``rates``
    owners: list[str] = field(default_factory=list)


def _rk4_transition(a: NDArray[np.float64], b: NDArray[np.float64], h: float) -> tuple[Any, Any]:
    """One classical RK4 step of ``xdot = A x + B u`` with u held: ``x+ = P x + G u``, exact
    for the linear system (the stability polynomial of RK4 in ``h [[A, B], [0, 0]]``)."""
    nx, nu = b.shape
    z = np.zeros((nx + nu, nx + nu))
    z[:nx, :nx] = h * a
    z[:nx, nx:] = h * b
    out = np.eye(nx + nu)
    term = np.eye(nx + nu)
    for k in range(1, 5):
        term = term @ z / k
        out = out + term
    return out[:nx, :nx], out[:nx, nx:]


class LoopModel:
    """The pieces of the linearised loop at one state ``s = [q, qd, theta]`` at time ``t``:
    the plant's Jacobians (``ap``, ``bp``), the controller's (``g``, rows [u, rates], columns
    [q, qd, x, xdot, theta]) and the measurement's (``hx`` = dx/dq, ``hxd_q``, ``hxd_qd``).
    ``lp`` is a closed loop of :mod:`avservo.design.loop` (its plant, camera and controller)."""

    def __init__(self, lp: Any, s: NDArray[np.float64], t: float, max_torque: Any = None) -> None:
        self.lp, self.s, self.t = lp, np.asarray(s, dtype=float), float(t)
        n = lp.n
        d = lp.linear(self.s, self.t, True)
        m2 = len(d["x0"])
        self.n, self.m2, self.nt = n, m2, len(self.s) - 2 * n
        u0 = np.asarray(d["u0"])
        self.ap, self.bp = d["jp"][:, : 2 * n], d["jp"][:, 2 * n :]
        jm = d["jm"]
        self.hx = jm[:m2, :n]
        #: the controller's image Jacobian Zhat^-1 Jhat at the state (its latency compensation's)
        self.p_hat = np.asarray(d["p_hat"], dtype=float)
        self.hxd_q, self.hxd_qd = jm[m2:, :n], jm[m2:, n:]
        side_th = lp.bound_side(self.s)[2 * n :]
        self.g = np.array(d["g"])
        frozen = np.flatnonzero((side_th != 0) & (d["rates0"] == 0.0))
        self.g[n + frozen] = 0.0  # a depth parameter held on its bound by the projection (24)
        self.saturated = np.zeros(n, dtype=bool)
        if max_torque is not None:
            lim = np.broadcast_to(np.asarray(max_torque, dtype=float), (n,))
            self.saturated = np.abs(u0) >= lim
            self.g[:n][self.saturated] = 0.0

    # ------------------------------------------------------------------------------ the map

    def monodromy(
        self, sampling: Any, image_gain: float = 1.0, extra_latency: float = 0.0
    ) -> tuple[NDArray[np.float64], int, float, dict[str, slice]]:
        """The map of the loop's state over one window (see the module docs): ``(Phi, L,
        period, blocks)``. ``image_gain`` scales the controller's response to the image
        measurements (x, xdot): 2 asks whether the loop keeps a gain margin of 2 at the camera;
        ``extra_latency`` (s) is added to the camera's (a delay margin)."""
        n, m2, nt = self.n, self.m2, self.nt
        period = 1.0 / float(sampling.control_rate_hz)
        sub = int(sampling.substeps)
        h = period / sub
        cam = sampling.camera
        enc = sampling.encoders
        cam_core = None if cam is None else cam._to_core()
        predict = (
            cam_core is not None and getattr(self.lp.scenario.gains, "image_prediction", "none") == "encoders"
        )
        ph, gh = _rk4_transition(self.ap, self.bp, h)

        # the state at the window's start, and its blocks
        blocks: dict[str, slice] = {}
        dim = 0

        def block(name: str, size: int) -> slice:
            nonlocal dim
            blocks[name] = slice(dim, dim + size)
            dim += size
            return blocks[name]

        block("q", n)
        block("qd", n)
        block("theta", nt)
        if enc is not None:
            block("enc_last", n)
            block("enc_vel", n)
        rate = lat = 0.0
        in_flight: list[tuple[float, float]] = []  # (exposure, delivery) of frames at t = 0
        held_te = 0.0
        if cam_core is not None:
            rate, lat = float(cam_core["rate_hz"]), float(cam_core["latency"]) + float(extra_latency)
            block("held", m2)
            block("vel", m2)
            j = 1
            while True:  # the frames exposed before t = 0 (the camera was running), on the grid
                te = math.ceil((-j / rate - 0.5 * h) / h - 1e-9) * h
                # delivered at the first control instant after exposure at or after te + lat:
                # in flight at t = 0 unless that instant is -T or earlier
                if te + lat > -period + 1e-12 or te > -period - 0.5 * h:
                    in_flight.insert(0, (te, te + lat))
                else:
                    held_te = te
                    break
                j += 1
            if predict:
                block("held_q", n)
            for k in range(len(in_flight)):
                block(f"frame{k}", m2)
            if predict:
                for k in range(len(in_flight)):
                    block(f"frame{k}_q", n)

        window = 1 if cam_core is None else _window(period, rate)
        eye = np.eye(dim)
        q, qd = eye[blocks["q"]], eye[blocks["qd"]]
        th = eye[blocks["theta"]]
        last = eye[blocks["enc_last"]] if enc is not None else None
        evel = eye[blocks["enc_vel"]] if enc is not None else None
        held = eye[blocks["held"]] if cam_core is not None else None
        vel = eye[blocks["vel"]] if cam_core is not None else None
        held_q = eye[blocks["held_q"]] if predict else None
        frames = [
            (te, td, eye[blocks[f"frame{k}"]], eye[blocks[f"frame{k}_q"]] if predict else None)
            for k, (te, td) in enumerate(in_flight)
        ]
        a_enc = None
        if enc is not None:
            fc = float(enc.velocity_cutoff_hz)
            a_enc = 1.0 if math.isinf(fc) else 1.0 - math.exp(-2 * math.pi * fc * period)
        fc_cam = float(cam_core["velocity_cutoff_hz"]) if cam_core is not None else math.inf
        next_frame = 0
        g = self.g.copy()
        g[:, 2 * n : 2 * n + 2 * m2] *= image_gain
        gq, gqd = g[:, :n], g[:, n : 2 * n]
        gx, gxd = g[:, 2 * n : 2 * n + m2], g[:, 2 * n + m2 : 2 * n + 2 * m2]
        gt = g[:, 2 * n + 2 * m2 :]
        if predict:  # the control law and (21) on P qd, the rates of theta_k and theta_z on vel
            gxd_ctl, gxd_adapt = gxd.copy(), gxd.copy()
            nd = self.lp.sizes[0]
            gxd_ctl[n + nd :] = 0.0
            gxd_adapt[: n + nd] = 0.0
        for j in range(window):
            t = j * period
            if cam_core is not None:
                assert held is not None and vel is not None
                while frames and frames[0][1] <= t + 1e-12:
                    te, _, f, fq = frames.pop(0)
                    dte = te - held_te
                    a = 1.0 if math.isinf(fc_cam) else 1.0 - math.exp(-2 * math.pi * fc_cam * dte)
                    vel = vel + a * ((f - held) / dte - vel)
                    held, held_te, held_q = f, te, fq
                xm, xdm = held, vel
            else:
                xm = self.hx @ q
                xdm = self.hxd_q @ q + self.hxd_qd @ qd
            if enc is not None:
                assert last is not None and evel is not None and a_enc is not None
                evel = evel + a_enc * ((q - last) / period - evel)
                last = q
                qdm = evel
            else:
                qdm = qd
            out = gq @ q + gqd @ qdm + gt @ th
            if predict:  # rust/control/predict.rs: the held frame carried to t by the encoders
                assert held_q is not None
                xm = xm + self.p_hat @ (q - held_q)
                # the control law on P qd, the kinematic and depth laws on the camera's velocity
                out = out + gx @ xm + gxd_ctl @ (self.p_hat @ qdm) + gxd_adapt @ xdm
            else:
                out = out + gx @ xm + gxd @ xdm
            u, rates = out[:n], out[n:]
            th = th + period * rates
            for i in range(sub):
                ts = t + i * h
                if cam_core is not None:
                    while next_frame / rate <= ts + 0.5 * h:
                        frames.append((ts, ts + lat, self.hx @ q, q if predict else None))
                        next_frame += 1
                p = ph @ np.vstack([q, qd]) + gh @ u
                q, qd = p[:n], p[n:]
        # the state at the window's end, in the start's layout (times shifted by the window)
        rows = [q, qd, th]
        if enc is not None:
            rows += [last, evel]
        if cam_core is not None:
            rows += [held, vel]
            if predict:
                rows += [held_q]
            want = len(in_flight)
            got = [f for _, _, f, _ in frames]
            got_q = [fq for _, _, _, fq in frames]
            if len(got) < want:  # a schedule that does not repeat exactly: pad with the held frame
                got = [held] * (want - len(got)) + got
                got_q = [held_q] * (want - len(got_q)) + got_q
            rows += got[len(got) - want :]
            if predict:
                rows += got_q[len(got_q) - want :]
        phi = np.vstack(rows)
        return phi, window, period, blocks

    def _map(
        self, sampling: Any, image_gain: float, extra_latency: float
    ) -> tuple[NDArray[np.float64], int, float, dict[str, slice]]:
        """:meth:`monodromy`, kept for the last arguments (:meth:`rates`, then :meth:`modes`)."""
        key = (id(sampling), float(image_gain), float(extra_latency))
        if self.__dict__.get("_map_key") != key:
            self._map_out = self.monodromy(sampling, image_gain, extra_latency)
            self._map_key = key
        return self._map_out

    def rates(self, sampling: Any, image_gain: float = 1.0, extra_latency: float = 0.0) -> Any:
        """The loop's modes over one window as continuous rates (1/s), unordered: the
        eigenvalues of the monodromy only, what a stability verdict reads first
        (:meth:`modes` adds where each mode lives)."""
        phi, window, period, _ = self._map(sampling, image_gain, extra_latency)
        return _continuous(np.linalg.eigvals(phi), window * period)

    def modes(self, sampling: Any, image_gain: float = 1.0, extra_latency: float = 0.0) -> Modes:
        """The loop's modes over one window (:class:`Modes`); each mode's block is where its
        participation factors ``|v_i w_i|`` (right and left eigenvectors, a measure that does
        not depend on the states' units) sum highest."""
        phi, window, period, blocks = self._map(sampling, image_gain, extra_latency)
        mu, vec = np.linalg.eig(phi)
        span = window * period
        lam = _continuous(mu, span)
        order = np.argsort(-lam.real)
        lam, vec = lam[order], vec[:, order]
        try:
            part = np.abs(vec * np.linalg.inv(vec).T)
        except np.linalg.LinAlgError:  # a defective matrix: fall back on the right eigenvectors
            part = np.abs(vec)
        n = self.n
        nd, nk, _ = self.lp.sizes
        spans = {
            "joints": [slice(0, 2 * n)],
            "theta_d": [slice(2 * n, 2 * n + nd)],
            "theta_k": [slice(2 * n + nd, 2 * n + nd + nk)],
            "theta_z": [slice(2 * n + nd + nk, 2 * n + self.nt)],
            "camera": [
                v for k, v in blocks.items() if k in ("held", "vel", "held_q") or k.startswith("frame")
            ],
            "encoders": [v for k, v in blocks.items() if k in ("enc_last", "enc_vel")],
        }
        names = [k for k, v in spans.items() if v]
        weights = np.array([sum(part[sl].sum(axis=0) for sl in spans[k]) for k in names])
        owner = [names[int(i)] for i in np.argmax(weights, axis=0)]
        v = part[:, 0]
        joint = int(np.argmax(v[:n] + v[n : 2 * n]))
        return Modes(
            rates=lam, growth=float(lam[0].real), block=owner[0], joint=joint, window=span, owners=owner
        )


def _continuous(mu: Any, span: float) -> Any:
    """Continuous rates ``log(mu) / span`` of the monodromy's eigenvalues ``mu`` (a zero
    eigenvalue counts as -1e12 1/s)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.log(np.asarray(mu).astype(complex)) / span
    return np.where(np.isfinite(lam.real), lam, complex(-1e12, 0.0))


def _window(period: float, rate: float) -> int:
    """The smallest number of control periods after which the camera's schedule on the
    integration grid repeats (``L T rate`` an integer), at most :data:`MAX_WINDOW`."""
    for w in range(1, MAX_WINDOW + 1):
        frames = w * period * rate
        if abs(frames - round(frames)) < 1e-9 * max(1.0, frames) and round(frames) >= 1:
            return w
    return MAX_WINDOW


def linearise(lp: Any, s: NDArray[np.float64], t: float, sampling: Any) -> LoopModel:
    """:class:`LoopModel` of the loop ``lp`` at state ``s`` (time ``t``), with the actuators'
    torque limits of ``sampling`` where they bind."""
    act = getattr(sampling, "actuators", None)
    lim = None
    if act is not None:
        lim = np.asarray(act._to_core()["max_torque"], dtype=float)
        if lim.size == 1:
            lim = np.full(lp.n, float(lim[0]))
    return LoopModel(lp, s, t, lim)

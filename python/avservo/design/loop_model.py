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
``Phi`` of this periodic system, built in the core (``rust/loops/monodromy.rs``) from the
pieces this module gathers. Its eigenvalues ``mu`` give the loop's modes as continuous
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

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _core
from .._strict import strict

__all__ = ["LoopMode", "LoopModel", "Modes", "linearise"]

#: :func:`_eigvals` splits the unseen directions of theta_d off maps of at least this many
#: states (below, the basis change costs about what it saves).
SPLIT_FROM = 64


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
        """The map of the loop's state over one window (see the module docs), computed in the
        core (``rust/loops/monodromy.rs``): ``(Phi, L, period, blocks)``. ``image_gain``
        scales the controller's response to the image measurements (x, xdot): 2 asks whether
        the loop keeps a gain margin of 2 at the camera; ``extra_latency`` (s) is added to the
        camera's (a delay margin)."""
        return self._monodromy(sampling, image_gain, extra_latency)[:4]

    def _monodromy(self, sampling: Any, image_gain: float, extra_latency: float) -> tuple[Any, ...]:
        """:meth:`monodromy` and W when theta_d is read through the torque's share W theta_d
        alone (else None: :func:`_eigvals`)."""
        period = 1.0 / float(sampling.control_rate_hz)
        cam = sampling.camera
        enc = sampling.encoders
        camera = None
        predict = False
        if cam is not None:
            c = cam._to_core()
            camera = (
                float(c["rate_hz"]),
                float(c["latency"]) + float(extra_latency),
                float(c["velocity_cutoff_hz"]),
            )
            predict = getattr(self.lp.scenario.gains, "image_prediction", "none") == "encoders"
        pieces = {
            "ap": self.ap,
            "bp": self.bp,
            "g": self.g,
            "hx": self.hx,
            "hxd_q": self.hxd_q,
            "hxd_qd": self.hxd_qd,
            "p_hat": self.p_hat,
        }
        phi, window, blocks, reader = _core.loop_monodromy(
            {k: np.ascontiguousarray(v, dtype=float) for k, v in pieces.items()},
            (self.n, *self.lp.sizes),
            period,
            int(sampling.substeps),
            camera,
            None if enc is None else float(enc.velocity_cutoff_hz),
            predict,
            float(image_gain),
        )
        return np.asarray(phi), int(window), period, {name: slice(a, b) for name, a, b in blocks}, reader

    def _map(self, sampling: Any, image_gain: float, extra_latency: float) -> tuple[Any, ...]:
        """:meth:`_monodromy`, kept for the last arguments (:meth:`rates`, then :meth:`modes`)."""
        key = (id(sampling), float(image_gain), float(extra_latency))
        if self.__dict__.get("_map_key") != key:
            self._map_out = self._monodromy(sampling, image_gain, extra_latency)
            self._map_key = key
        return self._map_out

    def rates(self, sampling: Any, image_gain: float = 1.0, extra_latency: float = 0.0) -> Any:
        """The loop's modes over one window as continuous rates (1/s), unordered: the
        eigenvalues of the monodromy only, what a stability verdict reads first
        (:meth:`modes` adds where each mode lives)."""
        phi, window, period, _, reader = self._map(sampling, image_gain, extra_latency)
        theta_d = slice(2 * self.n, 2 * self.n + self.lp.sizes[0])
        return _continuous(_eigvals(phi, theta_d, reader), window * period)

    def modes(self, sampling: Any, image_gain: float = 1.0, extra_latency: float = 0.0) -> Modes:
        """The loop's modes over one window (:class:`Modes`); each mode's block is where its
        participation factors ``|v_i w_i|`` (right and left eigenvectors, a measure that does
        not depend on the states' units) sum highest."""
        phi, window, period, blocks, _ = self._map(sampling, image_gain, extra_latency)
        mu, vec = np.linalg.eig(phi)
        span = window * period
        lam = _continuous(mu, span)
        order = np.argsort(-lam.real)
        lam, vec = lam[order], vec[:, order]
        part = _participation(phi, mu[order], vec)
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


def _participation(phi: NDArray[np.float64], mu: Any, vec: Any) -> Any:
    """The participation of every state in every mode of ``phi`` (its eigenvalues ``mu``, right
    eigenvectors ``vec``): ``|v_i w_i|`` with ``w`` the mode's left eigenvector, as fractions
    of their sum. Each left eigenvector is the eigenvector of ``phi^T`` of the same eigenvalue:
    the monodromy's poles at zero (the frames in flight, the held states: nilpotent blocks) are
    defective, which leaves the matrix of right eigenvectors singular to rounding, so its
    inverse, the textbook left eigenvectors, says nothing about any mode there."""
    mu_t, w_t = np.linalg.eig(phi.T)
    match = np.argmin(np.abs(mu_t[None, :] - np.asarray(mu)[:, None]), axis=1)
    part = np.abs(vec * w_t[:, match])
    return part / np.maximum(part.sum(axis=0), 1e-300)


def _eigvals(
    phi: NDArray[np.float64], d: slice, reader: NDArray[np.float64] | None, value: float = 1.0
) -> Any:
    """The eigenvalues of a linearised loop's map ``phi`` (the monodromy, or the period map of
    :class:`avservo.design.regions._Linear`). When the state's block ``d`` (theta_d) is read by
    the loop only through ``reader @ theta_d`` (W, n x nd: the torque's share Y_d theta_d of
    (20), the rates of (21) reading no theta_d), every direction of theta_d that W does not see
    stays as it was: with ``Q = [Q1 Q2]`` orthonormal and ``Q1`` spanning the rows of W,
    ``phi`` in the basis ``[the other states, Q1, Q2]`` is block lower triangular with
    ``value`` times the identity on ``Q2`` (1 for a map; 0 for a continuous-time matrix, whose
    theta_d rows are its rates), and its eigenvalues are those of the leading block (nd - n
    dimensions fewer, a quarter to a third of the work) and nd - n times ``value``. Checked:
    ``phi`` must map ``Q2`` to ``value Q2`` to rounding, or every eigenvalue is computed."""
    if reader is None or phi.shape[0] < SPLIT_FROM:
        return np.linalg.eigvals(phi)
    nd = d.stop - d.start
    q, _ = np.linalg.qr(reader.T, mode="complete")  # nd x nd
    r = min(reader.shape[0], nd)
    q1, q2 = q[:, :r], q[:, r:]
    dim = phi.shape[0]
    rest = np.r_[0 : d.start, d.stop : dim]
    moved = phi[:, d] @ q2
    moved[d] -= value * q2
    if r >= nd or np.abs(moved).max() > 1e-12 * max(1.0, float(np.abs(phi).max())):
        return np.linalg.eigvals(phi)
    basis = np.zeros((dim, len(rest) + r))
    basis[rest, np.arange(len(rest))] = 1.0
    basis[d, len(rest) :] = q1
    lead = basis.T @ phi @ basis
    return np.concatenate([np.linalg.eigvals(lead), np.full(nd - r, value)])


def _continuous(mu: Any, span: float) -> Any:
    """Continuous rates ``log(mu) / span`` of the monodromy's eigenvalues ``mu`` (a zero
    eigenvalue counts as -1e12 1/s)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.log(np.asarray(mu).astype(complex)) / span
    return np.where(np.isfinite(lam.real), lam, complex(-1e12, 0.0))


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

"""The realistic 6-joint comparison preset ``ur5-triangle-realistic``: the UR5 with three
feature points (``avservo.scenario("ur5-triangle")``, Section IV) behind a 60 frames/s camera,
encoders, the UR5's effort limits and a 1 kHz controller, with gains retuned for that loop
(:data:`UR5_REALISTIC_GAINS_NOTE`, :func:`realistic_chain_gains`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _convert as cv
from .sampling import Actuators, CameraSensor, Encoders, Sampling

__all__ = [
    "UR5_EFFORT_LIMITS",
    "UR5_REALISTIC_GAINS_NOTE",
    "realistic_chain_gains",
    "realistic_ur5_triangle_scenario",
]

#: The UR5's joint torque limits (N m): Universal Robots' specification, also the ``effort``
#: of tests/data/ur5.urdf (base, shoulder, elbow: size 3 joints; the wrist: size 1).
UR5_EFFORT_LIMITS = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)

#: The image loop's rate alpha (1/s) of the realistic chain gains.
ALPHA = 3.0
#: The joint damping rate kappa_s (1/s): K_s = kappa_s M_hat(q0).
KAPPA_S = 50.0
#: The ``dynamics`` factor of avservo.design_gains for L_d (the zero of the dynamic adaptation
#: at dynamics * alpha; 0.1 instead of the design's 0.5).
DYNAMICS = 0.1
#: The image-space share of the damping in avservo.design_gains (Kv is a token gain).
SPLIT = 0.01

#: Why the realistic UR5 preset retunes the gains of ``ur5-triangle``.
UR5_REALISTIC_GAINS_NOTE = (
    "ur5-triangle's own gains (alpha = 10 1/s, K_s = 5 I) lose the pseudoinverse (13) within "
    "0.4 s behind a 60 Hz camera with one frame of latency, and avservo.design_gains at 1 kHz "
    "(alpha = 20 1/s, joint damping at 350 1/s) saturates the shoulder in 60 % of the periods: "
    "it places the modes for the 1 ms hold, not for image feedback 25-40 ms old. The realistic "
    "preset keeps the structure of design_gains and changes three rates. (1) The image loop "
    "runs at alpha = 3 1/s, well below the frame rate: with the frame's latency, hold and "
    "velocity filter (about 40 ms) it loses about 0.1 rad of phase. Kv is a token (1 % of the "
    "damping, design_gains' split = 0.01) and Kp = alpha Kv, as in the paper preset. (2) The "
    "damping sits in the joints, on the encoders: K_s = 50 M_hat(q0) (a rate times the nominal "
    "inertia at q0, so the light wrist is damped at the rate of the shoulder). It adds "
    "-s'K_s s to the Lyapunov derivative (46). 50 1/s is 17 alpha, so s settles inside the "
    "image loop, and 1/40 of the hold's limit 2/T. What bounds it is noise, not stability: the "
    "triangle's image Jacobian is poorly conditioned (singular values 520 down to 3 px/rad at "
    "q0), so 0.3 px of pixel noise is up to 0.1 rad/s in qd_r (13) per unit alpha, and the "
    "image-velocity noise enters qdd_r (14) the same way; K_s and M turn both into torque. At "
    "350 1/s the shoulder saturates in 5.5 % of the periods, at 150 1/s in 0.6 %, at 50 1/s "
    "never. (3) The dynamic adaptation is slower: L_d is design_gains' with dynamics = 0.1 (its "
    "integral zero at 0.3 1/s instead of 1.5 1/s); with 0.5, theta_d_hat follows the noise and "
    "the saturated share grows with time (0 % in the first 4 s, 1.5 % in the last 4 s of 20). "
    "The camera's velocity estimate is low-passed at 10 Hz instead of 20 Hz for the same "
    "reason (at 20 Hz the shoulder's peak is 149 N m). L_k and L_z are design_gains' "
    "(relative rate alpha / 2)."
)


def realistic_chain_gains(
    scenario: Any, alpha: float = ALPHA, kappa_s: float = KAPPA_S, dynamics: float = DYNAMICS
) -> Any:
    """Gains for a chain scenario behind a real camera (see :data:`UR5_REALISTIC_GAINS_NOTE`):
    :func:`avservo.design_gains` with the image loop at ``alpha`` (1/s), a token Kv
    (``split = 0.01``) and ``dynamics`` for L_d, then the joint damping of the control law (20)/(40)
    ``K_s = kappa_s M_hat(q0)`` (``M_hat`` the controller's nominal inertia at q0, so that
    ``M_hat^-1 K_s = kappa_s I``). Reads only the controller's picture, never the plant."""
    from .design import believed_model, design_gains

    alpha = cv.scalar(alpha, "alpha", positive=True)
    kappa_s = cv.scalar(kappa_s, "kappa_s", positive=True)
    gains = design_gains(scenario, alpha=alpha, split=SPLIT, dynamics=dynamics)
    robot, _, _ = believed_model(scenario)
    q0 = np.zeros(robot.dof) if scenario.q0 is None else np.asarray(scenario.q0, dtype=float)
    mass = np.asarray(robot.inertia(q0), dtype=float)
    gains.k_s = (kappa_s * 0.5 * (mass + mass.T)).tolist()
    return gains


def realistic_ur5_triangle_scenario() -> Any:
    """``avservo.scenario("ur5-triangle")`` (6 joints, 3 points) behind a realistic camera and
    actuators: 60 frames/s, one frame of latency, 0.3 px Gaussian noise (velocity estimate
    low-passed at 10 Hz), 16-bit encoders, the UR5's effort limits
    (:data:`UR5_EFFORT_LIMITS`), a 1 kHz controller, and gains retuned for that loop
    (:func:`realistic_chain_gains`, :data:`UR5_REALISTIC_GAINS_NOTE`)."""
    from .presets import scenario

    sc = scenario("ur5-triangle")
    sc.sampling = Sampling(
        control_rate_hz=1000.0,
        substeps=2,
        camera=CameraSensor(rate_hz=60.0, latency_frames=1, noise_px=0.3, velocity_cutoff_hz=10.0),
        encoders=Encoders(),
        actuators=Actuators(max_torque=list(UR5_EFFORT_LIMITS)),
        seed=1,
    )
    sc.gains = realistic_chain_gains(sc)
    return sc

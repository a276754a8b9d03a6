"""Scenario configuration: plain dataclasses that users read, print, copy and edit.

One :class:`Scenario` class describes every run: the paper's 3-joint arm with its one feature
point (Section III; ``robot`` an :class:`avservo.Anthropomorphic3`, its hand-derived
parameterisation) or any serial chain watched at m feature points (Section IV; ``robot`` an
:class:`avservo.SerialChain`, the automatic parameterisation). The type of ``robot`` decides
which fields apply; a field that does not apply to it must stay ``None`` (it raises otherwise,
never silently ignored). ``paper_scenario()`` returns the paper's Section V simulation exactly
as fixed by ``docs/paper-scenario.md``; :func:`avservo.scenario` and
:func:`avservo.scenario_for` return chain scenarios. Everything is validated in one place, when
a run starts (:meth:`Scenario.to_core`), and bad values raise :class:`avservo.ConfigError`
naming the field.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _convert as cv
from .. import _core
from .. import ranges as rg
from .._errors import ConfigError
from .._strict import strict, uncopyable
from ..models.camera import THETA_K_NAMES, THETA_Z_NAMES, Camera
from ..models.chain import SerialChain
from ..models.pinhole import FeaturePoint, PinholeCamera, _points_to_core
from ..models.robot import THETA_D_NAMES, Anthropomorphic3
from ..models.trajectory import Circle
from .chain_estimate import ChainEstimate, _chain_from_core, _chain_to_core, _is_seq
from .chain_gains import ChainBounds, ChainGains
from .redundancy import Redundancy, _checked_callable
from .sampling import Sampling

__all__ = ["Circle", "Estimate", "Gains", "Scenario", "paper_scenario"]


@strict
@dataclass
class Estimate:
    """The controller's initial estimates.

    theta_k_hat(0) = [alpha_x l2, alpha_x l3, alpha_y l2, alpha_y l3, l2, l3] and
    theta_z_hat(0) = [camera_distance, l2, l3] are formed from these (l = link_lengths; l1 does
    not enter the image of this arm and camera, it is kept for completeness).
    ``gravity_acceleration`` is the gravity the controller's dynamic regressor assumes: a known
    constant on the controller's side, so the controller never reads the plant's.
    """

    link_lengths: list[float] = field(default_factory=lambda: [0.4, 0.4, 0.4])
    camera_distance: float = 1.5
    alpha_x: float = 800.0
    alpha_y: float = 800.0
    theta_d: list[float] = field(default_factory=lambda: [0.0] * 10)
    gravity_acceleration: float = 9.81

    def theta_k(self) -> NDArray[np.float64]:
        """theta_k_hat(0) of eq. (7)."""
        _, l2, l3 = cv.vector(self.link_lengths, 3, "estimate.link_lengths", positive=True, within=rg.LENGTH)
        ax = cv.scalar(self.alpha_x, "estimate.alpha_x", positive=True, within=rg.FOCAL)
        ay = cv.scalar(self.alpha_y, "estimate.alpha_y", positive=True, within=rg.FOCAL)
        tk = np.array([ax * l2, ax * l3, ay * l2, ay * l3, l2, l3])
        if not np.all(np.isfinite(tk)):  # alpha l overflows: name the larger factor
            fld = "estimate.link_lengths" if max(l2, l3) > max(ax, ay) else "estimate.alpha_x"
            if fld == "estimate.alpha_x" and ay > ax:
                fld = "estimate.alpha_y"
            raise cv._fail(
                fld, "values whose products alpha l (theta_k of eq. (7)) stay below 1.8e308", tk.tolist()
            )
        return tk

    def theta_z(self) -> NDArray[np.float64]:
        """theta_z_hat(0) of eq. (6)."""
        _, l2, l3 = cv.vector(self.link_lengths, 3, "estimate.link_lengths", positive=True, within=rg.LENGTH)
        d = cv.scalar(self.camera_distance, "estimate.camera_distance", positive=True, within=rg.LENGTH)
        return np.array([d, l2, l3])


@strict
@dataclass
class Gains:
    """Control and adaptation gains. Each of kp, kv (2x2), l_d (10x10), l_k (6x6), l_z (3x3) is
    a scalar (times the identity), a vector of diagonal entries, or a full symmetric positive
    definite matrix; alpha > 0.

    Defaults: the paper's Kp = 0.3 I, Kv = 0.03 I, alpha = 0.1, L_d = 10 I, and the spec's scaled
    L_k = diag(10, 10, 10, 10, 1e-5, 1e-5), L_z = diag(1e-2, 1e-3, 1e-3): the paper's literal
    L_k = L_z = 10 I diverges (see docs/deviations.md).
    """

    kp: Any = 0.3
    kv: Any = 0.03
    alpha: float = 0.1
    l_d: Any = 10.0
    l_k: Any = field(default_factory=lambda: [10.0, 10.0, 10.0, 10.0, 1e-5, 1e-5])
    l_z: Any = field(default_factory=lambda: [1e-2, 1e-3, 1e-3])
    #: Optional joint-space damping: the control law gets ``-K_s s`` (s of (15)), which adds
    #: ``-s' K_s s`` to the Lyapunov derivative (31), so the proof still holds. 0 (the default,
    #: the paper's law) or a scalar / diagonal / SPD 3x3 matrix (N m s/rad). It damps the arm
    #: with the encoders' velocity, which a slow camera cannot do through K_v.
    k_s: Any = 0.0
    #: The schedule of L_k and L_z: None (constant, the paper's) or ``(start, end, share)``:
    #: ``share`` (0 < share <= 1) of them until ``start`` (s), rising linearly to all of them at
    #: ``end``. Gains that never decrease keep V (26) non-increasing (docs/loop-design.md);
    #: :func:`avservo.design_gains` sets it.
    ramp: Any = None
    #: The image velocity in the depth law's regressor Y_z(q, xdot) of (23): "measured" (the
    #: paper's) or "desired" (xd_d: exact and noise-free behind a camera; V (26) stays
    #: non-increasing while the depth estimates' relative error stays below 2 (sqrt 2 - 1),
    #: see docs/loop-design.md).
    depth_velocity: str = "measured"
    #: Behind a camera sensor (``sampling.camera``): "none" (the controller reads the held,
    #: delayed frame and the camera's velocity estimate, the paper's measurement) or
    #: "encoders" (the latency compensation: the held frame carried forward to the control
    #: instant by the estimated image Jacobian times the joints' motion since its exposure, and
    #: the image velocity as ``Zhat^-1 Jhat qd``; docs/loop-design.md). Refused without a
    #: camera sensor. :func:`avservo.design_gains` sets it behind a camera.
    image_prediction: str = "none"
    #: The composite adaptation's frame weight Gamma (1/px^2): 0 (the paper's gradient laws
    #: (22)-(23)) or > 0 behind a camera sensor (``sampling.camera``; refused without one):
    #: theta_k and theta_z also learn from the prediction error of each pair of frames (a
    #: recursive least squares on ``x_b - x_a = Zhat^-1 Jhat (q_b - q_a)``, a pair exposed at
    #: ``t_b`` weighted ``rho(t_b) Gamma`` with the kinematic ramp), and (22)-(23) run
    #: with that estimate's gain matrix P in place of L_k, L_z; V (26) with P^-1 stays
    #: non-increasing (docs/loop-design.md, "The adaptation's three options").
    #: :func:`avservo.design_gains` sets it behind a camera.
    composite: float = 0.0

    def _to_core(self, prefix: str = "gains") -> dict[str, Any]:
        return {
            "composite": cv.composite_weight(self.composite, f"{prefix}.composite"),
            "ramp": cv.ramp(self.ramp, f"{prefix}.ramp"),
            "depth_desired": cv.depth_velocity(self.depth_velocity, f"{prefix}.depth_velocity"),
            "predict_image": cv.image_prediction(self.image_prediction, f"{prefix}.image_prediction"),
            "k_s": cv.gain(self.k_s, 3, f"{prefix}.k_s", zero_ok=True),
            "kp": cv.gain(self.kp, 2, f"{prefix}.kp"),
            "kv": cv.gain(self.kv, 2, f"{prefix}.kv"),
            "alpha": cv.scalar(self.alpha, f"{prefix}.alpha", positive=True, within=rg.GAIN),
            "l_d": cv.gain(self.l_d, 10, f"{prefix}.l_d"),
            "l_k": cv.gain(self.l_k, 6, f"{prefix}.l_k"),
            "l_z": cv.gain(self.l_z, 3, f"{prefix}.l_z"),
        }


#: What a field that cannot be copied (a generator, an open file, ...) should be instead.
_COPYABLE = "a value that can be copied (a number, a list, an array or an avservo object)"

#: Fields that apply to one kind of robot only (they must be None for the other).
_PAPER_ONLY = ("theta_z_bounds",)
_CHAIN_ONLY = ("points", "uncertain", "bounds", "redundancy", "theta_d_bounds")
_ROBOT_FORM = (
    "an avservo.Anthropomorphic3 (the paper's arm) or an avservo.SerialChain (any chain, e.g. avservo.ur5())"
)


def _default_bounds() -> tuple[list[float], list[float]]:
    return ([1.3, 0.25, 0.25], [3.0, 0.6, 0.6])


def _default_uncertain() -> list[str]:
    return ["link_translations", "point_offsets", "camera_position", "intrinsics"]


@strict
@dataclass
class Scenario:
    """A complete run: the true plant (``robot``, ``camera``, the feature ``points``), the
    controller's side (``estimate``, ``gains``, the projection bounds, the desired
    ``trajectory``), the initial state (``q0``, ``qd0``) and the integration (``dt``,
    ``duration``, ``sampling``).

    **The paper's arm** (``robot`` an :class:`avservo.Anthropomorphic3`, the default): one
    feature point at the tip, ``camera`` an :class:`avservo.Camera`, ``estimate`` an
    :class:`avservo.Estimate`, ``gains`` an :class:`avservo.Gains`, ``trajectory`` one
    :class:`avservo.Circle`, ``theta_z_bounds`` the pair (min, max) of the projection (24). It
    must keep the estimated depth positive over the whole workspace; the check is the interval
    bound ``d_min - max|l2| - max|l3| > 0`` (Y_z(q) = [1, -c1 c2, -c1 c23] has entries in
    [-1, 1]).

    **Any chain** (``robot`` an :class:`avservo.SerialChain`, Section IV): ``camera`` an
    :class:`avservo.PinholeCamera`, ``points`` a list of :class:`avservo.FeaturePoint`
    (2m <= n), ``estimate`` an :class:`avservo.ChainEstimate` (None: the controller knows the
    truth), what is ``uncertain`` (quantity or group names), ``base_parameters`` (adapt the
    identifiable base parameters), ``gains`` an :class:`avservo.ChainGains`, ``bounds`` an
    :class:`avservo.ChainBounds`, ``trajectory`` one :class:`avservo.Circle` per point,
    ``redundancy`` the null-space objective. ``q0``, ``qd0`` None are zeros.
    ``theta_d_bounds`` None (the paper's laws) or a relative width rho > 0: theta_d_hat is kept
    in a box around the estimate's robot's dynamic parameters, each within ``rho (|K| s)_i`` of
    the nominal's (K the base map, ``s`` each standard parameter's size from its own link: its
    mass, mass times reach, largest inertia; a parameter without a size is unbounded), by the
    projection (24) applied to (41); rho = 1 says "every mass, first moment and inertia within
    its link's size of the model's" and holds theta_d(0) = 0. It stops the drift that
    measurement noise (the encoders' quantisation) drives along the directions the path does
    not excite (docs/loop-design.md); it needs a diagonal ``gains.l_d``.

    The fields left None at construction get the defaults of the robot's kind. Both kinds run
    with RK4 at ``dt`` (s) up to ``duration`` (s), recording every step; ``sampling`` an
    :class:`avservo.Sampling` runs the sampled-data loop with its sensors and actuators instead
    (``dt`` is then unused).
    """

    robot: Any = field(default_factory=Anthropomorphic3)
    camera: Any = None
    estimate: Any = None
    gains: Any = None
    theta_z_bounds: Any = None
    trajectory: Any = None
    q0: Any = None
    qd0: Any = None
    dt: float = 1e-3
    duration: float = 20.0
    #: None: the continuous-time loop (RK4 at dt, the controller at every stage). An
    #: avservo.Sampling: the sampled-data loop with its sensors and actuators (dt is then unused).
    sampling: Sampling | None = None
    #: A label (the preset's name; chain presets use it to name the arm's frames).
    name: str = ""
    points: Any = None
    uncertain: Any = None
    base_parameters: bool = True
    bounds: Any = None
    redundancy: Any = None
    theta_d_bounds: Any = None

    def __post_init__(self) -> None:
        if isinstance(self.robot, SerialChain):
            defaults: dict[str, Any] = {
                "gains": ChainGains,
                "bounds": ChainBounds,
                "trajectory": list,
                "redundancy": Redundancy,
                "uncertain": _default_uncertain,
            }
        elif isinstance(self.robot, Anthropomorphic3):
            defaults = {
                "camera": Camera,
                "estimate": Estimate,
                "gains": Gains,
                "theta_z_bounds": _default_bounds,
                "trajectory": Circle,
                "q0": lambda: [0.3, -0.6, 0.6],
                "qd0": lambda: [0.0, 0.0, 0.0],
            }
            if self.name == "":
                self.name = "paper"
        else:
            defaults = {}
        for name, make in defaults.items():
            if getattr(self, name) is None:
                setattr(self, name, make())

    # ---------------------------------------------------------------------------- the kind

    @property
    def is_chain(self) -> bool:
        """True for a :class:`avservo.SerialChain` robot (Section IV), False for the paper's arm."""
        return isinstance(self.robot, SerialChain)

    @property
    def dof(self) -> int:
        """The number of joints n."""
        return len(self.robot.joints) if self.is_chain else 3

    @property
    def n_points(self) -> int:
        """The number of feature points m (1 on the paper's arm)."""
        if not self.is_chain:
            return 1
        return len(self.points) if _is_seq(self.points) else 0

    def _check_kind(self) -> None:
        """The robot's kind, and every field of the other kind left None."""
        if self.is_chain:
            own, other, kind = _CHAIN_ONLY, _PAPER_ONLY, "a SerialChain"
            hint = "its projection bounds are `bounds` (an avservo.ChainBounds)"
        elif isinstance(self.robot, Anthropomorphic3):
            own, other, kind = _PAPER_ONLY, _CHAIN_ONLY, "the paper's arm (an Anthropomorphic3)"
            hint = "its one feature point is the tip; use a SerialChain (avservo.paper_arm_chain())"
            if self.base_parameters is not True:
                other = (*other, "base_parameters")
        else:
            raise cv._fail("robot", _ROBOT_FORM, self.robot)
        del own
        for name in other:
            v = getattr(self, name)
            if name == "base_parameters":
                raise cv._fail(name, "True (the default)", v, f"it does not apply to {kind}")
            if v is not None:
                raise cv._fail(name, "None", v, f"it does not apply to {kind}: {hint}")

    def trajectories(self) -> list[Circle]:
        """The desired path of every point (one Circle each)."""
        traj = self.trajectory
        if isinstance(traj, Circle):
            return [traj]
        if not _is_seq(traj) or not all(isinstance(c, Circle) for c in traj):
            expected = (
                "an avservo.Circle" if not self.is_chain else "a list of avservo.Circle (one per point)"
            )
            raise cv._fail("trajectory", expected, traj)
        return list(traj)

    # ------------------------------------------------------------------------------ copies

    def copy(self) -> Scenario:
        """A deep copy (edit it without touching this one); callbacks are shared, not copied."""
        memo: dict[int, Any] = {}
        r = self.redundancy
        for fn in (getattr(r, "psi", None), getattr(r, "jacobian", None)):
            if fn is not None:
                memo[id(fn)] = fn
        try:
            return copy.deepcopy(self, memo)
        except Exception:  # e.g. a generator in a field: name the field
            self._to_core()
            if isinstance(self.sampling, Sampling):
                self.sampling._to_core()
            found = uncopyable(self)
            if found is None:
                raise
            raise cv._fail(found[0], _COPYABLE, found[1]) from None

    # ---------------------------------------------------------------------- the truth, info

    def truth(self) -> dict[str, NDArray[np.float64]]:
        """The true parameters the estimates refer to: theta_d, theta_k, theta_z."""
        if self.is_chain:
            info = self.info()
            return {k: np.asarray(info[f"{k}_true"], dtype=float) for k in ("theta_d", "theta_k", "theta_z")}
        self._check_kind()
        _, l2, l3 = cv.vector(self.robot.link_lengths, 3, "robot.link_lengths", nonneg=True)
        if not isinstance(self.camera, Camera):
            raise cv._fail("camera", "an avservo.Camera (the paper's camera)", self.camera)
        c = self.camera._to_core()
        ax, ay = c["alpha_x"], c["alpha_y"]
        return {
            "theta_d": self.robot.base_parameters(),
            "theta_k": np.array([ax * l2, ax * l3, ay * l2, ay * l3, l2, l3]),
            "theta_z": np.array([c["distance"], l2, l3]),
        }

    def info(self) -> dict[str, Any]:
        """The controller's parameterisation without running: names of theta_d, theta_k,
        theta_z (and, for a chain, of the uncertain quantities), initial estimates, bounds and
        true values (``theta_*_names``, ``theta_*0``, ``theta_z_min``/``max``, ``theta_*_true``).
        For a chain also the gain matrices as the controller uses them (``gains``: kp, kv, l_d,
        l_k, l_z, k_s, with L_k and L_z after ``scale_by_estimate``; ``alpha``)."""
        if self.is_chain:
            return dict(_core.chain_scenario_info(self._to_core()))
        c = self._controller_core()
        truth = self.truth()
        return {
            "theta_d_names": list(THETA_D_NAMES),
            "theta_k_names": list(THETA_K_NAMES),
            "theta_z_names": list(THETA_Z_NAMES),
            "quantity_names": [],
            "theta_d0": np.array(c["theta_d"]),
            "theta_k0": np.array(c["theta_k"]),
            "theta_z0": np.array(c["theta_z"]),
            "theta_z_min": np.array(c["theta_z_min"]),
            "theta_z_max": np.array(c["theta_z_max"]),
            **{f"{k}_true": v for k, v in truth.items()},
        }

    def initial_image(self) -> NDArray[np.float64]:
        """Image positions (m, 2) (px) of the points at q0 (e.g. to centre the desired paths)."""
        d = self._to_core(check_trajectory=False)
        if not self.is_chain:
            tip = self.robot.forward_kinematics(d["q0"])
            return self.camera.project(tip).reshape(1, 2)
        chain = self.robot
        r = np.array([chain.point(d["q0"], p["link"], p["offset"]) for p in d["points"]])
        return self.camera.project(r)

    # -------------------------------------------------------------------------- validation

    def validate(self) -> None:
        """Checks every setting by type, shape and range (:mod:`avservo.ranges`), the ones the
        run's mode does not read included (``dt`` behind a :class:`Sampling`, the latency when
        ``latency_frames`` is given, a :class:`Redundancy`'s unused fields, which must then be
        None): a :class:`avservo.ConfigError` naming the first bad field. Every entry point
        (:func:`avservo.simulate`, :func:`avservo.simulate_many`, :func:`avservo.sweep`,
        :func:`avservo.compare`) runs this before anything else: the stability check, the gain
        design, the memory estimate and the run. For a chain it includes the core's checks of
        the parameterisation (ranks, physical inertials, bounds that keep every depth estimate
        positive, the controller at t = 0)."""
        self._validated()

    def _validated(self) -> tuple[dict[str, Any], dict[str, Any] | None]:
        """:meth:`validate`, returning the core's dicts of the scenario and of its sampling."""
        cfg = self._to_core()
        if self.is_chain:  # the core's own checks: ranks, inertials, the bounds' depths, t = 0
            try:
                _core.chain_scenario_info(cfg)
            except ConfigError:
                raise
            except Exception:  # noqa: BLE001 - a null-space callback's own failure: the run raises it
                pass
        samp = None
        s = self.sampling
        if s is not None:
            if not isinstance(s, Sampling):
                raise cv._fail("sampling", "None or an avservo.Sampling", s)
            samp = s._to_core()
            from .rendered import RenderedCamera

            if isinstance(s.camera, RenderedCamera):
                s.camera._check_scene(self.n_points)
        if getattr(self.gains, "image_prediction", "none") == "encoders" and (s is None or s.camera is None):
            raise cv._fail(
                "gains.image_prediction",
                "'none' without a camera sensor (the prediction compensates sampling.camera's latency)",
                "encoders",
                "there is no camera delay to compensate",
            )
        if (s is None or s.camera is None) and float(getattr(self.gains, "composite", 0.0) or 0.0) > 0.0:
            raise cv._fail(
                "gains.composite",
                "0 without a camera sensor (the composite adaptation learns from the frames of "
                "sampling.camera in the sampled-data loop)",
                self.gains.composite,
            )
        # the Courant-like bound of the ranges: at most MAX_TURN_PER_STEP rad per step
        h = cfg["dt"] if samp is None else 1.0 / (samp["control_rate_hz"] * samp["substeps"])
        step = "dt" if samp is None else "1 / (sampling.control_rate_hz x sampling.substeps)"
        turn = rg.MAX_TURN_PER_STEP
        expected = f"|{{}}| x h <= {turn:g} rad per integration step (h = {step} = {h:.3g} s)"
        if max(abs(v) for v in cfg["qd0"]) * h > turn:
            raise cv._fail("qd0", expected.format("qd0"), self.qd0)
        circles = [cfg["controller"]["trajectory"]] if not self.is_chain else cfg["trajectory"]
        for i, c in enumerate(circles):
            path = "trajectory" if not self.is_chain else f"trajectory[{i}]"
            terms = [("omega", c["omega"])]
            terms += [(f"harmonics[{j}].omega", w) for j, (_, w, _) in enumerate(c.get("harmonics", []))]
            for name, w in terms:
                if abs(w) * h > turn:
                    raise cv._fail(f"{path}.{name}", expected.format("omega"), w)
        return cfg, samp

    def _controller_core(self) -> dict[str, Any]:
        """The controller's side of the paper's arm (what ``avservo.AdaptiveController`` gets)."""
        self._check_kind()
        if self.is_chain:
            raise cv._fail("robot", "the paper's arm (an avservo.Anthropomorphic3)", self.robot)
        for name, cls in (("estimate", Estimate), ("gains", Gains), ("trajectory", Circle)):
            v = getattr(self, name)
            if not isinstance(v, cls):
                raise cv._fail(name, f"an avservo.{cls.__name__}", v)
        b = self.theta_z_bounds
        pair = isinstance(b, (tuple, list)) or isinstance(b, np.ndarray) and b.ndim >= 1
        if not pair or len(b) != 2:
            raise cv._fail("theta_z_bounds", "a pair (min vector, max vector) of 3 numbers each", b)
        lo, hi = b
        e = self.estimate
        return {
            "gains": self.gains._to_core(),
            "theta_z_min": cv.vector(lo, 3, "theta_z_bounds[0]", within=rg.POSITION),
            "theta_z_max": cv.vector(hi, 3, "theta_z_bounds[1]", within=rg.POSITION),
            "trajectory": self.trajectory._to_core(),
            "gravity_acceleration": cv.scalar(
                e.gravity_acceleration, "estimate.gravity_acceleration", within=rg.GRAVITY
            ),
            "theta_d": cv.vector(e.theta_d, 10, "estimate.theta_d", within=rg.PARAMETER),
            "theta_k": e.theta_k().tolist(),
            "theta_z": e.theta_z().tolist(),
        }

    def _to_core(self, check_trajectory: bool = True) -> dict[str, Any]:
        """The validated plain-dict form handed to the Rust core: the paper's format for the
        paper's arm, the format of ``_core.chain_scenario_preset`` for a chain."""
        self._check_kind()
        if not isinstance(self.name, str):
            raise cv._fail("name", "a string", self.name)
        if self.is_chain:
            return self._chain_core(check_trajectory)
        for name, cls in (("robot", Anthropomorphic3), ("camera", Camera)):
            v = getattr(self, name)
            if not isinstance(v, cls):
                raise cv._fail(name, f"an avservo.{cls.__name__}", v)
        return {
            "robot": self.robot._to_core(),
            "camera": self.camera._to_core(),
            "controller": self._controller_core(),
            "q0": cv.vector(self.q0, 3, "q0", within=rg.ANGLE),
            "qd0": cv.vector(self.qd0, 3, "qd0", within=rg.SPEED),
            "dt": cv.scalar(self.dt, "dt", positive=True, within=rg.TIME),
            "duration": cv.scalar(self.duration, "duration", positive=True, within=rg.TIME),
        }

    #: The validated dict form (see :meth:`_to_core`).
    to_core = _to_core

    def _run_core(
        self, errors: list[BaseException] | None = None, core: dict[str, Any] | None = None
    ) -> dict[str, Any]:
        """The dict of the core's loops, runs, linearisation and controller
        (:meth:`_to_core`; a copy of ``core``, this scenario's dict as its validation made it,
        when given), a chain's redundancy callbacks wrapped so that their outputs are checked
        (the first exception one raises is kept in ``errors``, to reach the caller whatever the
        core makes of it)."""
        d = self._to_core() if core is None else copy.deepcopy(core)
        if self.is_chain:
            r, errs = d["redundancy"], [] if errors is None else errors
            if r["kind"] == "callback":
                n = len(d["q0"])
                r["psi"] = _checked_callable(r["psi"], (n,), "redundancy.psi", errs)
                if r["jacobian"] is not None:
                    r["jacobian"] = _checked_callable(r["jacobian"], (n, n), "redundancy.jacobian", errs)
        return d

    def _chain_core(self, check_trajectory: bool) -> dict[str, Any]:
        robot = _chain_to_core(self.robot, "robot")
        n = len(robot["joint_names"])
        if not isinstance(self.camera, PinholeCamera):
            raise cv._fail("camera", "an avservo.PinholeCamera", self.camera)
        points = _points_to_core(self.points, self.robot, "points")
        m = len(points)
        if 2 * m > n:
            raise ConfigError(
                f"invalid points: expected at most {n // 2} feature points for a {n}-joint arm "
                f"(2m <= n: the 2m x n image Jacobian must have full row rank), got {m} points",
                "points",
                f"at most {n // 2} feature points (2m <= n)",
            )
        est = self.estimate
        if est is None:
            est = ChainEstimate(
                copy.deepcopy(self.robot), copy.deepcopy(self.camera), copy.deepcopy(self.points)
            )
        elif not isinstance(est, ChainEstimate):
            raise cv._fail("estimate", "None or an avservo.ChainEstimate", est)
        estimate = est.to_core()
        if len(estimate["robot"]["joint_names"]) != n:
            raise cv._fail(
                "estimate.robot", f"a {n}-joint chain like the plant", f"{len(est.robot.joints)} joints"
            )
        if len(estimate["points"]) != m:
            raise cv._fail(
                "estimate.points", f"{m} points like the plant", f"{len(estimate['points'])} points"
            )
        uncertain = self.uncertain
        if (
            isinstance(uncertain, str)
            or not _is_seq(uncertain)
            or not all(isinstance(u, str) for u in uncertain)
        ):
            raise cv._fail("uncertain", "a list of quantity or group names (str)", uncertain)
        base_parameters = cv.boolean(self.base_parameters, "base_parameters")
        if not isinstance(self.gains, ChainGains):
            raise cv._fail("gains", "an avservo.ChainGains", self.gains)
        bounds = self.bounds
        if isinstance(bounds, Mapping):
            bounds = ChainBounds.from_dict(bounds)
        if not isinstance(bounds, ChainBounds):
            raise cv._fail(
                "bounds", "an avservo.ChainBounds (or a dict relative/absolute or min/max)", bounds
            )
        traj = self.trajectories()
        if check_trajectory and len(traj) != m:
            raise cv._fail("trajectory", f"{m} avservo.Circle, one per feature point", f"{len(traj)} circles")
        if not isinstance(self.redundancy, Redundancy):
            raise cv._fail(
                "redundancy",
                "an avservo.Redundancy (avservo.Redundancy() for no null-space objective)",
                self.redundancy,
            )
        q0 = [0.0] * n if self.q0 is None else cv.vector(self.q0, n, "q0", within=rg.ANGLE)
        qd0 = [0.0] * n if self.qd0 is None else cv.vector(self.qd0, n, "qd0", within=rg.SPEED)
        return {
            "name": self.name,
            "robot": robot,
            "camera": self.camera.to_core("camera"),
            "points": points,
            "estimate": estimate,
            "uncertain": [str(u) for u in uncertain],
            "base_parameters": base_parameters,
            "gains": self.gains.to_core(m, n),
            "bounds": bounds.to_core(),
            "trajectory": [c._to_core(f"trajectory[{i}]") for i, c in enumerate(traj)],
            "redundancy": self.redundancy.to_core(est.robot, n),
            "theta_d_bounds": None
            if self.theta_d_bounds is None
            else cv.scalar(self.theta_d_bounds, "theta_d_bounds", positive=True, within=rg.PARAMETER),
            "q0": q0,
            "qd0": qd0,
            "dt": cv.scalar(self.dt, "dt", positive=True, within=rg.TIME),
            "duration": cv.scalar(self.duration, "duration", positive=True, within=rg.TIME),
        }

    @classmethod
    def from_core(cls, d: Mapping[str, Any]) -> Scenario:
        """A chain scenario from its dict form (e.g. ``_core.chain_scenario_preset(name)``)."""
        name = str(d.get("name", ""))
        return cls(
            name=name,
            robot=_chain_from_core(d["robot"], name),
            camera=PinholeCamera.from_core(d["camera"]),
            points=[FeaturePoint.from_core(p) for p in d["points"]],
            estimate=ChainEstimate.from_core(d["estimate"]),
            uncertain=[str(u) for u in d.get("uncertain", [])],
            base_parameters=bool(d.get("base_parameters", True)),
            gains=ChainGains.from_core(d["gains"]),
            bounds=ChainBounds.from_core(d["bounds"]),
            trajectory=[
                Circle(
                    [float(v) for v in c["center"]], float(c["radius"]), float(c["omega"]), float(c["phase"])
                )
                for c in d["trajectory"]
            ],
            redundancy=Redundancy.from_core(d.get("redundancy")),
            theta_d_bounds=None if d.get("theta_d_bounds") is None else float(d["theta_d_bounds"]),
            q0=[float(v) for v in d["q0"]],
            qd0=[float(v) for v in d["qd0"]],
            dt=float(d["dt"]),
            duration=float(d["duration"]),
        )


def paper_scenario() -> Scenario:
    """A fresh copy of the paper's Section V scenario (``docs/paper-scenario.md``)."""
    return Scenario()

"""Type stubs of the Rust extension module ``avservo._core`` (PyO3).

The functions take the plain dicts and lists produced by ``avservo.Scenario._to_core`` and
the dataclasses' ``_to_core`` methods; user code should call the ``avservo`` API instead.
"""

from collections.abc import Callable
from typing import Any, Literal, TypedDict

import numpy as np
from numpy.typing import NDArray

__version__: str

_F64 = NDArray[np.float64]

class _RecordDict(TypedDict):
    t: _F64
    q: _F64
    qd: _F64
    x: _F64
    xdot: _F64
    x_d: _F64
    xd_d: _F64
    u: _F64
    theta_d: _F64
    theta_k: _F64
    theta_z: _F64
    z: _F64
    z_hat: _F64
    lyapunov: _F64

# The outputs of a controller call (Controller.evaluate, step), in the order of
# avservo.ControlOutput's fields (CONTROL_OUTPUT_FIELDS): u, theta_d_rate, theta_k_rate,
# theta_z_rate, qd_r, qdd_r, s, z_hat (a float for the paper's arm, (m,) for a chain), x_d, dx,
# dxd ((2,) for the paper's arm, (m, 2) for a chain).
_Outputs = tuple[_F64, _F64, _F64, _F64, _F64, _F64, _F64, float | _F64, _F64, _F64, _F64]
CONTROL_OUTPUT_FIELDS: tuple[str, ...]

class Unconverted(Exception):
    """A controller call's argument not in the form the core reads as it is (a finite float
    for t and dt; a float64 array of the expected shape, finite, for the others): raised before
    anything runs, for avservo.AdaptiveController to convert (or refuse) and call again."""

#: A frame source frames(t, q, qd, x) -> 2m pixels (a rendered camera's).
_FrameSource = Callable[[float, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]], Any]

def simulate(cfg: dict[str, Any], record_every: int = 1) -> _RecordDict:
    """Runs a scenario dict; raises ConfigError or DivergenceError (partial = a record dict), or
    on Ctrl-C KeyboardInterrupt with ``t`` and ``partial`` (the rows recorded before the stop)."""

def simulate_many(
    cfgs: list[dict[str, Any]], workers: int | None = None, record_every: int = 1
) -> list[_RecordDict | Exception]:
    """Runs scenario dicts in parallel; a diverged run's slot holds its DivergenceError. Ctrl-C
    raises KeyboardInterrupt with ``partial`` (the finished runs' items, in order) and
    ``finished`` (their indices)."""

def summarize_many(
    cfgs: list[dict[str, Any]], workers: int | None = None, tail_from: float = 0.5
) -> dict[str, Any]:
    """Runs scenario dicts in parallel keeping only per-run figures (a dict of columns). Ctrl-C
    raises KeyboardInterrupt with ``partial`` (the columns of the finished runs, in order) and
    ``finished`` (their indices)."""

def simulate_paper_preset() -> _RecordDict:
    """Runs the Rust preset ``Scenario::paper()``."""

def arm3_model(
    robot: dict[str, Any],
    what: Literal["forward_kinematics", "jacobian", "inertia", "coriolis", "gravity", "base_parameters"],
    q: list[float] | None = None,
    qd: list[float] | None = None,
) -> _F64: ...
def arm3_dynamics_regressor(
    q: list[float], qd: list[float], v: list[float], a: list[float], g: float
) -> _F64: ...
def camera_model(
    cam: dict[str, Any],
    what: Literal["project", "depth", "image_velocity"],
    r: list[float],
    rdot: list[float] | None = None,
) -> Any: ...
def arm3_camera_regressors(
    q: list[float], qd: list[float], x: list[float], theta_k: list[float]
) -> tuple[_F64, _F64, _F64]: ...

class Controller:
    """The paper's tracker (``paper``) or a chain scenario's Section IV tracker (``chain``)
    with its own estimates. The arguments as the core reads them (else Unconverted): t, dt
    finite floats; float64 arrays with finite entries, q, qd (n,), x, xdot (2m,) or (m, 2),
    theta_d, theta_k, theta_z of the estimates' lengths."""

    @staticmethod
    def paper(
        cfg: dict[str, Any], camera: tuple[float, float] | None = None, period: float = ...
    ) -> Controller:
        """Readied for a control ``period`` (s) behind a camera of ``(latency (s), rate (Hz))``
        or none (the image prediction and the composite adaptation need one)."""
    @staticmethod
    def chain(
        scenario: dict[str, Any], camera: tuple[float, float] | None = None, period: float = ...
    ) -> Controller: ...
    @property
    def reads_frame_time(self) -> bool:
        """Whether ``step`` needs ``frame_time`` (the image prediction or the composite
        adaptation is on)."""
    def evaluate(
        self,
        t: float,
        q: _F64,
        qd: _F64,
        x: _F64,
        xdot: _F64,
        theta_d: _F64,
        theta_k: _F64,
        theta_z: _F64,
    ) -> _Outputs: ...
    def step(
        self, t: float, q: _F64, qd: _F64, x: _F64, xdot: _F64, dt: float, frame_time: float | None = None
    ) -> _Outputs: ...
    def step_into(
        self,
        out: Any,
        t: float,
        q: _F64,
        qd: _F64,
        x: _F64,
        xdot: _F64,
        dt: float,
        frame_time: float | None = None,
    ) -> None:
        """``step``, the outputs written into the arrays of ``out`` (an avservo.ControlOutput;
        the paper's z_hat replaced); ``out`` is checked first (ConfigError naming "out.<field>")."""
    def estimates(self) -> dict[str, _F64]: ...

def simulate_sampled(
    cfg: dict[str, Any],
    sampling: dict[str, Any],
    adaptive: dict[str, bool],
    frames: _FrameSource | None = None,
    plant: Any = None,
) -> dict[str, Any]:
    """The sampled-data loop with the paper's controller (the given adaptation laws on);
    ``frames(t, q, qd, x)``, if given, returns the 2m pixels of each camera frame (a rendered
    camera's frame source, called at exposures only; its exception is re-raised). ``plant``,
    if given, is the plant instead of avservo's own: a MuJoCo model driven through MuJoCo's C
    API (the dict of :meth:`avservo.plants.mujoco.MujocoPlant.binding`); every sampled-loop
    function takes both."""

def simulate_ibvs(
    cfg: dict[str, Any],
    sampling: dict[str, Any],
    ibvs: dict[str, Any],
    frames: _FrameSource | None = None,
    plant: Any = None,
) -> dict[str, Any]:
    """The sampled-data loop with classical IBVS."""

def simulate_computed_torque(
    cfg: dict[str, Any],
    sampling: dict[str, Any],
    ct: dict[str, Any],
    frames: _FrameSource | None = None,
    plant: Any = None,
) -> dict[str, Any]:
    """The sampled-data loop with image-space computed torque on the exact model."""

# --- Section IV: generic chains, m feature points (avservo.config) --------------------------

def chain_scenario_names() -> list[str]:
    """Names of the Rust chain presets ("paper-chain", "puma560", "ur5", ...)."""

def chain_scenario_preset(name: str) -> dict[str, Any]:
    """A chain preset as a scenario dict (the form of ``avservo.Scenario.to_core`` for a chain)."""

def chain_scenario_info(scenario: dict[str, Any]) -> dict[str, Any]:
    """Builds (validates) a scenario dict; returns theta_*_names, quantity_names, theta_*0,
    theta_z_min, theta_z_max and theta_*_true."""

def summarize_sampled_many(
    items: list[tuple[bool, dict[str, Any], dict[str, Any], dict[str, bool]]],
    workers: int | None = None,
    tail_from: float = 0.5,
) -> dict[str, Any]:
    """Runs sampled-data scenarios, each ``(chain, scenario dict, sampling dict, adaptation
    flags)``, with the paper's controller and the exact frames in parallel keeping only per-run
    figures (the columns of ``summarize_many``); a chain's null-space callback is refused
    (ConfigError). Ctrl-C raises KeyboardInterrupt with ``partial`` and ``finished``."""

def chain_summarize_many(
    scenarios: list[dict[str, Any]], workers: int | None = None, tail_from: float = 0.5
) -> dict[str, Any]:
    """Runs chain scenario dicts in continuous time in parallel keeping only per-run figures
    (the columns of ``summarize_many``); a null-space callback is refused (ConfigError). Ctrl-C
    raises KeyboardInterrupt with ``partial`` and ``finished``."""

def chain_simulate_sampled(
    scenario: dict[str, Any],
    sampling: dict[str, Any],
    adaptive: dict[str, bool],
    frames: _FrameSource | None = None,
    plant: Any = None,
) -> dict[str, Any]:
    """The sampled-data loop of a chain scenario with the paper's controller (the given
    adaptation laws on): the arrays of ``simulate_sampled`` (image arrays with 2m columns,
    depths and s with m and n) and the entries of chain_scenario_info; ``frames`` as for
    ``simulate_sampled``."""

def chain_simulate_ibvs(
    scenario: dict[str, Any],
    sampling: dict[str, Any],
    ibvs: dict[str, Any],
    frames: _FrameSource | None = None,
    plant: Any = None,
) -> dict[str, Any]:
    """The sampled-data loop of a chain scenario with classical IBVS for m points (the stacked
    interaction matrix; nominal model: the scenario's initial estimates unless replaced)."""

def chain_simulate_computed_torque(
    scenario: dict[str, Any],
    sampling: dict[str, Any],
    ct: dict[str, Any],
    frames: _FrameSource | None = None,
    plant: Any = None,
) -> dict[str, Any]:
    """The sampled-data loop of a chain scenario with image-space computed torque on the exact
    model (the plant's chain, camera and points)."""

def chain_simulate(scenario: dict[str, Any], record_every: int = 1) -> dict[str, Any]:
    """Runs a scenario dict: arrays t, q, qd, x, xdot, x_d, u, z, z_hat, s, theta_d, theta_k,
    theta_z, V and the entries of chain_scenario_info; raises ConfigError, DivergenceError
    (partial = the dict up to the failure) or a null-space callback's own exception."""

# --- Generic serial chains: kinematics, dynamics, regressor, base parameters (rust/models/robot/chain/)
# A chain crosses the boundary as a dict: {"joint_names": [str], "origin_rotation": (n, 3, 3),
# "origin_xyz": (n, 3), "axis": (n, 3), "lower": (n,), "upper": (n,), "armature": (n,),
# "friction": (n,), "inertia": (n, 10) [m, mc_x, mc_y, mc_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]
# about each link frame's origin, "gravity": (3,)} (numpy arrays or nested lists). A bad shape
# or an unphysical chain raises ConfigError naming the field (e.g. "chain.axis"); a joint-space
# argument of the wrong length raises ConfigError naming the argument ("q", "qd", ...).

def chain_check(chain: dict[str, Any]) -> None:
    """Validates a chain dict (shapes, unit axes, physical inertials, M(0) positive definite)."""

def chain_fk(chain: dict[str, Any], q: Any) -> NDArray[np.float64]:
    """Poses of the n link frames in the base frame at q, (n, 4, 4)."""

def chain_point_jacobian(chain: dict[str, Any], q: Any, link: int, offset: Any) -> NDArray[np.float64]:
    """Translational Jacobian (3, n) of the point with ``offset`` (3,) in link ``link``'s frame."""

def chain_inertia(chain: dict[str, Any], q: Any) -> NDArray[np.float64]:
    """Inertia matrix M(q) (n, n), armature on the diagonal."""

def chain_coriolis(chain: dict[str, Any], q: Any, qd: Any) -> NDArray[np.float64]:
    """Christoffel-consistent Coriolis matrix C(q, qd) (n, n): Mdot - 2C is skew-symmetric."""

def chain_gravity(chain: dict[str, Any], q: Any) -> NDArray[np.float64]:
    """Gravity torques g(q) (n,)."""

def chain_slotine_li(chain: dict[str, Any], q: Any, qd: Any, v: Any, a: Any) -> NDArray[np.float64]:
    """``M(q) a + C(q, qd) v + g(q) + F v`` (n,), F = diag(friction)."""

def chain_regressor(chain: dict[str, Any], q: Any, qd: Any, v: Any, a: Any) -> NDArray[np.float64]:
    """Slotine–Li regressor Y (n, 12 n), ``Y @ chain_parameters(chain) == chain_slotine_li(...)``;
    columns: 10 per link, then n armatures, then n frictions. Independent of the inertials."""

def chain_parameters(chain: dict[str, Any]) -> NDArray[np.float64]:
    """The standard parameters theta (12 n,) in the regressor's column order."""

def chain_parameter_names(chain: dict[str, Any]) -> list[str]:
    """Names of the standard parameters, e.g. "elbow.mc_x", "elbow.armature"."""

class ChainBaseParameters(TypedDict):
    independent: NDArray[np.int64]
    k: NDArray[np.float64]
    names: list[str]
    theta_b: NDArray[np.float64]

def chain_base_parameters(
    chain: dict[str, Any], samples: int = 200, seed: int = 0, tol: float = 1e-10
) -> ChainBaseParameters:
    """Identifiable base parameters from ``samples`` random states (seeded): ``independent``
    (p_b,) sorted regressor columns, ``k`` (p_b, 12 n) with theta_b = K theta and
    ``Y theta == Y[:, independent] theta_b``, readable ``names``, and the chain's ``theta_b``."""

def chain_forward_dynamics(chain: dict[str, Any], q: Any, qd: Any, u: Any) -> NDArray[np.float64]:
    """``qdd = M^-1 (u - C qd - g - F qd)`` (n,); ConfigError if M(q) is not positive definite."""

def chain_from_dh(
    rows: Any, modified: bool, inertia: Any, armature: Any, friction: Any, gravity: Any
) -> tuple[dict[str, Any], NDArray[np.float64]]:
    """A chain from DH rows (n, 4) of (theta_offset, d, a, alpha), standard or modified (Craig),
    with ``inertia`` (n, 10) given in the DH frames. Returns (chain dict, flange (4, 4))."""

def chain_preset(name: Literal["paper_arm", "puma560", "ur5"]) -> tuple[dict[str, Any], NDArray[np.float64]]:
    """A preset chain and its flange transform (4, 4): the paper's arm (flange = feature point),
    the PUMA 560 (Corke's mdl_puma560) or the UR5 (UR's published DH, masses, centres of mass)."""

# --- A recorded run re-evaluated (avservo.learning) ---------------------------------------

class LinearLoop:
    """A scenario's continuous-time closed loop, built once, linearised at given states
    (``rust/loops/linearise.rs``)."""

    def __init__(self, kind: str, scenario: dict[str, Any]) -> None:
        """``kind`` "paper" (``Scenario._to_core``) or "chain" (``Scenario._run_core``)."""
    def x0(self) -> _F64:
        """The state at t = 0, ``[q0, qd0, theta_d, theta_k, theta_z]``."""
    def layout(self) -> tuple[int, int, int, int]:
        """``(n, len(theta_d), len(theta_k), len(theta_z))``."""
    def theta_z_bounds(self) -> tuple[_F64, _F64]:
        """The projection's box of theta_z (24)."""
    def theta_d_bounds(self) -> tuple[_F64, _F64] | None:
        """The box theta_d is kept in (``Scenario.theta_d_bounds``; inf where unbounded), or None."""
    def at(
        self, t: float, state: _F64, side: _F64, adapt: tuple[bool, bool, bool], sampled: bool
    ) -> dict[str, _F64]:
        """The Jacobians ``a``, ``jc`` (and with ``sampled`` ``jp``, ``jm``, ``g`` and the
        controller's image Jacobian ``p_hat`` = Zhat^-1 Jhat) and the values ``f0``, ``u0``,
        ``rates0``, ``x0``, ``xdot0`` at ``state``."""

def loop_monodromy(
    pieces: dict[str, _F64],
    sizes: tuple[int, int, int, int],
    period: float,
    substeps: int,
    camera: tuple[float, float, float] | None,
    encoder_cutoff_hz: float | None,
    predict: bool,
    image_gain: float,
) -> tuple[_F64, int, list[tuple[str, int, int]], _F64 | None]:
    """The sampled-data loop's map over one window (``rust/loops/monodromy.rs``), from the
    pieces ``ap``, ``bp``, ``g``, ``hx``, ``hxd_q``, ``hxd_qd``, ``p_hat`` of its linearisation;
    ``camera`` (rate_hz, latency, velocity_cutoff_hz). ``(phi, window, blocks, theta_d_reader)``."""

class Learning:
    """A scenario's controller and plant, to re-evaluate the rows of one of its runs."""

    @staticmethod
    def paper(cfg: dict[str, Any]) -> Learning:
        """From the paper's scenario dict (``avservo.Scenario._to_core``)."""
    @staticmethod
    def chain(scenario: dict[str, Any]) -> Learning:
        """From a chain scenario dict (with its null-space callback, if any)."""
    def evaluate(
        self,
        rows: dict[str, _F64],
        sets: list[tuple[list[float], list[float], list[float]]],
        regressors: bool = False,
    ) -> dict[str, _F64]:
        """Re-evaluates the rows (C-contiguous float arrays: t (T,); q, qd, x, xdot, the
        controller's measurement, x and xdot as (T, 2m); q_true, qd_true; theta_d, theta_k,
        theta_z (T, .)) with the recorded estimates and each fixed set: qd_r, qdd_r, required
        (T, n), z (T, m), jacobian (T, 2m, n), compensated (S, T, n), z_hat (S, T, m), jhat
        (S, T, 2m, n) (S = 1 + len(sets), set 0 the recorded estimates) and, with
        ``regressors``, y_d (T, n, p), y_k (T, 2m, n_k), y_z (T, m, n_z). Raises ConfigError for
        arrays of the wrong sizes and DivergenceError when the tracker refuses a row."""

def progress() -> tuple[int, float]:
    """How many runs have started in this process, and the simulated time (s) the latest has
    reached, updated every 16 steps (0 before its first report); read from another thread while
    a run holds no GIL (a progress bar)."""

def request_interrupt() -> None:
    """Asks every running loop to stop, as Ctrl-C does (for callers running simulate on their
    own threads, whose signals the core cannot see)."""

def set_memory_limit(nbytes: float | None = None) -> None:
    """Sets the limit (bytes; inf: none) on what a run or batch records, or restores the default
    (50 % of the available memory) with None."""

def memory_limit() -> tuple[float, str]:
    """The limit in force (bytes) and where it comes from."""

def memory_available() -> float:
    """MemAvailable of /proc/meminfo (bytes), or 4 GiB where it cannot be read."""

def record_bytes(cfg: dict[str, Any], record_every: int = 1) -> float:
    """The bytes the paper's continuous-time run of a scenario dict records."""

def sampled_record_bytes(rows: float, n: int, m: int, dims: tuple[int, int, int]) -> float:
    """The bytes of a sampled-data record of `rows` rows (n joints, m points, estimate sizes)."""

def chain_record_bytes(
    scenario: dict[str, Any], record_every: int = 1
) -> tuple[float, int, int, tuple[int, int, int]]:
    """The bytes a chain scenario's continuous-time run records, and (n, m, (p, n_k, n_z))."""

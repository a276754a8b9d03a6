"""Type stubs of the Rust extension module ``avservo._core`` (PyO3).

The functions take the plain dicts and lists produced by ``avservo.Scenario._to_core`` and
the dataclasses' ``_to_core`` methods; user code should call the ``avservo`` API instead.
"""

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

class _OutputDict(TypedDict):
    u: _F64
    theta_d_rate: _F64
    theta_k_rate: _F64
    theta_z_rate: _F64
    qd_r: _F64
    qdd_r: _F64
    s: _F64
    z_hat: float
    x_d: _F64
    dx: _F64
    dxd: _F64

def simulate(cfg: dict[str, Any], record_every: int = 1) -> _RecordDict:
    """Runs a scenario dict; raises ConfigError or DivergenceError (partial = a record dict)."""

def simulate_many(
    cfgs: list[dict[str, Any]], workers: int | None = None, record_every: int = 1
) -> list[_RecordDict | Exception]:
    """Runs scenario dicts in parallel; a diverged run's slot holds its DivergenceError."""

def summarize_many(
    cfgs: list[dict[str, Any]], workers: int | None = None, tail_from: float = 0.5
) -> dict[str, Any]:
    """Runs scenario dicts in parallel keeping only per-run figures (a dict of columns)."""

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
    def __init__(self, cfg: dict[str, Any]) -> None: ...
    def evaluate(
        self,
        t: float,
        q: list[float],
        qd: list[float],
        x: list[float],
        xdot: list[float],
        theta_d: list[float],
        theta_k: list[float],
        theta_z: list[float],
    ) -> _OutputDict: ...
    def step(
        self, t: float, q: list[float], qd: list[float], x: list[float], xdot: list[float], dt: float
    ) -> _OutputDict: ...
    def estimates(self) -> dict[str, _F64]: ...

def simulate_sampled(
    cfg: dict[str, Any], sampling: dict[str, Any], adaptive: dict[str, bool]
) -> dict[str, Any]:
    """The sampled-data loop with the paper's controller (the given adaptation laws on)."""

def simulate_ibvs(cfg: dict[str, Any], sampling: dict[str, Any], ibvs: dict[str, Any]) -> dict[str, Any]:
    """The sampled-data loop with classical IBVS."""

def simulate_computed_torque(
    cfg: dict[str, Any], sampling: dict[str, Any], ct: dict[str, Any]
) -> dict[str, Any]:
    """The sampled-data loop with image-space computed torque on the exact model."""

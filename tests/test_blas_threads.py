"""The stiffness check and the gain design run their small dense linear algebra on one BLAS
thread (avservo._blas), and give the BLAS its previous limit back afterwards."""

from __future__ import annotations

import numpy as np
import pytest

import avservo

threadpoolctl = pytest.importorskip("threadpoolctl")


def blas_threads() -> int:
    return max(i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas")


@pytest.mark.parametrize("what", ["stiffness", "design_gains"])
def test_small_linear_algebra_runs_on_one_blas_thread(monkeypatch, what):
    from avservo.design import design_gains
    from avservo.design.stiffness import stiffness

    sc = avservo.scenario("ur5-triangle")
    sc.sampling = avservo.Sampling(control_rate_hz=1000.0, encoders=avservo.Encoders())
    seen: list[int] = []
    real = np.linalg.eigvals

    def spy(a):
        seen.append(blas_threads())
        return real(a)

    monkeypatch.setattr(np.linalg, "eigvals", spy)
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        if blas_threads() < 2:
            pytest.skip("this BLAS runs on one thread only")
        stiffness(sc) if what == "stiffness" else design_gains(sc)
        assert blas_threads() == 2  # the caller's limit is back
    assert seen, "no eigenvalues computed"
    assert set(seen) == {1}

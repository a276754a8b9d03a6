"""Shared fixtures: one full paper run per test session (it takes about 0.1 s), and the UR5
without its efforts."""

from __future__ import annotations

import pytest

import avservo


@pytest.fixture(scope="session")
def paper_result() -> avservo.SimResult:
    return avservo.simulate(avservo.paper_scenario())


@pytest.fixture
def free_ur5():
    """A factory of the built-in UR5 without its actuators' efforts: the gain design then reads
    only the loop (with the efforts it also bounds the start by them)."""

    def make() -> avservo.SerialChain:
        arm = avservo.ur5()
        for j in arm.joints:
            j.effort = None
        return arm

    return make

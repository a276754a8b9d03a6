"""Shared fixtures: one full paper run per test session (it takes about 0.1 s)."""

from __future__ import annotations

import pytest

import avservo


@pytest.fixture(scope="session")
def paper_result() -> avservo.SimResult:
    return avservo.simulate(avservo.paper_scenario())
